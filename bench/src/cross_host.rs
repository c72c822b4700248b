//! Cross-host rows, in one run over one veth pair: this side is the real-time target, the
//! namespace a second host with its own IPC namespace and `/dev/shm`. The baseline is a UDP
//! echo over the same pair (`udp_block`, 64 B and 1 KiB); against it, a loop whose controller
//! runs on the other host, through the gateways (`zenoh_gateway`): its round trip (sensor k →
//! command k, one sensor sample out and one command back), its rate in lockstep, and its
//! round trip and misses at 1 kHz. The gateway carries the contract's samples (at most 16
//! values, 149 bytes on the wire), so it has no 1 KiB row.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, bail};

use super::Row;
use super::drive_link::{self, VethPair};

const PORT: u16 = 7447;

pub fn available() -> bool {
    drive_link::available()
}

pub fn rows(out: &Path, quick: bool) -> anyhow::Result<Vec<Row>> {
    let pair = VethPair::new()?;
    let mut rows = Vec::new();
    let (rounds, warmup) = if quick { (2_000, 200) } else { (20_000, 2_000) };
    for size in [64usize, 1024] {
        let d = drive_link::udp_round_trips(&pair, size, rounds, warmup)
            .with_context(|| format!("UDP echo of {size} B over the pair"))?;
        let mut row = Row::new(
            "cross_host",
            "udp_block",
            size,
            "round_trip",
            d.percentiles(),
        );
        row.extra.insert("measure".into(), "round_trip".into());
        rows.push(row);
    }
    let ticks = if quick { 5_000 } else { 50_000 };
    let lockstep = remote_controller(&pair, out, "lockstep", &format!("ticks = {ticks}"))?;
    let sensor_bytes = 21 + 8 * lockstep.sensor_signals;
    let mut row = Row::new(
        "cross_host",
        "zenoh_gateway",
        sensor_bytes,
        "round_trip",
        lockstep.round_trip,
    );
    row.extra.insert("measure".into(), "round_trip".into());
    rows.push(row);
    let mut row = Row::new(
        "cross_host",
        "zenoh_gateway",
        sensor_bytes,
        "loop_lockstep",
        lockstep.round_trip,
    );
    row.ticks_per_s = Some(lockstep.ticks_per_s);
    row.extra.insert("measure".into(), "loop_lockstep".into());
    rows.push(row);
    let seconds = if quick { 2.0 } else { 20.0 };
    let rt = remote_controller(
        &pair,
        out,
        "realtime",
        &format!("mode = \"realtime\"\nrate_hz = 1000\nduration_s = {seconds}"),
    )?;
    let mut row = Row::new(
        "cross_host",
        "zenoh_gateway",
        sensor_bytes,
        "round_trip",
        rt.round_trip,
    );
    row.ticks_per_s = Some(rt.ticks_per_s);
    row.misses = Some(rt.misses);
    row.misses_steal = rt.misses_steal;
    row.extra.insert("measure".into(), "loop_realtime".into());
    row.extra.insert("rate_hz".into(), 1000.into());
    rows.push(row);
    Ok(rows)
}

struct LoopFigures {
    round_trip: hil_runtime::stats::Percentiles,
    ticks_per_s: f64,
    misses: u64,
    misses_steal: Option<u64>,
    sensor_signals: usize,
}

/// The EMPS loop with its plant here and its controller on the pair's other host.
fn remote_controller(
    pair: &VethPair,
    out: &Path,
    name: &str,
    settings: &str,
) -> anyhow::Result<LoopFigures> {
    let dir = out.join(format!("cross-host-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let config = dir.join("loop.toml");
    std::fs::write(
        &config,
        format!(
            "[loop]\nname = \"bx{}{name}\"\n{settings}\n\
             [hosts.target]\nendpoint = \"tcp/{}:{PORT}\"\nruns = [\"plant\"]\n\
             [hosts.desk]\nendpoint = \"tcp/{}:{PORT}\"\nruns = [\"ctrl\"]\n\
             [gateway]\nattach_timeout_s = 30\n",
            std::process::id() % 10_000,
            pair.here,
            pair.there
        ),
    )?;
    let arg = |p: &Path| p.display().to_string();
    let up = |host: &str| -> Vec<String> {
        [
            "up",
            "--quiet",
            "--no-logger",
            "--host",
            host,
            "--config",
            &arg(&config),
            "--out",
            &arg(&dir.join(host)),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let mut desk = pair.spawn_host(&up("desk"), &dir.join("desk-tmp"))?;
    let target = Command::new(super::hil_exe()?)
        .args(up("target"))
        .output()
        .context("running the target's side")?;
    let desk_ok = desk.wait()?.success();
    if !target.status.success() || !desk_ok {
        bail!(
            "the cross-host loop ({name}) failed: {}",
            String::from_utf8_lossy(&target.stderr).trim()
        );
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("target/summary.json"))?)?;
    let plan = hil_plan::Plan::load(&hil_plan::settings::LoopArgs {
        config: Some(config),
        ..Default::default()
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(LoopFigures {
        round_trip: serde_json::from_value(summary["sensor_to_command_ns"].clone())?,
        ticks_per_s: summary["ticks_per_s"].as_f64().unwrap_or(0.0),
        misses: summary["deadline_misses"].as_u64().unwrap_or(0),
        misses_steal: summary["misses_steal"].as_u64(),
        sensor_signals: plan.layouts.sensor.len(),
    })
}
