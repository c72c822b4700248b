//! The measuring node: sends a message, waits for pong's echo of it, and times the round trip;
//! `rounds + warmup` times, keeping the last `rounds`. Writes them to `HIL_DORA_OUT` as
//! little-endian u64 nanoseconds and exits, which closes pong's input and so ends the dataflow.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, MetadataParameters};
use hil_dora_peer::{OUT, ROUNDS, describe, env, payload, size, warmup, write_header};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hil-dora-ping: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    // Parameters first, so a bad one fails before dora is involved.
    let size = size()?;
    let rounds: u64 = env(ROUNDS)?;
    if rounds == 0 {
        bail!("{ROUNDS}=0 is invalid: measure at least one round trip");
    }
    let out: PathBuf = env(OUT)?;
    let warmup = warmup(rounds);
    let total = rounds
        .checked_add(warmup)
        .with_context(|| format!("{ROUNDS}={rounds} is invalid: too many"))?;
    let output: DataId = "ping".parse()?;
    let echo: DataId = "pong".parse()?;

    let (mut node, mut events) = DoraNode::init_from_env().context("joining the dataflow")?;
    // Growing the vector happens outside the timed window, so a bound here costs nothing.
    let mut rtt = Vec::with_capacity(usize::try_from(rounds)?.min(1 << 20));
    for seq in 0..total {
        // The clock runs across the whole send, allocation included, as the iceoryx2 side's
        // does across its loan.
        let t0 = Instant::now();
        node.send_output_raw(
            output.clone(),
            MetadataParameters::default(),
            size,
            |buffer| write_header(buffer, seq),
        )
        .with_context(|| format!("sending ping {seq}"))?;
        let (len, got) = match events.recv() {
            Some(Event::Input { id, data, .. }) if id == echo => {
                let (bytes, got) = payload(&data)?;
                (bytes.len(), got)
            }
            Some(other) => bail!("waiting for echo {seq}: {}", describe(&other)),
            None => bail!("waiting for echo {seq}: the event stream closed"),
        };
        let elapsed = t0.elapsed();
        if got != seq || len != size {
            bail!("echo {got} of {len} bytes for ping {seq} of {size} bytes");
        }
        if seq >= warmup {
            rtt.push(u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX));
        }
    }
    let bytes: Vec<u8> = rtt.iter().flat_map(|ns| ns.to_le_bytes()).collect();
    std::fs::write(&out, bytes).with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}
