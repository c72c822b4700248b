//! The positioning rig of the LQG friction compensation study: the experiment command, and
//! the same schemes as loops of real processes.

use std::path::Path;

use hil_scenarios::{ForceStepConfig, Scenario, ScenarioConfig, TrackConfig};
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
    let rate_hz = report["rate_hz"].as_f64().expect("rate_hz");
    for scheme in SCHEMES {
        for (track, scenario) in [
            ("I", ScenarioConfig::Track1(TrackConfig::default())),
            ("II", ScenarioConfig::Track2(TrackConfig::default())),
            (
                "force_step",
                ScenarioConfig::ForceStep(ForceStepConfig::default()),
            ),
        ] {
            let run = run_of(&report, scheme, track);
            let peak = run["peak_error_m"].as_f64().expect("peak_error_m");
            assert!(peak > 0.0 && peak < 1e-3, "{scheme} {track}: {run}");
            // `stable` says whether the run's standstill was judged stable.
            assert_eq!(
                run["stable"].as_bool(),
                Some(run["outcome"] == "stable"),
                "{scheme} {track}: {run}"
            );
            // The fall time, from the peak to the error's first zero crossing, is a time after
            // the peak and before the run's end, or null: the error never returned.
            let length_s = Scenario::new(&scenario, rate_hz)
                .expect("the study's scenario")
                .natural_ticks() as f64
                / rate_hz;
            let peak_at = run["peak_time_s"].as_f64().expect("peak_time_s");
            match &run["fall_time_s"] {
                serde_json::Value::Null => {}
                fall => {
                    let fall = fall.as_f64().unwrap_or(f64::NAN);
                    assert!(
                        fall > 0.0 && peak_at + fall < length_s,
                        "{scheme} {track}: fall time {fall} s after a peak at {peak_at} s \
                         of a {length_s} s run: {run}"
                    );
                }
            }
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
    // The paper's conclusions, each as the report judges it from its own figures.
    let verdicts = |claim: &str| -> Vec<bool> {
        report["conclusions"]
            .as_array()
            .expect("conclusions")
            .iter()
            .filter(|c| c["claim"] == claim)
            .map(|c| c["holds"].as_bool().expect("holds"))
            .collect()
    };
    let value = |scheme: &str, track: &str, k: &str| run_of(&report, scheme, track)[k].as_f64();
    // Track II: the nonlinear adaptive scheme has the smallest peak error and the shortest fall
    // time, as the paper says.
    let smallest = |k: &str| {
        SCHEMES
            .into_iter()
            .filter_map(|s| value(s, "II", k).map(|v| (s, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(s, _)| s)
    };
    assert_eq!(smallest("peak_error_m"), Some("nonlinear_adaptive"));
    assert_eq!(smallest("fall_time_s"), Some("nonlinear_adaptive"));
    assert_eq!(
        verdicts(
            "the nonlinear adaptive scheme gives the smallest peak error and fall time on track II"
        ),
        [true]
    );
    // The force step: disturbance feedforward rejects it faster than integral feedback (a
    // smaller integral of |error|), but not "much faster", less than half, as the paper says:
    // measured 0.160 against 0.253 µm·s (README).
    let iae = |scheme: &str| value(scheme, "force_step", "iae_m_s").expect("iae_m_s");
    assert!(iae("disturbance_ff") < iae("integral"));
    assert_eq!(
        verdicts(
            "disturbance feedforward rejects the force step much faster than integral feedback"
        ),
        [2.0 * iae("disturbance_ff") < iae("integral")]
    );
    // The residual-based schemes are the least robust: more of the nominal filter's runs with
    // the load inertia or the stiffness 20 % off are not stable than of any other scheme.
    let not_stable = |scheme: &str| {
        report["robustness"]
            .as_array()
            .expect("robustness")
            .iter()
            .filter(|r| r["scheme"] == scheme && r["residual_gain"] == 1.0)
            .filter(|r| r["outcome"] != "stable")
            .count()
    };
    let worst_other = SCHEMES
        .into_iter()
        .filter(|s| !s.starts_with("residual"))
        .map(not_stable)
        .max();
    assert!(
        Some(not_stable("residual").max(not_stable("residual_plus_ff"))) > worst_other,
        "{}",
        report["robustness"]
    );
    assert_eq!(
        verdicts("the residual-based scheme is the least robust"),
        [true]
    );
    // The adaptation's convergence (checked above), for each adaptive scheme.
    assert_eq!(
        verdicts("M_s+ / M_s- converge to the plant's break-away torques"),
        vec![true; report["adaptation"].as_array().map_or(0, Vec::len)]
    );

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
