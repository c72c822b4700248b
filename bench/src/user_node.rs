//! Controllers of the user's beside the built-in one, in one run: the EMPS cascade written in
//! Rust, C and Python (`examples/cascade-*`) through the node library, and the built-in
//! `cascade` in `hil-ctrl`, on the same loop — lockstep ticks per second, and the real-time
//! round trip from sensor k to command k at 1 kHz with its misses.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::json;

use crate::{Row, percentiles, read_json, run_hil};

/// The examples beside this build's sources: the bench measures the ones of its checkout.
fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// Whether the examples are there to run (an install without its checkout has none).
pub fn available() -> bool {
    examples().join("cascade-rust/loop.toml").is_file()
}

/// Row names and the loop each runs: the built-in controller's flags, or an example's file.
const CONTROLLERS: [(&str, Option<&str>); 4] = [
    ("builtin_cascade", None),
    ("rust_node", Some("cascade-rust")),
    ("c_node", Some("cascade-c")),
    ("python_node", Some("cascade-python")),
];

/// `hil up` of `controller`'s loop with `extra` flags into `dir`; its summary.
fn up(
    controller: Option<&str>,
    dir: &Path,
    name: &str,
    extra: &[&str],
) -> anyhow::Result<serde_json::Value> {
    let out = dir.display().to_string();
    let file = controller.map(|c| examples().join(c).join("loop.toml").display().to_string());
    let mut args = vec!["up", "--loop", name, "--quiet", "--out", &out];
    match &file {
        Some(file) => args.extend(["--config", file.as_str()]),
        None => args.extend([
            "--plant",
            "sim",
            "--rig",
            "emps",
            "--scenario",
            "emps-train",
            "--controller",
            "cascade",
        ]),
    }
    args.extend(extra);
    run_hil(&args)?;
    read_json(&dir.join("summary.json"))
}

pub fn rows(out: &Path, quick: bool) -> anyhow::Result<Vec<Row>> {
    let ticks = if quick { "20000" } else { "200000" };
    let seconds = if quick { "2" } else { "10" };
    let name = format!("bench{}", std::process::id());
    let frame = std::mem::size_of::<hil_contract::Frame>();
    let mut rows = Vec::new();
    for (label, controller) in CONTROLLERS {
        eprintln!(
            "bench: the EMPS cascade as {label}, lockstep {ticks} ticks and real time at 1 kHz for {seconds} s"
        );
        let dir = out.join(format!("user-{label}"));
        let s = up(
            controller,
            &dir.join("lockstep"),
            &name,
            &["--mode", "lockstep", "--ticks", ticks],
        )
        .with_context(|| format!("{label} in lockstep"))?;
        let mut row = Row::new(
            "user_controller",
            label,
            frame,
            "sensor_to_command",
            percentiles(&s["sensor_to_command_ns"]),
        );
        row.ticks_per_s = s["ticks_per_s"].as_f64();
        row.misses = Some(0);
        row.extra.insert("lost".into(), s["lost"].clone());
        rows.push(row);
        let s = up(
            controller,
            &dir.join("realtime"),
            &name,
            &[
                "--mode",
                "realtime",
                "--rate-hz",
                "1000",
                "--duration",
                seconds,
                "--no-rt-priority",
            ],
        )
        .with_context(|| format!("{label} in real time"))?;
        let mut row = Row::new(
            "user_controller_realtime",
            label,
            frame,
            "sensor_to_command",
            percentiles(&s["sensor_to_command_ns"]),
        );
        row.ticks_per_s = s["ticks_per_s"].as_f64();
        row.misses = s["deadline_misses"].as_u64();
        row.misses_steal = s["misses_steal"].as_u64();
        row.extra.insert("rate_hz".into(), json!(1000.0));
        row.extra.insert("lost".into(), s["lost"].clone());
        rows.push(row);
    }
    Ok(rows)
}

/// Each user's controller beside the built-in one: lockstep throughput and the real-time
/// round trip, as ratios.
pub fn print_ratios(rows: &[Row]) {
    let find = |scenario: &str, transport: &str| {
        rows.iter()
            .find(|r| r.scenario == scenario && r.transport == transport)
    };
    let (Some(lockstep), Some(realtime)) = (
        find("user_controller", "builtin_cascade"),
        find("user_controller_realtime", "builtin_cascade"),
    ) else {
        return;
    };
    for (label, _) in &CONTROLLERS[1..] {
        let (Some(l), Some(r)) = (
            find("user_controller", label),
            find("user_controller_realtime", label),
        ) else {
            continue;
        };
        let ratio = |a: u64, b: u64| a as f64 / b.max(1) as f64;
        println!(
            "{label} / built-in cascade: lockstep ticks/s {:.2}; real-time 1 kHz round trip p50 {:.2}, p99 {:.2}, max {:.2}; misses {} vs {}",
            l.ticks_per_s.unwrap_or(0.0) / lockstep.ticks_per_s.unwrap_or(1.0).max(1e-9),
            ratio(r.p50_ns, realtime.p50_ns),
            ratio(r.p99_ns, realtime.p99_ns),
            ratio(r.max_ns, realtime.max_ns),
            r.misses.unwrap_or(0),
            realtime.misses.unwrap_or(0)
        );
    }
}
