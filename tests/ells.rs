//! The load simulator of the OBAC study: the experiment command, the calibration of its NFC
//! baseline against the paper, and the same controllers as loops of real processes.

use hil_tests::*;

fn run_of<'a>(
    report: &'a serde_json::Value,
    scenario: &str,
    controller: &str,
) -> &'a serde_json::Value {
    report["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .find(|r| r["scenario"] == scenario && r["controller"] == controller)
        .unwrap_or_else(|| panic!("no run {scenario} / {controller}"))
}

#[test]
fn the_experiment_reports_the_four_tables_and_the_loops_reproduce_them() {
    let dir = scratch("ells");
    let json = dir.join("results.json");
    let out = dir.join("report");
    hil_ok(&[
        "experiment",
        "ells",
        "--json",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("results.json")).expect("JSON");
    assert_eq!(report["runs"].as_array().map(Vec::len), Some(12));
    for figure in ["fig5a-static-force.png", "fig8d-frequency-zeta.png"] {
        let bytes = std::fs::read(out.join(figure)).expect(figure);
        assert!(bytes.starts_with(b"\x89PNG"), "{figure}");
    }
    let markdown = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for table in ["Table 2", "Table 3", "Table 4", "Table 5"] {
        assert!(markdown.contains(table), "{table} missing");
    }
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k}: {r}"));
    for scenario in ["static", "dynamic", "out_of_phase", "frequency"] {
        let nfc = run_of(&report, scenario, "nfc");
        // The calibration, on Tables 2-3: NFC's lag and error are of the paper's NFC's order
        // (tens of degrees, ~150 N), within a factor of two.
        if ["static", "dynamic"].contains(&scenario) {
            for k in ["pl_deg", "mse_n"] {
                let (ours, paper) = (f(nfc, k), f(&nfc["paper"], k));
                assert!(
                    ours > paper / 2.0 && ours < paper * 2.0,
                    "{scenario} NFC {k}: {ours} vs {paper}"
                );
            }
        }
        // Friction compensation on the same rig: both compensating controllers beat NFC.
        for c in ["ffc", "obac"] {
            let run = run_of(&report, scenario, c);
            assert!(
                f(run, "mse_n") < f(nfc, "mse_n") / 3.0,
                "{scenario} {c}: {run}"
            );
            assert!(
                f(run, "pl_deg").abs() < f(nfc, "pl_deg").abs(),
                "{scenario} {c}: {run}"
            );
        }
        assert!(run_of(&report, scenario, "obac")["zeta"].is_object());
    }
    assert!(report["checks"].as_array().map(Vec::len) >= Some(8));

    // Every combination is also a loop; two of them as real processes in lockstep give the
    // batch run's error to the last bit.
    for (controller, scenario, key) in [
        ("obac", "dynamic", "dynamic"),
        ("nfc", "out-of-phase", "out_of_phase"),
    ] {
        let run_dir = dir.join(format!("up-{controller}"));
        let name = loop_name(&format!("ells-{controller}"));
        let run_s = run_dir.display().to_string();
        hil_ok(&[
            "up",
            "--plant",
            "sim",
            "--rig",
            "ells",
            "--controller",
            controller,
            "--scenario",
            scenario,
            "--mode",
            "lockstep",
            "--loop",
            &name,
            "--out",
            &run_s,
            "--quiet",
        ]);
        let summary = summary(&run_dir);
        assert_eq!(summary["rate_hz"].as_f64(), Some(5000.0));
        let looped = summary["tracking"]["rms_error"].as_f64().unwrap();
        let batch = f(run_of(&report, key, controller), "loop_rms_error_n");
        assert_eq!(looped, batch, "{controller} {scenario}");
        let rec = recording(&run_dir.join("run.mcap"));
        let command = rec.channel("command").expect("command channel");
        assert_eq!(command.ticks.len(), 50_001);
    }
}

#[test]
fn load_simulator_controllers_refuse_other_rigs() {
    let out = hil(&["run", "--rig", "emps", "--controller", "obac"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("`ells`"), "{err}");
}
