//! Lockstep loops of real processes over real iceoryx2 services.

use hil_tests::*;

/// Every stream of a 20 000-tick multi-process run holds ticks 0..19999 exactly once, in
/// order, and the summary counts no loss; an independent reader agrees.
#[test]
fn twenty_thousand_ticks_lose_nothing() {
    let dir = scratch("lockstep-20k");
    let name = loop_name("20k");
    let out = dir.display().to_string();
    hil_ok(&[
        "up", "--plant", "sim", "--mode", "lockstep", "--ticks", "20000", "--loop", &name, "--out",
        &out, "--quiet",
    ]);
    let summary = summary(&dir);
    assert_eq!(summary["ticks"], 20000);
    assert_eq!(summary["lost"], 0);
    for stream in ["reference", "sensor", "truth", "command"] {
        let s = &summary["streams"][stream];
        assert_eq!(s["logged"], 20000, "{stream}: {s}");
        for (process, n) in s["received"].as_object().expect("received") {
            assert!(
                n.as_u64() >= Some(20000),
                "{process} got {n} {stream} samples"
            );
        }
    }
    let rec = recording(&dir.join("run.mcap"));
    assert!(rec.has_summary);
    assert_eq!(rec.channels.len(), 4);
    for channel in &rec.channels {
        assert!(
            channel.topic.starts_with(&format!("/hil/{name}/")),
            "{}",
            channel.topic
        );
        let expected: Vec<u64> = (0..20000).collect();
        assert_eq!(channel.ticks, expected, "{}", channel.topic);
    }
    let checked = python_check(&dir.join("run.mcap"), 20000);
    assert_eq!(checked.matches("complete;").count(), 4, "{checked}");
}

/// `hil up --mode lockstep` and `hil run` of one configuration write the same bytes.
#[test]
fn multi_process_lockstep_is_bit_identical_to_in_process() {
    let dir = scratch("lockstep-vs-run");
    let name = loop_name("same");
    let up_dir = dir.join("up").display().to_string();
    let run_dir = dir.join("run").display().to_string();
    let common = ["--loop", name.as_str(), "--scenario", "p2p", "--quiet"];
    let mut up = vec![
        "up", "--plant", "sim", "--mode", "lockstep", "--out", &up_dir,
    ];
    up.extend(common);
    let mut run = vec!["run", "--out", &run_dir];
    run.extend(common);
    hil_ok(&up);
    hil_ok(&run);
    let a = recording(&dir.join("up/run.mcap"));
    let b = recording(&dir.join("run/run.mcap"));
    for stream in ["sensor", "truth", "command", "reference"] {
        let (ca, cb) = (a.channel(stream).unwrap(), b.channel(stream).unwrap());
        assert!(!ca.payloads.is_empty());
        assert_eq!(ca.payloads.len(), cb.payloads.len(), "{stream}");
        let first_difference = ca
            .payloads
            .iter()
            .zip(&cb.payloads)
            .position(|(x, y)| x != y);
        assert_eq!(first_difference, None, "{stream} payloads differ");
    }
    let bytes_up = std::fs::read(dir.join("up/run.mcap")).unwrap();
    let bytes_run = std::fs::read(dir.join("run/run.mcap")).unwrap();
    assert!(bytes_up == bytes_run, "whole files differ");
}

/// Every rig, named alone (`--rig X`: its own controller and scenario) or described in a file:
/// a lockstep `hil up` writes the same bytes as `hil run` of the same loop.
#[test]
fn every_rig_alone_runs_and_lockstep_is_bit_identical_to_in_process() {
    let lab_axis = format!("{}/../docs/rigs/lab-axis.toml", env!("CARGO_MANIFEST_DIR"));
    for (label, loop_args) in [
        ("emps-lqg", vec!["--rig", "emps-lqg"]),
        ("ells", vec!["--rig", "ells"]),
        ("lab-axis", vec!["--config", lab_axis.as_str()]),
    ] {
        let dir = scratch(&format!("every-rig-{label}"));
        let name = loop_name(&format!("rig-{label}"));
        let (up_dir, run_dir) = (dir.join("up"), dir.join("run"));
        let (up_dir, run_dir) = (up_dir.display().to_string(), run_dir.display().to_string());
        let mut common = vec!["--loop", name.as_str(), "--ticks", "3000", "--quiet"];
        common.extend(&loop_args);
        let mut up = vec![
            "up", "--plant", "sim", "--mode", "lockstep", "--out", &up_dir,
        ];
        up.extend(&common);
        let mut run = vec!["run", "--out", &run_dir];
        run.extend(&common);
        hil_ok(&up);
        hil_ok(&run);
        let bytes_up = std::fs::read(dir.join("up/run.mcap")).unwrap();
        let bytes_run = std::fs::read(dir.join("run/run.mcap")).unwrap();
        let recording = recording(&dir.join("up/run.mcap"));
        assert_eq!(
            recording.channel("command").map(|c| c.payloads.len()),
            Some(3000),
            "{label}: every tick commanded"
        );
        assert!(
            bytes_up == bytes_run,
            "{label}: hil up and hil run recordings differ"
        );
    }
}

/// Two loops with different names run at the same time and neither disturbs the other: each
/// produces exactly what it produces alone.
#[test]
fn two_loops_side_by_side_do_not_interfere() {
    let dir = scratch("two-loops");
    let loops = [
        (loop_name("a"), "emps-train", "8000"),
        (loop_name("b"), "p2p", "5000"),
    ];
    let children: Vec<_> = loops
        .iter()
        .map(|(name, scenario, ticks)| {
            let out = dir.join(name).display().to_string();
            std::process::Command::new(bin("hil"))
                .args([
                    "up",
                    "--plant",
                    "sim",
                    "--loop",
                    name,
                    "--scenario",
                    scenario,
                ])
                .args(["--ticks", ticks, "--out", &out, "--quiet"])
                .spawn()
                .expect("start hil up")
        })
        .collect();
    for mut child in children {
        assert!(child.wait().unwrap().success());
    }
    for (name, scenario, ticks) in &loops {
        let alone = dir.join(format!("{name}-alone")).display().to_string();
        hil_ok(&[
            "run",
            "--loop",
            name,
            "--scenario",
            scenario,
            "--ticks",
            ticks,
            "--out",
            &alone,
            "--quiet",
        ]);
        let together = std::fs::read(dir.join(name).join("run.mcap")).unwrap();
        let by_itself = std::fs::read(dir.join(format!("{name}-alone")).join("run.mcap")).unwrap();
        assert!(
            together == by_itself,
            "loop {name} was disturbed by the other"
        );
        assert_eq!(summary(&dir.join(name))["lost"], 0);
    }
}
