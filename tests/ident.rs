//! `hil ident --data`: the effect a declared model lacks, found from records with a known
//! answer (a simulated axis in closed loop with one undeclared effect, or none) and from the
//! EMPS benchmark's real measurements.

use std::path::Path;

use hil_tests::*;

const GAIN: f64 = 35.15;
const MASS: f64 = 95.0;
const COULOMB: f64 = 20.0;

/// What the simulated axis has beyond `M·q̈ = gain·u − Fv·q̇ − Fc·sign(q̇) − offset`.
#[derive(Clone, Copy, Debug)]
enum Extra {
    None,
    Ripple {
        amplitude_n: f64,
        period_m: f64,
    },
    Stribeck {
        peak_n: f64,
        speed_m_s: f64,
    },
    AsymmetricViscous {
        difference_n_s_m: f64,
    },
    QuadraticDrag {
        n_s2_m2: f64,
    },
    Spring {
        stiffness_n_m: f64,
    },
    /// Coulomb friction higher by this much when moving in the positive direction.
    AsymmetricCoulomb {
        difference_n: f64,
    },
    /// Coulomb friction `c·|load|` on top, under a measured external load.
    LoadCoulomb {
        per_load: f64,
    },
    /// A load mass on a lightly damped spring behind the measured side.
    Compliance {
        load_kg: f64,
        frequency_hz: f64,
    },
    /// A load mass behind a gap, on a stiff damped contact.
    Backlash {
        load_kg: f64,
        gap_m: f64,
    },
    /// LuGre bristles carry the whole Coulomb level.
    Lugre {
        sigma0_n_m: f64,
    },
}

/// A small deterministic generator (the tests must not depend on rand's API): uniform in
/// [−0.5, 0.5).
struct Noise(u64);

