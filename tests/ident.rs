//! `hil ident --data`: the effect a declared model lacks, found from records with a known
//! answer (a simulated axis in closed loop with one undeclared effect, or none) and from the
//! EMPS benchmark's real measurements.

use std::path::Path;

use hil_tests::*;

const GAIN: f64 = 35.15;

/// What the simulated axis has beyond `M·q̈ = gain·u − Fv·q̇ − Fc·sign(q̇) − offset`.
#[derive(Clone, Copy, Debug)]
enum Extra {
    None,
    Ripple { amplitude_n: f64, period_m: f64 },
    Stribeck { peak_n: f64, speed_m_s: f64 },
    AsymmetricViscous { difference_n_s_m: f64 },
    QuadraticDrag { n_s2_m2: f64 },
}

/// 25 s at 1 kHz of an EMPS-sized axis under a PD position loop following a two-tone
/// reference; encoder quantised to 50 nm, command noise 5 mV. Written as the benchmark's CSV.
fn record(path: &Path, extra: Extra, seed: u64) {
    let (m, fv, fc, offset) = (95.0, 200.0, 20.0, -3.0);
    let dt = 1e-3;
    let sub = 20;
    let h = dt / sub as f64;
    let (mut q, mut v) = (0.1_f64, 0.0_f64);
    // A small deterministic generator for the noise (the test must not depend on rand's API).
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut noise = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut text = String::from("# synthetic axis\nt_s,qm_m,vir_V\n");
    let mut previous = q;
    for k in 0..25_000 {
        let t = k as f64 * dt;
        let w1 = std::f64::consts::TAU * 0.21;
        let w2 = std::f64::consts::TAU * 0.83;
        let reference = 0.1 + 0.07 * (w1 * t).sin() + 0.015 * (w2 * t).sin();
        let measured = (q / 5e-8).round() * 5e-8;
        let speed = (measured - previous) / dt;
        previous = measured;
        let u =
            (240.0 * (160.0 * (reference - measured) - speed)).clamp(-10.0, 10.0) + 0.005 * noise();
        text.push_str(&format!("{t},{measured},{u}\n"));
        for _ in 0..sub {
            // A smooth sign: the axis never sticks for long here, and stiction is not the test.
            let sign = (v / 1e-4).tanh();
            let extra_force = match extra {
                Extra::None => 0.0,
                Extra::Ripple {
                    amplitude_n,
                    period_m,
                } => amplitude_n * (std::f64::consts::TAU * q / period_m).sin(),
                Extra::Stribeck { peak_n, speed_m_s } => {
                    peak_n * sign * (-(v / speed_m_s).powi(2)).exp()
                }
                Extra::AsymmetricViscous { difference_n_s_m } => difference_n_s_m * v.abs(),
                Extra::QuadraticDrag { n_s2_m2 } => n_s2_m2 * v * v.abs(),
            };
            let a = (GAIN * u - fv * v - fc * sign - offset - extra_force) / m;
            v += a * h;
            q += v * h;
        }
    }
    std::fs::write(path, text).expect("write record");
}

fn ident(dir: &Path, data: &Path, validate: Option<&Path>, extra: &[&str]) -> serde_json::Value {
    let json = dir.join(format!(
        "{}.json",
        data.file_stem().unwrap().to_string_lossy()
    ));
    let gain = GAIN.to_string();
    let mut args = vec![
        "ident",
        "--data",
        data.to_str().unwrap(),
        "--input-gain",
        &gain,
        "--json",
        json.to_str().unwrap(),
    ];
    if let Some(v) = validate {
        args.extend(["--validate", v.to_str().unwrap()]);
    }
    args.extend(extra);
    hil_ok(&args);
    serde_json::from_slice(&std::fs::read(&json).expect("json")).expect("JSON")
}

fn f(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64().unwrap_or_else(|| panic!("{path:?} in {v}"))
}

