//! The positioning rig of the LQG friction compensation study: the experiment command, and
//! the same schemes as loops of real processes.

use std::path::Path;

use hil_tests::*;

fn experiment(dir: &Path) -> serde_json::Value {
    let json = dir.join("results.json");
    let out_dir = dir.join("report");
    hil_ok(&[
        "experiment",
        "emps",
        "--json",
        json.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    for figure in [
        "fig06-lqg-track2.png",
        "fig19-adaptation.png",
        "fig10-13-23-25-force-step.png",
    ] {
        let bytes = std::fs::read(out_dir.join(figure)).expect(figure);
        assert!(bytes.starts_with(b"\x89PNG"), "{figure} is not a PNG");
    }
    let markdown = std::fs::read_to_string(out_dir.join("report.md")).expect("report.md");
    assert!(
        markdown.contains("| nonlinear_adaptive | II |"),
        "{markdown}"
    );
    serde_json::from_slice(&std::fs::read(&json).expect("results.json")).expect("JSON")
}

fn run_of<'a>(report: &'a serde_json::Value, scheme: &str, track: &str) -> &'a serde_json::Value {
    report["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .find(|r| r["scheme"] == scheme && r["track"] == track)
        .unwrap_or_else(|| panic!("no run {scheme} / {track}"))
}

const SCHEMES: [&str; 7] = [
    "lqg",
    "integral",
    "disturbance_ff",
    "residual",
    "residual_plus_ff",
    "nonlinear_adaptive",
    "nonlinear_observer",
];

/// One experiment run, checked for what a user of the study relies on, then compared with
/// the same configurations run as multi-process loops.
#[test]
fn the_experiment_reports_every_scheme_and_the_loops_reproduce_it() {
    let dir = scratch("positioning");
    let report = experiment(&dir);
    assert_eq!(report["runs"].as_array().map(Vec::len), Some(21));
    for scheme in SCHEMES {
        for track in ["I", "II", "force_step"] {
            let run = run_of(&report, scheme, track);
            let peak = run["peak_error_m"].as_f64().expect("peak_error_m");
            assert!(peak > 0.0 && peak < 1e-3, "{scheme} {track}: {run}");
            assert!(run["stable"].is_boolean() && run.get("fall_time_s").is_some());
        }
    }
    // Friction is the reason for the study: without compensation the error never returns to
    // zero while the carriage cruises; every compensating scheme except the purely
    // residual-based one brings it back.
    assert!(run_of(&report, "lqg", "I")["fall_time_s"].is_null());
    for scheme in [
        "integral",
        "disturbance_ff",
        "nonlinear_adaptive",
        "nonlinear_observer",
    ] {
        let run = run_of(&report, scheme, "I");
        assert!(run["fall_time_s"].as_f64().is_some(), "{run}");
        assert_eq!(run["outcome"], "stable", "{run}");
    }
    // The learning phase converges, between the rig's Coulomb and break-away levels.
    for a in report["adaptation"].as_array().expect("adaptation") {
        let f = |k: &str| a[k].as_f64().unwrap();
        assert!(
            f("last_batch_change_plus") < 0.01 && f("last_batch_change_minus") < 0.01,
            "{a}"
        );
        assert!(
            f("learned_ms_plus_nm") > f("plant_coulomb_plus_nm") * 0.95,
            "{a}"
        );
        assert!(
            f("learned_ms_plus_nm") < f("plant_breakaway_plus_nm"),
            "{a}"
        );
        assert!(
            f("learned_ms_minus_nm") < f("plant_coulomb_minus_nm") * 0.95,
            "{a}"
        );
        assert!(
            f("learned_ms_minus_nm") > f("plant_breakaway_minus_nm"),
            "{a}"
        );
    }
    assert_eq!(report["ltr"].as_array().map(Vec::len), Some(5));
    assert_eq!(report["robustness"].as_array().map(Vec::len), Some(30));
    assert!(report["conclusions"].as_array().map(Vec::len) >= Some(4));

    // The loops: lockstep over iceoryx2 gives the batch run's peak error to the last bit.
    let learned = report["adaptation"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["scheme"] == "nonlinear_adaptive")
        .unwrap();
    let config = dir.join("adaptive.toml");
    std::fs::write(
        &config,
        format!(
            "[rig]\nkind = \"emps-lqg\"\n[controller]\nkind = \"nonlinear_adaptive\"\n\
             initial_ms_plus_nm = {:?}\ninitial_ms_minus_nm = {:?}\n",
            learned["learned_ms_plus_nm"].as_f64().unwrap(),
            learned["learned_ms_minus_nm"].as_f64().unwrap()
        ),
    )
    .unwrap();
    let cases = [
        ("disturbance_ff", "track2", "II", None),
        ("integral", "force-step", "force_step", None),
        (
            "nonlinear_adaptive",
            "track2",
            "II",
            Some(config.to_str().unwrap()),
        ),
    ];
    for (scheme, scenario, track, config) in cases {
        let out = dir.join(format!("up-{scheme}-{scenario}"));
        let name = loop_name(&format!("pos-{}", &scheme[..3]));
        let mut args = vec![
            "up",
            "--plant",
            "sim",
            "--rig",
            "emps-lqg",
            "--controller",
            scheme,
            "--scenario",
            scenario,
            "--mode",
            "lockstep",
            "--loop",
            &name,
            "--quiet",
        ];
        let out_s = out.display().to_string();
        args.extend(["--out", &out_s]);
        if let Some(c) = config {
            args.extend(["--config", c]);
        }
        hil_ok(&args);
        let summary = summary(&out);
        assert_eq!(summary["rate_hz"].as_f64(), Some(1e9 / 300_000.0));
        let batch = run_of(&report, scheme, track)["peak_error_m"]
            .as_f64()
            .unwrap();
        let looped = summary["tracking"]["max_abs_error"].as_f64().unwrap();
        assert_eq!(
            looped, batch,
            "{scheme} {scenario}: loop {looped:e} vs batch {batch:e}"
        );
        // The simulation's truth is recorded on its own stream, which only the logger reads;
        // the controller's sensor stream holds what the rig's sensors measure.
        let rec = recording(&out.join("run.mcap"));
        assert_eq!(
            rec.channel("sensor").unwrap().fields,
            ["time_s", "position_m", "tacho_v"]
        );
        assert_eq!(
            rec.channel("truth").unwrap().fields,
            ["time_s", "true_position_m", "true_friction_nm"]
        );
        let readers: Vec<&String> = summary["streams"]["truth"]["received"]
            .as_object()
            .unwrap()
            .keys()
            .collect();
        assert_eq!(readers, ["logger"], "{}", summary["streams"]["truth"]);
        // The controller's estimates are recorded beside the command, readable by others.
        let ticks = rec.channel("command").unwrap().ticks.len() as u64;
        let checked = python_check(&out.join("run.mcap"), ticks);
        assert_eq!(checked.matches("complete;").count(), 4, "{checked}");
    }
}

#[test]
fn lqg_schemes_refuse_other_rigs() {
    let out = hil(&["run", "--rig", "emps", "--controller", "nonlinear_adaptive"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("emps-lqg"), "{err}");
}