impl Noise {
    fn new(seed: u64) -> Noise {
        Noise(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
    /// Uniform in [lo, hi).
    fn within(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() + 0.5)
    }
}

/// 25 s at 1 kHz of an EMPS-sized axis under a PD position loop following a two-tone
/// reference; encoder quantised to 50 nm, command noise 5 mV, the command held over each
/// sample. Written as the benchmark's CSV (with a measured external load in kN, `fl_kN`). The effects
/// are integrated here, independently of the product's own plant.
fn record(path: &Path, extra: Extra, seed: u64) {
    let (m, fv, fc, offset) = (MASS, 200.0, COULOMB, -3.0);
    let dt = 1e-3;
    let sub = 20;
    let h = dt / sub as f64;
    let (mut q, mut v) = (0.1_f64, 0.0_f64);
    // The second body of compliance and backlash, and LuGre's bristle deflection.
    let (mut q2, mut v2, mut z) = (q, 0.0_f64, 0.0_f64);
    let mut noise = Noise::new(seed);
    let mut text = String::from("# synthetic axis\nt_s,qm_m,vir_V,fl_kN\n");
    let mut previous = q;
    for k in 0..25_000 {
        let t = k as f64 * dt;
        let w1 = std::f64::consts::TAU * 0.21;
        let w2 = std::f64::consts::TAU * 0.83;
        let reference = 0.1 + 0.07 * (w1 * t).sin() + 0.015 * (w2 * t).sin();
        let measured = (q / 5e-8).round() * 5e-8;
        let speed = (measured - previous) / dt;
        previous = measured;
        let u = (240.0 * (160.0 * (reference - measured) - speed)).clamp(-10.0, 10.0)
            + 0.005 * noise.next();
        let load = match extra {
            Extra::LoadCoulomb { .. } => 150.0 + 250.0 * (std::f64::consts::TAU * 0.13 * t).sin(),
            _ => 0.0,
        };
        text.push_str(&format!("{t},{measured},{u},{}\n", load * 1e-3));
        for _ in 0..sub {
            // A smooth sign: the axis never sticks for long here, and stiction is not the test.
            let sign = (v / 1e-4).tanh();
            let mut coulomb = fc * sign;
            let mut motor_mass = m;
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
                Extra::Spring { stiffness_n_m } => stiffness_n_m * q,
                Extra::AsymmetricCoulomb { difference_n } => difference_n * 0.5 * (1.0 + sign),
                Extra::LoadCoulomb { per_load } => per_load * load.abs() * sign,
                Extra::Compliance {
                    load_kg,
                    frequency_hz,
                } => {
                    motor_mass = m - load_kg;
                    let k = load_kg * (std::f64::consts::TAU * frequency_hz).powi(2);
                    let c = 2.0 * 0.05 * (k * load_kg).sqrt();
                    let f = k * (q - q2) + c * (v - v2);
                    v2 += h * f / load_kg;
                    q2 += h * v2;
                    f
                }
                Extra::Backlash { load_kg, gap_m } => {
                    motor_mass = m - load_kg;
                    let k = load_kg * (std::f64::consts::TAU * 40.0).powi(2);
                    let c = 2.0 * 0.3 * (k * load_kg).sqrt();
                    let d = q - q2;
                    let beyond = d - 0.5 * gap_m * d.signum();
                    // A contact only pushes.
                    let f = if d.abs() > 0.5 * gap_m {
                        (k * beyond + c * (v - v2))
                            * f64::from(u8::from((k * beyond + c * (v - v2)) * beyond > 0.0))
                    } else {
                        0.0
                    };
                    v2 += h * f / load_kg;
                    q2 += h * v2;
                    f
                }
                Extra::Lugre { sigma0_n_m } => {
                    // dz/dt = v − σ0·|v|·z/Fc; friction σ0·z + σ1·dz/dt instead of Fc·sign(v).
                    let sigma1 = 0.5 * (sigma0_n_m * m).sqrt();
                    let dz = v - sigma0_n_m * v.abs() * z / fc;
                    z += h * dz;
                    coulomb = 0.0;
                    sigma0_n_m * z + sigma1 * dz
                }
            };
            let a = (GAIN * u + load - fv * v - coulomb - offset - extra_force) / motor_mass;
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

/// A record with one undeclared effect drawn at random: the tool names it first, recovers its
/// key parameter within `tolerance` (relative), and lowers the equation error.
fn undeclared(
    name: &str,
    seed: u64,
    draw: impl Fn(&mut Noise) -> (Extra, f64),
    key: &str,
    tolerance: f64,
) {
    let dir = scratch(&format!("ident-{name}"));
    let mut noise = Noise::new(seed);
    let (extra, value) = draw(&mut noise);
    let data = dir.join(format!("{name}.csv"));
    record(&data, extra, seed);
    let figures = dir.join("report");
    let load = [
        "--load",
        "fl_kN",
        "--load-gain",
        "1000",
        "--report",
        figures.to_str().unwrap(),
    ];
    let report = ident(
        &dir,
        &data,
        None,
        if matches!(extra, Extra::LoadCoulomb { .. }) {
            &load
        } else {
            &[]
        },
    );
    let found = report["found"].as_array().expect("found");
    assert_eq!(found.len(), 1, "{extra:?}: one effect, found {report}");
    assert_eq!(found[0]["effect"], name, "{extra:?}: {report}");
    let got = f(&found[0], &["params", key]);
    assert!(
        (got - value).abs() < tolerance * value.abs(),
        "{extra:?}: {key} {got} vs {value}"
    );
    if matches!(extra, Extra::LoadCoulomb { .. }) {
        // With a load, the report draws the residual against it too.
        let png = std::fs::read(figures.join("fit_residual_vs_load.png")).expect("load figure");
        assert!(png.starts_with(b"\x89PNG"));
    }
    // The coefficient `--write-plant` writes beside the shape.
    let coefficient = match extra {
        Extra::Compliance { load_kg, .. } | Extra::Backlash { load_kg, .. } => {
            Some(("load_mass_kg", load_kg, 0.25))
        }
        Extra::Lugre { .. } => Some(("bristle_coulomb_n", COULOMB, 0.15)),
        _ => None,
    };
    if let Some((name, expected, tolerance)) = coefficient {
        let got = f(&found[0], &["params", name]);
        assert!(
            (got - expected).abs() < tolerance * expected,
            "{extra:?}: {name} {got} vs {expected}"
        );
    }
    assert!(
        f(&report, &["after", "force_relerr_pct"])
            < 0.8 * f(&report, &["before", "force_relerr_pct"]),
        "{report}"
    );
}

#[test]
fn an_undeclared_position_ripple_is_found_with_its_period() {
    undeclared(
        "position_ripple",
        11,
        |n| {
            let period_m = n.within(1.5e-3, 4e-3);
            (
                Extra::Ripple {
                    amplitude_n: n.within(3.0, 8.0),
                    period_m,
                },
                period_m,
            )
        },
        "period_m",
        0.02,
    );
}

#[test]
fn an_undeclared_stribeck_curve_is_found_with_its_speed() {
    undeclared(
        "stribeck",
        12,
        |n| {
            let speed_m_s = n.within(0.008, 0.02);
            (
                Extra::Stribeck {
                    peak_n: n.within(8.0, 15.0),
                    speed_m_s,
                },
                speed_m_s,
            )
        },
        "speed_m_s",
        0.15,
    );
}

#[test]
fn an_undeclared_viscous_asymmetry_is_found_with_its_size() {
    undeclared(
        "asymmetric_viscous",
        13,
        |n| {
            let d = n.within(25.0, 50.0);
            (
                Extra::AsymmetricViscous {
                    difference_n_s_m: d,
                },
                d,
            )
        },
        "viscous_difference_n_s_m",
        0.1,
    );
}

#[test]
fn an_undeclared_spring_is_found_with_its_stiffness() {
    undeclared(
        "position_spring",
        14,
        |n| {
            let k = n.within(20.0, 60.0);
            (Extra::Spring { stiffness_n_m: k }, k)
        },
        "stiffness_n_m",
        0.1,
    );
}

#[test]
fn friction_that_grows_with_the_load_is_found_from_the_load_column() {
    undeclared(
        "load_coulomb",
        15,
        |n| {
            let c = n.within(0.02, 0.05);
            (Extra::LoadCoulomb { per_load: c }, c)
        },
        "coulomb_per_load",
        0.1,
    );
}

#[test]
fn an_undeclared_compliance_is_found_with_its_resonance() {
    undeclared(
        "compliance",
        16,
        |n| {
            let frequency_hz = n.within(12.0, 25.0);
            (
                Extra::Compliance {
                    load_kg: n.within(15.0, 35.0),
                    frequency_hz,
                },
                frequency_hz,
            )
        },
        "frequency_hz",
        0.1,
    );
}

#[test]
fn an_undeclared_backlash_is_found_with_its_gap() {
    undeclared(
        "backlash",
        17,
        |n| {
            let gap_m = n.within(0.2e-3, 0.6e-3);
            (
                Extra::Backlash {
                    load_kg: n.within(20.0, 40.0),
                    gap_m,
                },
                gap_m,
            )
        },
        "gap_m",
        0.2,
    );
}

#[test]
fn undeclared_pre_sliding_is_found_as_lugre_with_its_bristle_stiffness() {
    undeclared(
        "lugre",
        18,
        |n| {
            let sigma0 = n.within(5e4, 2e5);
            (Extra::Lugre { sigma0_n_m: sigma0 }, COULOMB / sigma0)
        },
        "presliding_m",
        0.3,
    );
}

#[test]
fn an_asymmetric_coulomb_level_is_reported_as_equivalent_to_coulomb_and_offset() {
    let dir = scratch("ident-asymmetric-coulomb");
    let data = dir.join("asymmetric_coulomb.csv");
    let difference = Noise::new(20).within(4.0, 10.0);
    record(
        &data,
        Extra::AsymmetricCoulomb {
            difference_n: difference,
        },
        20,
    );
    let report = ident(&dir, &data, None, &[]);
    assert!(
        report["equivalent"]
            .as_array()
            .is_some_and(|e| e.iter().any(|x| x["effect"] == "asymmetric_coulomb")),
        "{report}"
    );
    assert!(
        !report["found"]
            .as_array()
            .is_some_and(|e| e.iter().any(|x| x["effect"] == "asymmetric_coulomb")),
        "{report}"
    );
    // While moving, a level d higher in one direction is d/2 of offset and d/2 of Coulomb.
    let p = |k: &str| f(&report, &["declared_params", k]);
    assert!(
        (p("offset_n") - (-3.0 + 0.5 * difference)).abs() < 0.3,
        "{report}"
    );
    assert!(
        (p("coulomb_n") - (COULOMB + 0.5 * difference)).abs() < 0.3,
        "{report}"
    );
    // Without an offset in the declared model the two levels are what the data shows: each
    // direction's Coulomb level with the offset's share, Fc + d − 3 and Fc + 3.
    let report = ident(
        &dir,
        &data,
        None,
        &["--declared", "inertia,viscous,coulomb"],
    );
    let found = &report["found"][0];
    assert_eq!(found["effect"], "asymmetric_coulomb", "{report}");
    let level = |k: &str| f(found, &["params", k]);
    assert!(
        (level("level_positive_n") - (COULOMB + difference - 3.0)).abs() < 0.3,
        "{report}"
    );
    assert!(
        (level("level_negative_n") - (COULOMB + 3.0)).abs() < 0.3,
        "{report}"
    );
}

#[test]
fn quadratic_drag_is_named_first_or_as_an_equal_alternative() {
    let dir = scratch("ident-quadratic");
    let data = dir.join("quadratic_drag.csv");
    record(&data, Extra::QuadraticDrag { n_s2_m2: 800.0 }, 19);
    let report = ident(&dir, &data, None, &[]);
    let found = report["found"].as_array().expect("found");
    assert!(!found.is_empty(), "{report}");
    // Over this record's speeds a broad Stribeck curve bends the viscous line as quadratic
    // drag does: the tool must name drag, first or as an equal alternative.
    let named = found[0]["effect"] == "quadratic_drag"
        || found[0]["alternatives"]
            .as_array()
            .is_some_and(|a| a.iter().any(|x| x == "quadratic_drag"));
    assert!(named, "{report}");
}

#[test]
fn a_record_without_an_undeclared_effect_reports_none() {
    let dir = scratch("ident-clean");
    let clean = dir.join("clean.csv");
    record(&clean, Extra::None, 7);
    let report = ident(&dir, &clean, None, &[]);
    assert_eq!(
        report["found"].as_array().map(Vec::len),
        Some(0),
        "{report}"
    );
    assert!(
        (f(&report, &["declared_params", "mass_kg"]) - MASS).abs() < 1.0,
        "{report}"
    );
    assert_eq!(report["input_delay_samples"], 0, "{report}");
}

#[test]
fn emps_with_the_benchmarks_processing_gives_its_published_estimates() {
    let dir = scratch("ident-emps-benchmark");
    let report = ident(
        &dir,
        &data("emps/emps_train.csv"),
        None,
        &[
            "--input-hold",
            "none",
            "--input-delay-samples",
            "0",
            "--standstill-guard-ms",
            "0",
        ],
    );
    // The benchmark's IDIM-LS (PDF §3.4): M 95.11 kg, Fv 203.5 N·s/m, Fc 20.39 N, offset −3.16 N,
    // relative error 4.08 %.
    let p = |k: &str| f(&report, &["declared_params", k]);
    assert!((p("mass_kg") - 95.11).abs() < 0.5, "{report}");
    assert!((p("viscous_n_s_m") - 203.5).abs() < 2.0, "{report}");
    assert!((p("coulomb_n") - 20.39).abs() < 0.3, "{report}");
    assert!((p("offset_n") + 3.16).abs() < 0.2, "{report}");
    let before = f(&report, &["before", "force_relerr_pct"]);
    assert!((before - 4.08).abs() < 0.3, "{before}");
}

#[test]
fn emps_effects_are_found_and_validated_on_the_pulses() {
    let dir = scratch("ident-emps");
    let out = dir.join("report");
    let report = ident(
        &dir,
        &data("emps/emps_train.csv"),
        Some(&data("emps/emps_test_pulses.csv")),
        &[
            "--reference",
            "qg_m",
            "--validate-input-disturbance",
            "pulses_N",
            "--report",
            out.to_str().unwrap(),
        ],
    );
    // The drive holds its command over the sample and acts without further delay.
    assert_eq!(report["input_delay_samples"], 0, "{report}");
    let found = report["found"].as_array().expect("found");
    let effect = |name: &str| {
        found
            .iter()
            .find(|e| e["effect"] == name)
            .unwrap_or_else(|| panic!("{name} not found: {report}"))
    };
    // Viscous friction differs by direction: the benchmark's own asymmetric model has
    // Fv+ 166.7 and Fv− 240.4 N·s/m.
    let viscous = f(&report, &["declared_params", "viscous_n_s_m"]);
    let difference = f(
        effect("asymmetric_viscous"),
        &["params", "viscous_difference_n_s_m"],
    );
    assert!((150.0..175.0).contains(&(viscous + difference)), "{report}");
    assert!((225.0..250.0).contains(&(viscous - difference)), "{report}");
    // A ripple once per motor revolution: the screw's lead, 2.5 mm.
    let period = f(effect("position_ripple"), &["params", "period_m"]);
    assert!((period - 2.5e-3).abs() < 0.01 * 2.5e-3, "{period}");
    // An offset and an asymmetric Coulomb level are the same thing while moving.
    let equivalent = report["equivalent"].as_array().expect("equivalent");
    assert!(
        equivalent
            .iter()
            .any(|e| e["effect"] == "asymmetric_coulomb"),
        "{report}"
    );
    // Lower equation error on the fit and on the validation record.
    let e = |which: &[&str]| f(&report, which);
    assert!(e(&["after", "force_relerr_pct"]) < 0.6 * e(&["before", "force_relerr_pct"]));
    assert!(
        e(&["validation", "after", "force_relerr_pct"])
            < e(&["validation", "before", "force_relerr_pct"])
    );
    // The benchmark's own measure: closed-loop simulation with its cascade from the
    // reference (and the pulses on validation): force relative error 5.85 % (train) and
    // 8.94 % (pulses) with the published parameters; position errors of hundredths of a %.
    let train_force = e(&["before", "closed_loop_force_relerr_pct"]);
    let test_force = e(&["validation", "before", "closed_loop_force_relerr_pct"]);
    assert!((4.5..8.5).contains(&train_force), "{train_force}");
    assert!((7.0..11.0).contains(&test_force), "{test_force}");
    assert!(e(&["validation", "before", "closed_loop_position_relerr_pct"]) < 0.02);
    // The found effects lower the closed-loop force error on both records.
    assert!(e(&["after", "closed_loop_force_relerr_pct"]) < train_force);
    assert!(e(&["validation", "after", "closed_loop_force_relerr_pct"]) < test_force);
    // The open-loop simulation (the black-box protocol's measure): millimetres over 25 s of
    // free integration (the benchmark's published parameters give 5.28 / 8.39 mm).
    assert!(
        (2e-3..8e-3).contains(&e(&["before", "sim_position_rms_m"])),
        "{report}"
    );
    assert!((3e-3..12e-3).contains(&e(&["validation", "before", "sim_position_rms_m"])));
    // What fits but is not physical is turned down with the reason.
    let rejected = report["rejected"].as_array().expect("rejected");
    let reason = |name: &str| {
        rejected
            .iter()
            .find(|r| r["effect"] == name)
            .and_then(|r| r["evidence"].as_str())
            .unwrap_or_default()
            .to_string()
    };
    assert!(reason("compliance").contains("load mass"), "{report}");
    assert!(reason("lugre").contains("bristles"), "{report}");
    // The report holds the evidence: Markdown that names every figure, and the figures.
    let markdown = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for figure in [
        "fit_residual_vs_velocity.png",
        "fit_residual_vs_position.png",
        "fit_residual_vs_time.png",
        "fit_spectrum_time.png",
        "fit_spectrum_position.png",
        "fit_open_loop_position.png",
        "fit_closed_loop_force.png",
        "validation_closed_loop_force.png",
    ] {
        assert!(markdown.contains(figure), "{figure} not in report.md");
        let png = std::fs::read(out.join(figure)).expect(figure);
        assert!(
            png.starts_with(b"\x89PNG") && png.len() > 10_000,
            "{figure}"
        );
    }
    assert!(markdown.contains("position_ripple"), "{markdown}");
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
        (
            vec!["ident", "--data", train, "--standstill-guard-ms=-1"],
            "--standstill-guard-ms",
        ),
        (
            vec!["ident", "--data", train, "--input-hold", "linear"],
            "linear",
        ),
        (
            vec![
                "ident",
                "--data",
                train,
                "--declared",
                "viscous,coulomb",
                "--write-plant",
                "/tmp/hil-never-written.toml",
            ],
            "--write-plant",
        ),
    ] {
        let out = hil(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

/// Identifies a recording of `hil up`: the product's own MCAP, columns `<stream>.<field>`.
fn ident_mcap(dir: &Path, mcap: &Path, extra: &[&str]) -> serde_json::Value {
    ident(
        dir,
        mcap,
        None,
        &[
            &[
                "--time",
                "sensor.time_s",
                "--input",
                "command.vir_v",
                "--output",
                "sensor.position_m",
                "--reference",
                "reference.position_m",
            ],
            extra,
        ]
        .concat(),
    )
}

fn up(dir: &Path, name: &str, config: Option<&Path>) -> std::path::PathBuf {
    let out = dir.join(name);
    let loop_name = loop_name(name);
    let mut args = vec![
        "up",
        "--plant",
        "sim",
        "--mode",
        "lockstep",
        "--loop",
        &loop_name,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    if let Some(c) = config {
        args.extend(["--config", c.to_str().unwrap()]);
    }
    hil_ok(&args);
    out.join("run.mcap")
}

/// The loop closed through the tool: a recording of `hil up --plant sim` (the benchmark's
/// model, nothing more) gives its parameters back and no effect; a rig with a ripple gives the
/// ripple; the improved model written by `--write-plant` runs under `hil up`, and its own
/// recording shows the same ripple again.
#[test]
fn recordings_of_hil_up_are_identified_and_the_improved_plant_runs() {
    let dir = scratch("ident-mcap");
    let clean = ident_mcap(&dir, &up(&dir, "clean", None), &[]);
    assert_eq!(clean["found"].as_array().map(Vec::len), Some(0), "{clean}");
    // The simulated rig's parameters (the benchmark's published estimates).
    let p = |k: &str| f(&clean, &["declared_params", k]);
    assert!((p("mass_kg") - 95.1089).abs() < 0.3, "{clean}");
    assert!((p("viscous_n_s_m") - 203.5034).abs() < 1.0, "{clean}");
    assert!((p("coulomb_n") - 20.3935).abs() < 0.2, "{clean}");
    assert!((p("offset_n") + 3.1648).abs() < 0.05, "{clean}");
    assert!(f(&clean, &["before", "force_relerr_pct"]) < 0.5, "{clean}");

    let rig = dir.join("ripple.toml");
    std::fs::write(
        &rig,
        "[rig]\nkind = \"emps\"\n\n[[rig.effects]]\neffect = \"position_ripple\"\n\
         sin_n = 3.0\ncos_n = 1.0\nperiod_m = 0.0025\n",
    )
    .unwrap();
    let improved = dir.join("improved.toml");
    let first = ident_mcap(
        &dir,
        &up(&dir, "ripple", Some(&rig)),
        &["--write-plant", improved.to_str().unwrap()],
    );
    let found = first["found"].as_array().expect("found");
    assert_eq!(
        found.first().map(|e| &e["effect"]),
        Some(&"position_ripple".into()),
        "{first}"
    );
    let period = f(&found[0], &["params", "period_m"]);
    assert!((period - 2.5e-3).abs() < 2.5e-5, "{period}");
    let amplitude = f(&found[0], &["params", "amplitude_n"]);
    assert!(
        (amplitude - 10f64.sqrt()).abs() < 0.1 * 10f64.sqrt(),
        "{amplitude}"
    );

    let written = std::fs::read_to_string(&improved).expect("plant config");
    assert!(
        written.contains("effect = \"position_ripple\""),
        "{written}"
    );
    // The improved plant's own recording: identified again, the same ripple.
    let mcap = up(&dir, "improved", Some(&improved));
    std::fs::rename(&mcap, dir.join("improved.mcap")).unwrap();
    let second = ident_mcap(&dir, &dir.join("improved.mcap"), &[]);
    let again = &second["found"][0];
    assert_eq!(again["effect"], "position_ripple", "{second}");
    let period_again = f(again, &["params", "period_m"]);
    assert!((period_again - period).abs() < 1e-3 * period, "{second}");
}
