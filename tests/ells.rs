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
        // The verdicts of the report's "paper's claims", as its own figures give them.
        let verdict = |claim: String| {
            report["checks"]
                .as_array()
                .expect("checks")
                .iter()
                .find(|c| c["claim"] == claim.as_str())
                .unwrap_or_else(|| panic!("no check `{claim}`"))["holds"]
                .as_bool()
                .expect("holds")
        };
        // Lower phase lag, maximum and rms tracking error: the three of Tables 2-5.
        let better = |a: &serde_json::Value, b: &serde_json::Value| {
            f(a, "pl_deg").abs() < f(b, "pl_deg").abs()
                && f(a, "mte_n") < f(b, "mte_n")
                && f(a, "mse_n") < f(b, "mse_n")
        };
        let (ffc, obac) = (
            run_of(&report, scenario, "ffc"),
            run_of(&report, scenario, "obac"),
        );
        // Friction compensation on the same rig: both compensating controllers beat NFC in
        // all three, as in the paper, the rms error by more than a factor of three.
        for run in [ffc, obac] {
            assert!(better(run, nfc), "{scenario}: {run}\nvs NFC {nfc}");
            assert!(f(run, "mse_n") < f(nfc, "mse_n") / 3.0, "{scenario}: {run}");
        }
        assert!(verdict(format!(
            "{scenario}: NFC is last in PL, MTE and MSE"
        )));
        // The paper's OBAC beats FFC in all three; here the two are equal within 2 % in MTE and
        // MSE (measured: 0.0-1.4 %). The force loop is so stiff (k2 = 750 and (44)'s cross term
        // -(kp/ks)·e1) that a friction error of 0.1 N·m costs about 0.1 N of force, so
        // compensating friction adaptively or not hardly matters (docs/rigs/ells.md).
        for k in ["mte_n", "mse_n"] {
            let ratio = f(obac, k) / f(ffc, k);
            assert!(
                (ratio - 1.0).abs() < 0.02,
                "{scenario} {k}: OBAC / FFC = {ratio}"
            );
        }
        assert_eq!(
            verdict(format!(
                "{scenario}: OBAC is better than FFC in PL, MTE and MSE"
            )),
            better(obac, ffc),
            "{scenario}: {obac}\nvs FFC {ffc}"
        );
        // ζ̂ stays within the projection of (50), [0.5, 2]; whether it follows the rig's
        // friction scale (mean within 10 %, correlation above 0.5) is the report's verdict
        // (measured: it does not, correlation -0.06 to 0.19, see docs/rigs/ells.md).
        let zeta = &obac["zeta"];
        assert!(
            f(zeta, "zeta_hat_min") >= 0.5 && f(zeta, "zeta_hat_max") <= 2.0,
            "{scenario}: {zeta}"
        );
        let (mean, truth) = (f(zeta, "zeta_hat_mean"), f(zeta, "true_scale_mean"));
        assert_eq!(
            verdict(format!(
                "{scenario}: OBAC's ζ̂ follows the rig's real friction scale"
            )),
            (mean - truth).abs() < 0.1 * truth && f(zeta, "correlation") > 0.5,
            "{scenario}: {zeta}"
        );
    }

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

/// §3 on the simulated bench: the identified Table 1 is the rig's own within what the sensor
/// noise allows. Each averaged point carries 0.7 mN·m of noise (0.02 A of current noise, 8 N
/// of force noise, over 2500 samples); the levels b_c, b_s are 0.3-0.5 N·m and fitted over 80
/// points, so 1 % (3-5 mN·m) is several noise widths; the slopes a_c, a_s act through up to
/// 1200 N (0.12-0.18 N·m), σ2 through 12 rad/s (0.2-0.3 N·m), ω_st shapes the low-speed
/// points: 3 %. σ0 is the pre-slip stiffness seen by a 2^17-count encoder over about 30
/// counts: 5 %. σ1 barely changes a quasi-static pre-slip ramp: 25 %.
#[test]
fn friction_identification_recovers_table_1() {
    let dir = scratch("ells-ident");
    let json = dir.join("friction.json");
    let out = dir.join("report");
    hil_ok(&[
        "ident",
        "friction",
        "--generations",
        "300",
        "--json",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("friction.json")).expect("JSON");
    let parameters = report["parameters"].as_array().expect("parameters");
    assert_eq!(parameters.len(), 14);
    for p in parameters {
        let name = p["name"].as_str().unwrap();
        let tolerance = match name {
            "b_c" | "b_s" => 0.01,
            "a_c" | "a_s" | "sigma2" | "omega_st" => 0.03,
            "sigma0" => 0.05,
            "sigma1" => 0.25,
            other => panic!("unexpected parameter {other}"),
        };
        let error = p["relative_error"].as_f64().unwrap();
        assert!(error.abs() < tolerance, "{p}");
    }
    for figure in [
        "fig2a-friction-surface.png",
        "fig2a-friction-speed-load.png",
        "fig2b-preslip.png",
    ] {
        let bytes = std::fs::read(out.join(figure)).expect(figure);
        assert!(bytes.starts_with(b"\x89PNG"), "{figure}");
    }
    let out = hil(&["ident", "friction", "--rig", "emps"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rig emps"));
}
