//! The simulated EMPS axis under the benchmark's controller, replaying the benchmark's own
//! reference, against what the real rig recorded (Janot, Gautier, Brunot 2019).

use hil_tests::*;

const DRIVE_GAIN_N_V: f64 = 35.15065188248547;

struct Figures {
    position_rms_m: f64,
    position_relerr_pct: f64,
    force_relerr_pct: f64,
    force_rms_n: f64,
}

fn replay(scenario: &str, csv: &str) -> Figures {
    let dir = scratch(&format!("emps-{scenario}"));
    let name = loop_name(scenario);
    let out = dir.display().to_string();
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--mode",
        "lockstep",
        "--loop",
        &name,
        "--scenario",
        scenario,
        "--out",
        &out,
        "--quiet",
    ]);
    let rec = recording(&dir.join("run.mcap"));
    let measured = csv_columns(&data(&format!("emps/{csv}")));
    let qm = &measured["qm_m"];
    let force = &measured["force_N"];
    let q = rec.channel("sensor").unwrap().column("position_m").unwrap();
    let vir = rec.channel("command").unwrap().column("vir_v").unwrap();
    // The recorded drive voltage contains the test pulses; so must the simulated one.
    let pulses = rec
        .channel("reference")
        .unwrap()
        .column("input_disturbance_v")
        .map(<[f64]>::to_vec)
        .unwrap_or_else(|| vec![0.0; vir.len()]);
    assert_eq!(
        q.len(),
        qm.len(),
        "one simulated sample per recorded sample"
    );
    let simulated_force: Vec<f64> = vir
        .iter()
        .zip(&pulses)
        .map(|(v, p)| DRIVE_GAIN_N_V * (v + p))
        .collect();
    let f = Figures {
        position_rms_m: rms(qm, q),
        position_relerr_pct: relerr_pct(qm, q),
        force_relerr_pct: relerr_pct(force, &simulated_force),
        force_rms_n: rms(force, &simulated_force),
    };
    println!(
        "EMPS {scenario}: position RMS {:.2} µm (relerr {:.4} %), force relerr {:.2} % (RMS {:.2} N)",
        f.position_rms_m * 1e6,
        f.position_relerr_pct,
        f.force_relerr_pct,
        f.force_rms_n
    );
    f
}

/// Published: position relerr 0.0138 %, force relerr 5.85 % (benchmark PDF §3.5, and its
/// RK4 reproduction: position RMS 2.4 µm). The exact stick–slip model and an RK4 sign()
/// model both give 6.96 % force error with the unit delay of the benchmark's Simulink model.
#[test]
fn training_record_is_reproduced() {
    let f = replay("emps-train", "emps_train.csv");
    assert!(
        f.position_rms_m < 4e-6,
        "position RMS {} m",
        f.position_rms_m
    );
    assert!(f.position_relerr_pct < 0.0138, "{}", f.position_relerr_pct);
    assert!(
        (f.force_relerr_pct - 5.85).abs() < 1.5,
        "force relerr {} % is not close to the published 5.85 %",
        f.force_relerr_pct
    );
}

/// The validation record adds voltage pulses on the drive input. Published reproduction:
/// position RMS 3.8 µm, force relerr 8.71 % (RMS 5.1 N).
#[test]
fn pulse_record_is_reproduced() {
    let f = replay("emps-pulses", "emps_test_pulses.csv");
    assert!(
        f.position_rms_m < 6e-6,
        "position RMS {} m",
        f.position_rms_m
    );
    assert!(
        (f.force_relerr_pct - 8.94).abs() < 2.0,
        "force relerr {} % is not close to the published 8.94 %",
        f.force_relerr_pct
    );
}
