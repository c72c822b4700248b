//! `hil replay`: a recording's sensor and reference streams through the real controller
//! process, with no plant. The controller that made a recording repeats it bit for bit; a
//! changed gain shows from the tick where it first matters.

use std::path::Path;

use hil_tests::*;

fn replay_json(dir: &Path) -> serde_json::Value {
    let text = std::fs::read(dir.join("replay.json")).expect("replay.json");
    serde_json::from_slice(&text).expect("replay.json is JSON")
}

/// `hil up` of a lockstep loop with `args`, recorded in `dir/run`.
fn recorded(dir: &Path, test: &str, args: &[&str]) -> std::path::PathBuf {
    let out = dir.join("run");
    let name = loop_name(test);
    let mut all = vec!["up", "--plant", "sim", "--loop", &name, "--quiet"];
    all.extend(args);
    let out_s = out.display().to_string();
    all.extend(["--out", &out_s]);
    hil_ok(&all);
    out.join("run.mcap")
}

#[test]
fn replaying_a_recording_through_its_own_controller_gives_the_same_commands_bit_for_bit() {
    for (test, args, signals) in [
        (
            "replay-emps",
            vec!["--scenario", "emps-train", "--ticks", "6000"],
            4,
        ),
        (
            "replay-lqg",
            vec![
                "--rig",
                "emps-lqg",
                "--controller",
                "nonlinear_observer",
                "--scenario",
                "track2",
                "--ticks",
                "6000",
            ],
            0,
        ),
        (
            "replay-obac",
            vec![
                "--rig",
                "ells",
                "--controller",
                "obac",
                "--scenario",
                "dynamic",
                "--ticks",
                "10000",
            ],
            0,
        ),
    ] {
        let dir = scratch(test);
        let mcap = recorded(&dir, test, &args);
        let out = dir.join("replay");
        let json = dir.join("r.json");
        let output = hil_ok(&[
            "replay",
            mcap.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
            "--check",
        ]);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(stdout.contains("bit for bit"), "{test}: {stdout}");
        let result: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(
            result,
            replay_json(&out),
            "--json and the run directory agree"
        );
        let ticks = recording(&mcap).channel("command").unwrap().ticks.len() as u64;
        assert_eq!(result["ticks"].as_u64(), Some(ticks), "{test}");
        assert!(result["first_differing_tick"].is_null(), "{test}: {result}");
        let diffs = result["max_abs_difference"].as_object().unwrap();
        if signals > 0 {
            assert_eq!(
                diffs.len(),
                signals,
                "{test}: every command signal compared"
            );
        }
        assert!(!diffs.is_empty());
        assert!(
            diffs.values().all(|d| d.as_f64() == Some(0.0)),
            "{test}: {result}"
        );
        // The replay's own recording carries the new commands: here, the recorded bytes.
        let replayed = recording(&out.join("replay.mcap"));
        let original = recording(&mcap);
        for stream in ["sensor", "reference", "command"] {
            assert!(
                replayed.channel(stream).unwrap().payloads
                    == original.channel(stream).unwrap().payloads,
                "{test}: {stream}"
            );
        }
    }
}

#[test]
fn a_changed_gain_differs_from_the_first_tick_with_a_position_error_on() {
    let dir = scratch("replay-gain");
    let mcap = recorded(
        &dir,
        "replay-gain",
        &["--scenario", "emps-train", "--ticks", "4000"],
    );
    let config = dir.join("stiffer.toml");
    std::fs::write(
        &config,
        "[controller]\nkind = \"cascade\"\nkp_1_s = 200.0\n",
    )
    .unwrap();
    let out = dir.join("replay");
    let output = hil(&[
        "replay",
        mcap.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--check",
    ]);
    assert_eq!(
        output.status.code(),
        Some(1),
        "--check fails on a difference"
    );
    let result = replay_json(&out);
    // ν = kv·(kp·e − v̂): a different kp changes ν at the first tick where e ≠ 0, not before;
    // the applied command vir follows one sample later (the cascade's delay).
    let rec = recording(&mcap);
    let error = rec
        .channel("command")
        .unwrap()
        .column("position_error_m")
        .unwrap();
    let first_error = error
        .iter()
        .position(|e| *e != 0.0)
        .expect("the reference moves") as u64;
    assert_eq!(
        result["first_differing_tick"].as_u64(),
        Some(first_error),
        "{result}"
    );
    let d = &result["max_abs_difference"];
    assert!(d["nu_v"].as_f64().unwrap() > 0.0, "{result}");
    assert!(d["vir_v"].as_f64().unwrap() > 0.0, "{result}");
    // The position error is the recorded sensor against the recorded reference: no replay
    // changes it.
    assert_eq!(d["position_error_m"].as_f64(), Some(0.0), "{result}");
    let vir = recording(&out.join("replay.mcap"));
    let replayed = vir
        .channel("command")
        .unwrap()
        .column("vir_v")
        .unwrap()
        .to_vec();
    let recorded_vir = rec.channel("command").unwrap().column("vir_v").unwrap();
    let k = first_error as usize;
    assert_eq!(
        replayed[..=k],
        recorded_vir[..=k],
        "vir is delayed by one sample"
    );
    assert_ne!(replayed[k + 1], recorded_vir[k + 1]);
}

#[test]
fn a_recording_through_a_real_time_drive_bridge_replays_bit_for_bit() {
    let host = DriveHost::new(9);
    let dir = scratch("replay-drive");
    let name = loop_name("replay-drive");
    let report = dir.join("emu.json");
    // Lost frames make the bridge publish held sensor samples: the controller answered them,
    // so the replay must too.
    let (mut emu, url) = host.emulator(&["--drop", "0.01", "--seed", "5"], &report);
    let run = dir.join("run");
    hil_ok(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--mode",
        "realtime",
        "--scenario",
        "emps-train",
        "--duration",
        "3",
        "--loop",
        &name,
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(emu.wait_for_exit(std::time::Duration::from_secs(40)));
    let s = summary(&run);
    assert!(
        s["link"]["held"].as_u64().unwrap_or(0) > 0,
        "the drive lost frames: {}",
        s["link"]
    );
    let out = dir.join("replay");
    hil_ok(&[
        "replay",
        run.join("run.mcap").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--check",
    ]);
    let result = replay_json(&out);
    assert_eq!(result["ticks"].as_u64(), Some(3000), "{result}");
    assert!(result["first_differing_tick"].is_null(), "{result}");
}

#[test]
fn a_file_that_is_not_a_recording_is_refused_with_one_line() {
    let dir = scratch("replay-bad");
    let bad = dir.join("notes.mcap");
    std::fs::write(&bad, "not an mcap file").unwrap();
    let output = hil(&[
        "replay",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("notes.mcap"), "{err}");

    let config = dir.join("rig-only.toml");
    std::fs::write(&config, "[rig]\nkind = \"emps\"\n").unwrap();
    let mcap = recorded(&dir, "replay-bad", &["--ticks", "200"]);
    let output = hil(&[
        "replay",
        mcap.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.join("r").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("rig-only.toml: no [controller]"), "{err}");
}
