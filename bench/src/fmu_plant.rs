//! The plant as an FMU beside the native plant, in one run: the EMPS rig's plant exported by
//! `hil export-fmu` (FMI 3.0 and 2.0) and loaded by the plant process, against `--plant sim`,
//! on the same loop — lockstep ticks per second, the model's cost per tick, and the real-time
//! round trip from sensor k to command k at 1 kHz with its misses.

use std::path::Path;

use anyhow::Context;
use serde_json::json;

use crate::{Row, percentiles, read_json, run_hil};

/// Whether `hil export-fmu` can write an FMU here (the lab's binary and the FMU library are
/// built beside this one).
pub fn available() -> bool {
    ["hil-lab", "libhil_fmu_plant.so"]
        .iter()
        .all(|b| hil_runtime::cli::installed(b).is_some())
}

/// Row names and the plant each loop runs: the native plant, or an exported FMU's version.
const PLANTS: [(&str, Option<&str>); 3] = [
    ("native_plant", None),
    ("fmu3_plant", Some("3")),
    ("fmu2_plant", Some("2")),
];

pub fn rows(out: &Path, quick: bool) -> anyhow::Result<Vec<Row>> {
    let ticks = if quick { "20000" } else { "200000" };
    let seconds = if quick { "2" } else { "10" };
    let name = format!("bench{}", std::process::id());
    let frame = std::mem::size_of::<hil_contract::Frame>();
    let mut rows = Vec::new();
    for (label, fmi) in PLANTS {
        let dir = out.join(format!("plant-{label}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let fmu = dir.join("emps.fmu").display().to_string();
        let plant: Vec<&str> = match fmi {
            Some(version) => {
                run_hil(&[
                    "export-fmu",
                    "--rig",
                    "emps",
                    "--fmi",
                    version,
                    "--out",
                    &fmu,
                ])
                .with_context(|| format!("exporting the EMPS FMU (FMI {version})"))?;
                vec!["--plant", "fmu", "--fmu", &fmu]
            }
            None => vec!["--plant", "sim"],
        };
        eprintln!(
            "bench: the EMPS plant as {label}, lockstep {ticks} ticks and real time at 1 kHz for {seconds} s"
        );
        let up = |mode: &str, extra: &[&str]| -> anyhow::Result<serde_json::Value> {
            let run = dir.join(mode).display().to_string();
            let mut args = vec![
                "up",
                "--loop",
                &name,
                "--quiet",
                "--out",
                &run,
                "--rig",
                "emps",
                "--scenario",
                "emps-train",
                "--controller",
                "cascade",
                "--mode",
                mode,
            ];
            args.extend(&plant);
            args.extend(extra);
            run_hil(&args).with_context(|| format!("{label} in {mode}"))?;
            read_json(&dir.join(mode).join("summary.json"))
        };
        let s = up("lockstep", &["--ticks", ticks])?;
        let mut row = Row::new(
            "fmu_plant",
            label,
            frame,
            "sensor_to_command",
            percentiles(&s["sensor_to_command_ns"]),
        );
        row.ticks_per_s = s["ticks_per_s"].as_f64();
        row.misses = Some(0);
        row.extra.insert("lost".into(), s["lost"].clone());
        row.extra
            .insert("model_step_ns".into(), s["model_step_ns"].clone());
        rows.push(row);
        let s = up(
            "realtime",
            &[
                "--rate-hz",
                "1000",
                "--duration",
                seconds,
                "--no-rt-priority",
            ],
        )?;
        let mut row = Row::new(
            "fmu_plant_realtime",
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
        row.extra
            .insert("model_step_ns".into(), s["model_step_ns"].clone());
        rows.push(row);
    }
    Ok(rows)
}

/// Each FMU plant beside the native one: lockstep throughput, the model's step and the
/// real-time round trip, as ratios.
pub fn print_ratios(rows: &[Row]) {
    let find = |scenario: &str, transport: &str| {
        rows.iter()
            .find(|r| r.scenario == scenario && r.transport == transport)
    };
    let (Some(lockstep), Some(realtime)) = (
        find("fmu_plant", "native_plant"),
        find("fmu_plant_realtime", "native_plant"),
    ) else {
        return;
    };
    let step = |r: &Row, p: &str| {
        r.extra
            .get("model_step_ns")
            .and_then(|m| m[p].as_u64())
            .unwrap_or(0)
    };
    for (label, _) in &PLANTS[1..] {
        let (Some(l), Some(r)) = (find("fmu_plant", label), find("fmu_plant_realtime", label))
        else {
            continue;
        };
        let ratio = |a: u64, b: u64| a as f64 / b.max(1) as f64;
        println!(
            "{label} / native plant: lockstep ticks/s {:.2}; model step p50 {:.2} ({} vs {} ns), p99 {:.2}; real-time 1 kHz round trip p50 {:.2}, p99 {:.2}; misses {} vs {}",
            l.ticks_per_s.unwrap_or(0.0) / lockstep.ticks_per_s.unwrap_or(1.0).max(1e-9),
            ratio(step(l, "p50_ns"), step(lockstep, "p50_ns")),
            step(l, "p50_ns"),
            step(lockstep, "p50_ns"),
            ratio(step(l, "p99_ns"), step(lockstep, "p99_ns")),
            ratio(r.p50_ns, realtime.p50_ns),
            ratio(r.p99_ns, realtime.p99_ns),
            r.misses.unwrap_or(0),
            realtime.misses.unwrap_or(0)
        );
    }
}
