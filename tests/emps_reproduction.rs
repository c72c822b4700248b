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
        "EMPS {scenario}: position RMS {:.2} µm (relerr {:.4} %), force relerr {:.3} % (RMS {:.2} N)",
        f.position_rms_m * 1e6,
        f.position_relerr_pct,
        f.force_relerr_pct,
        f.force_rms_n
    );
    f
}

/// The force error the simulation must give: the benchmark's model (published parameters,
/// controller, ±10 V saturation, the Simulink model's unit delay, pulses added after the
/// saturation) simulated independently of this product, with RK4 over 20 substeps and a
/// `sign()` friction (`tests/python/emps_closed_loop.py`, numpy): 6.957 % on the training
/// record, 9.372 % on the pulse record.
/// The product's exact stick–slip model and encoder quantisation move them by 0.004 and 0.002
/// points (measured: 6.961 %, 9.374 %). A lockstep loop is deterministic, so only a change of
/// the rig's model, the controller or the reference moves these figures; the bound is a
/// hundredth of a point.
///
/// The published figures (benchmark PDF §3.5: 5.85 % and 8.94 %) are lower than these, by
/// 1.1 and 0.4 points. The independent simulation without the unit delay (`--no-delay`) gives
/// 5.40 % and 6.06 %: the published figures lie between. Neither the solver nor filtering the
/// measured force as the PDF's "filtered measurement" may mean (Butterworth, 100 Hz, zero
/// phase: 6.95 %) explains the gap, which stays open; `tests/data/emps/README.md` quotes an
/// earlier reproduction of 5.85 % and 8.71 % that neither simulation here matches.
const INDEPENDENT_FORCE_RELERR_PCT: [f64; 2] = [6.957, 9.372];

/// Published: position relerr 0.0138 % (benchmark PDF §3.5, and its RK4 reproduction: position
/// RMS 2.4 µm); measured 0.0018 %, 2.62 µm.
#[test]
fn training_record_is_reproduced() {
    let f = replay("emps-train", "emps_train.csv");
    assert!(
        f.position_rms_m < 4e-6,
        "position RMS {} m",
        f.position_rms_m
    );
    assert!(f.position_relerr_pct < 0.0138, "{}", f.position_relerr_pct);
    let want = INDEPENDENT_FORCE_RELERR_PCT[0];
    assert!(
        (f.force_relerr_pct - want).abs() < 0.01,
        "force relerr {} % is not the independent simulation's {want} %",
        f.force_relerr_pct
    );
}

/// The validation record adds voltage pulses on the drive input. Published: position relerr
/// 0.0080 % (benchmark PDF §3.5; its RK4 reproduction: position RMS 3.8 µm); measured
/// 0.0027 %, 3.98 µm.
#[test]
fn pulse_record_is_reproduced() {
    let f = replay("emps-pulses", "emps_test_pulses.csv");
    assert!(
        f.position_rms_m < 6e-6,
        "position RMS {} m",
        f.position_rms_m
    );
    assert!(f.position_relerr_pct < 0.0080, "{}", f.position_relerr_pct);
    let want = INDEPENDENT_FORCE_RELERR_PCT[1];
    assert!(
        (f.force_relerr_pct - want).abs() < 0.01,
        "force relerr {} % is not the independent simulation's {want} %",
        f.force_relerr_pct
    );
}