#[test]
fn the_undeclared_effect_is_named_its_parameter_recovered_and_the_error_reduced() {
    let dir = scratch("ident-synthetic");
    let cases = [
        (
            Extra::Ripple {
                amplitude_n: 6.0,
                period_m: 2.5e-3,
            },
            "position_ripple",
            "period",
            2.5e-3,
        ),
        (
            Extra::Stribeck {
                peak_n: 12.0,
                speed_m_s: 0.01,
            },
            "stribeck",
            "stribeck_speed",
            0.01,
        ),
        (
            Extra::AsymmetricViscous {
                difference_n_s_m: 40.0,
            },
            "asymmetric_viscous",
            "viscous_difference",
            40.0,
        ),
        (
            Extra::QuadraticDrag { n_s2_m2: 800.0 },
            "quadratic_drag",
            "quadratic",
            800.0,
        ),
    ];
    for (i, (extra, effect, key, value)) in cases.into_iter().enumerate() {
        let data = dir.join(format!("{effect}.csv"));
        record(&data, extra, 11 + i as u64);
        let report = ident(&dir, &data, None, &[]);
        let found = report["found"].as_array().expect("found");
        assert!(!found.is_empty(), "{extra:?}: nothing found: {report}");
        if matches!(extra, Extra::QuadraticDrag { .. }) {
            // Over this record's speeds a broad Stribeck curve bends the viscous line as
            // quadratic drag does: the tool must name drag, first or as an equal alternative.
            let alternatives = &found[0]["alternatives"];
            let named = found[0]["effect"] == effect
                || alternatives
                    .as_array()
                    .is_some_and(|a| a.iter().any(|x| x == effect));
            assert!(named, "{extra:?}: {report}");
        } else {
            assert_eq!(found[0]["effect"], effect, "{extra:?}: {report}");
            let got = f(&found[0], &["params", key]);
            assert!(
                (got - value).abs() < 0.1 * value,
                "{extra:?}: {key} {got} vs {value}"
            );
        }
        assert!(
            f(&report, &["after", "force_relerr_pct"])
                < f(&report, &["before", "force_relerr_pct"]),
            "{report}"
        );
    }
    // A record without an extra effect: nothing to report.
    let clean = dir.join("clean.csv");
    record(&clean, Extra::None, 7);
    let report = ident(&dir, &clean, None, &[]);
    assert_eq!(
        report["found"].as_array().map(Vec::len),
        Some(0),
        "{report}"
    );
    assert!(
        (f(&report, &["declared_params", "mass"]) - 95.0).abs() < 1.0,
        "{report}"
    );
}

#[test]
fn emps_identification_matches_the_benchmark_and_validates_on_the_pulses() {
    let dir = scratch("ident-emps");
    let report = ident(
        &dir,
        &data("emps/emps_train.csv"),
        Some(&data("emps/emps_test_pulses.csv")),
        &[
            "--reference",
            "qg_m",
            "--validate-input-disturbance",
            "pulses_N",
        ],
    );
    // The benchmark's IDIM-LS (PDF §3.4): M 95.11 kg, Fv 203.5 N·s/m, Fc 20.39 N, offset −3.16 N,
    // relative error 4.08 %.
    let p = |k: &str| f(&report, &["declared_params", k]);
    assert!((p("mass") - 95.11).abs() < 1.0, "{report}");
    assert!((p("viscous") - 203.5).abs() < 5.0, "{report}");
    assert!((p("coulomb") - 20.39).abs() < 1.0, "{report}");
    assert!((p("offset") + 3.16).abs() < 0.5, "{report}");
    let before = f(&report, &["before", "force_relerr_pct"]);
    assert!((before - 4.1).abs() < 0.5, "{before}");
    assert!(f(&report, &["after", "force_relerr_pct"]) <= before);
    // An offset and an asymmetric Coulomb level are the same thing while moving.
    let equivalent = report["equivalent"].as_array().expect("equivalent");
    assert!(
        equivalent
            .iter()
            .any(|e| e["effect"] == "asymmetric_coulomb"),
        "{report}"
    );
    // The benchmark's own measure: closed-loop simulation with its cascade from the
    // reference (and the pulses on validation): force relative error 5.85 % (train) and
    // 8.94 % (pulses) with the published parameters; position errors of hundredths of a %.
    let closed = |which: &[&str]| f(&report, which);
    let train_force = closed(&["before", "closed_loop_force_relerr_pct"]);
    let test_force = closed(&["validation", "before", "closed_loop_force_relerr_pct"]);
    assert!((4.5..8.5).contains(&train_force), "{train_force}");
    assert!((7.0..11.0).contains(&test_force), "{test_force}");
    assert!(closed(&["validation", "before", "closed_loop_position_relerr_pct"]) < 0.02);
    // The found effects lower the closed-loop force error on both records.
    assert!(closed(&["after", "closed_loop_force_relerr_pct"]) < train_force);
    assert!(closed(&["validation", "after", "closed_loop_force_relerr_pct"]) < test_force);
    // The open-loop simulation (the black-box protocol's measure) is reported for both.
    assert!(closed(&["validation", "before", "sim_position_rms_m"]) > 0.0);
}

#[test]
fn bad_identification_input_is_one_line_and_exit_code_2() {
    let train = data("emps/emps_train.csv");
    let train = train.to_str().unwrap();
    for (args, says) in [
        (vec!["ident"], "--data"),
        (
            vec!["ident", "--data", "/nonexistent/run.csv"],
            "/nonexistent/run.csv",
        ),
        (vec!["ident", "--data", train, "--output", "nope"], "`nope`"),
        (
            vec!["ident", "--data", train, "--declared", "inertia,bogus"],
            "bogus",
        ),
        (
            vec!["ident", "--data", train, "--cutoff-hz", "900"],
            "Nyquist",
        ),
    ] {
        let out = hil(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
