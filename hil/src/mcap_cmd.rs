//! `hil mcap info`: what a recording holds, per channel, and whether any tick is missing;
//! `hil mcap recover`: a recording whose writer died, made whole again; `hil mcap join`: a
//! recording's parts in one file.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use hil_recording::Recording;
use hil_recording::writer::CONTINUES;
use hil_runtime::cli::BadInput;

pub fn info(path: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let recording = Recording::read(path).map_err(BadInput::from_display)?;
    // A recording starts at tick 0; one that continues a dead logger's file starts where every
    // stream still held its samples, the same tick for all.
    let continues = recording
        .metadata
        .get(CONTINUES)
        .and_then(|m| m.get("file"));
    let start = match continues {
        Some(_) => recording
            .channels
            .iter()
            .filter_map(|c| c.ticks.first().copied())
            .max(),
        None => Some(0),
    };
    let mut channels = Vec::new();
    let mut incomplete = false;
    for c in &recording.channels {
        let (gaps, repeats) = c.gaps_and_repeats();
        let first = c.ticks.first().copied();
        let last = c.ticks.last().copied();
        incomplete |= !gaps.is_empty() || repeats > 0 || first.is_some_and(|f| Some(f) != start);
        channels.push(serde_json::json!({
            "topic": c.topic,
            "schema": c.schema.lines().collect::<Vec<_>>(),
            "messages": c.ticks.len(),
            "first_tick": first,
            "last_tick": last,
            "gaps": gaps,
            "repeated_ticks": repeats,
        }));
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "file": recording.path,
                "has_summary": recording.has_summary,
                "metadata": recording.metadata,
                "channels": channels,
                "parameters": recording.parameters.iter().map(|p| serde_json::json!({
                    "tick": p.tick,
                    "name": p.name,
                    "old": p.old,
                    "new": p.new,
                    "unit": p.unit,
                    "source": p.source,
                })).collect::<Vec<_>>(),
            }))?
        );
    } else {
        println!(
            "{}: {} channels, summary and index {}",
            recording.path,
            recording.channels.len(),
            if recording.has_summary {
                "present"
            } else {
                "MISSING"
            }
        );
        if let Some(meta) = recording.loop_metadata() {
            let get = |k: &str| meta.get(k).map(String::as_str).unwrap_or("?");
            println!(
                "  loop {}  mode {}  rig {}  controller {}  scenario {}  rate {} Hz  contract v{}",
                get("loop"),
                get("mode"),
                get("rig"),
                get("controller"),
                get("scenario"),
                get("rate_hz"),
                get("contract_version")
            );
        }
        if let (Some(earlier), Some(start)) = (continues, start) {
            println!(
                "  continues {earlier} from tick {start} (its logger died while the loop ran)"
            );
        }
        for (c, j) in recording.channels.iter().zip(&channels) {
            let gaps = j["gaps"].as_array().map_or(0, Vec::len);
            println!(
                "  {:<28} {:>9} msgs  ticks {}..{}  gaps {}  repeats {}  fields {}",
                c.topic,
                c.ticks.len(),
                j["first_tick"],
                j["last_tick"],
                gaps,
                j["repeated_ticks"],
                c.fields.join(",")
            );
        }
        for p in &recording.parameters {
            println!(
                "  parameter at tick {}: {} {} → {}{} ({})",
                p.tick,
                p.name,
                p.old,
                p.new,
                crate::set::unit_suffix(&p.unit),
                p.source
            );
        }
    }
    Ok(if incomplete {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `hil mcap recover`: see [`hil_recording::recover`].
pub fn recover(path: &Path, out: Option<&Path>) -> anyhow::Result<ExitCode> {
    let target = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| path.with_extension("recovered.mcap"));
    let recovered = hil_recording::recover(path, &target).map_err(BadInput::from_display)?;
    let total: u64 = recovered.messages.values().sum();
    println!(
        "{}: {total} messages in {} channels recovered into {}{}",
        path.display(),
        recovered.messages.len(),
        target.display(),
        recovered.ended_by.map_or(String::new(), |e| format!(
            " (the file ends inside a record: {e})"
        ))
    );
    for (topic, n) in &recovered.messages {
        println!("  {topic:<28} {n:>9} msgs");
    }
    Ok(ExitCode::SUCCESS)
}

/// `hil mcap join`: see [`hil_recording::join`]. Exit 1 when some tick is in no part (what the
/// parts hold is written all the same).
pub fn join(parts: &[PathBuf], out: &Path) -> anyhow::Result<ExitCode> {
    let parts = match parts {
        [first] if !first.exists() => {
            return Err(BadInput(format!("{}: no such file", first.display())).into());
        }
        [first] => hil_recording::join::parts_of(first),
        many => many.to_vec(),
    };
    let same = |a: &Path, b: &Path| {
        a == b
            || a.canonicalize()
                .ok()
                .is_some_and(|a| b.canonicalize().ok() == Some(a))
    };
    if parts.iter().any(|p| same(p, out)) {
        return Err(BadInput(format!("--out {}: is one of the parts", out.display())).into());
    }
    let joined = hil_recording::join::join(&parts, out).map_err(BadInput::from_display)?;
    let names: Vec<String> = parts.iter().map(|p| p.display().to_string()).collect();
    println!(
        "{} parts ({}) joined into {}: ticks 0..{}, ended {}",
        parts.len(),
        names.join(", "),
        out.display(),
        joined.ticks,
        joined.ended
    );
    for (from, to) in &joined.missing {
        eprintln!("hil mcap join: ticks {from}..={to} are in no part");
    }
    Ok(if joined.missing.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
