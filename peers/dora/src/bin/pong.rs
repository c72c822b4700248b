//! The echo node: answers every ping with a message of the same length whose header is the
//! ping's sequence number. Ends when ping's output closes.

use std::process::ExitCode;

use anyhow::{Context, bail};
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, MetadataParameters};
use hil_dora_peer::{describe, payload, write_header};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hil-dora-pong: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    let output: DataId = "pong".parse()?;
    let ping: DataId = "ping".parse()?;
    let (mut node, mut events) = DoraNode::init_from_env().context("joining the dataflow")?;
    while let Some(event) = events.recv() {
        match event {
            Event::Input { id, data, .. } if id == ping => {
                let (bytes, seq) = payload(&data)?;
                node.send_output_raw(
                    output.clone(),
                    MetadataParameters::default(),
                    bytes.len(),
                    |buffer| write_header(buffer, seq),
                )
                .with_context(|| format!("echoing ping {seq}"))?;
            }
            // Ping is done: its output closed, and the stop that follows ends the stream.
            Event::InputClosed { .. } | Event::Stop(_) => {}
            other => bail!("{}", describe(&other)),
        }
    }
    Ok(())
}
