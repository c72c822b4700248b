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
    /// The viscous coefficient changes at this rate over the record (a rig warming up).
    ViscousDrift {
        n_s_m_per_s: f64,
    },
    /// A force periodic in time (a fan, a neighbouring machine).
    Periodic {
        amplitude_n: f64,
        frequency_hz: f64,
    },
    /// Outside the library: a rough spot of the guide, extra friction around one position,
    /// `A·sign(v)·exp(−((q − q0)/w)²)`.
    RoughSpot {
        amplitude_n: f64,
        at_m: f64,
        width_m: f64,
    },
    /// A smooth friction profile along the travel: `sign(v)·(a·cos(πq/L) + b·q/L)`.
    Profile {
        cos_n: f64,
        linear_n: f64,
    },
    /// Outside the library: extra friction around one speed (a screw's critical speed),
    /// `A·sign(v)·exp(−((|v| − v0)/w)²)`.
    SpeedBump {
        amplitude_n: f64,
        speed_m_s: f64,
        width_m_s: f64,
    },
    /// Outside the library: the amplifier's gain falls to `ratio` of itself for the part of
    /// the commanded force beyond `above_n`.
    InputSag {
        above_n: f64,
        ratio: f64,
    },
    /// Outside the library: a payload of this mass put on the axis at `at_s`.
    Payload {
        mass_kg: f64,
        at_s: f64,
    },
}

/// What the position loop follows.
#[derive(Clone, Copy, Debug)]
enum Profile {
    /// Two sinusoids, 0.21 and 0.83 Hz: the axis is always moving.
    TwoTone,
    /// Minimum-jerk point-to-point moves with dwells, and slow constant-speed crawls between
    /// them.
    MovesAndCrawls { crawl_m_s: f64 },
    /// Crawls for about 80 % of the record and fast moves only in the rest: the excitation of
    /// an effect of fast motion is all in one stretch, shorter than a fifth of the record.
    CrawlsThenMoves { crawl_m_s: f64, seconds: f64 },
}

impl Profile {
    fn at(self, t: f64) -> f64 {
        match self {
            Profile::TwoTone => {
                let w1 = std::f64::consts::TAU * 0.21;
                let w2 = std::f64::consts::TAU * 0.83;
                0.1 + 0.07 * (w1 * t).sin() + 0.015 * (w2 * t).sin()
            }
            Profile::CrawlsThenMoves { crawl_m_s, seconds } => {
                // Back and forth over 2 cm at the crawl's speed, then, from a turn at the low
                // end, fast moves of 12 cm in 1 s with half-second dwells.
                let leg = 0.02 / crawl_m_s;
                let moves_from = ((0.82 * seconds) / (2.0 * leg)).floor() * 2.0 * leg;
                if t < moves_from {
                    let c = t % (2.0 * leg);
                    0.04 + crawl_m_s * if c < leg { c } else { 2.0 * leg - c }
                } else {
                    let min_jerk = |x: f64| x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
                    let c = (t - moves_from) % 3.0;
                    match c {
                        c if c < 0.5 => 0.04,
                        c if c < 1.5 => 0.04 + 0.12 * min_jerk(c - 0.5),
                        c if c < 2.0 => 0.16,
                        c => 0.16 - 0.12 * min_jerk(c - 2.0),
                    }
                }
            }
            Profile::MovesAndCrawls { crawl_m_s } => {
                // One cycle of 10 s: dwell, move up 0.12 m in 1 s, dwell, crawl down for 3 s,
                // dwell, move down, dwell, crawl up.
                let (low, high, crawl) = (0.04, 0.16, 3.0 * crawl_m_s);
                let min_jerk = |x: f64| x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
                let c = t % 10.0;
                match c {
                    c if c < 0.5 => low + crawl,
                    c if c < 1.5 => low + crawl + (high - low - crawl) * min_jerk(c - 0.5),
                    c if c < 2.0 => high,
                    c if c < 5.0 => high - crawl_m_s * (c - 2.0),
                    c if c < 5.5 => high - crawl,
                    c if c < 6.5 => high - crawl - (high - low - crawl) * min_jerk(c - 5.5),
                    c if c < 7.0 => low,
                    _ => low + crawl_m_s * (c - 7.0),
                }
            }
        }
    }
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
/// reference, with one effect beyond the declared model.
fn record(path: &Path, extra: Extra, seed: u64) {
    record_of(path, &[extra], Profile::TwoTone, 25.0, seed)
}

/// `seconds` at 1 kHz of an EMPS-sized axis under a PD position loop following `profile`;
/// encoder quantised to 50 nm, command noise 5 mV, the command held over each sample. Written as
/// the benchmark's CSV (with a measured external load in kN, `fl_kN`, and the reference, `qg_m`).
/// The effects are integrated here, independently of the product's own plant.
fn record_of(path: &Path, extras: &[Extra], profile: Profile, seconds: f64, seed: u64) {
    let (m, fv, fc, offset) = (MASS, 200.0, COULOMB, -3.0);
    let dt = 1e-3;
    let sub = 20;
    let h = dt / sub as f64;
    let (mut q, mut v) = (profile.at(0.0), 0.0_f64);
    // The second body of compliance and backlash, and LuGre's bristle deflection.
    let (mut q2, mut v2, mut z) = (q, 0.0_f64, 0.0_f64);
    let mut noise = Noise::new(seed);
    let mut text = String::from("# synthetic axis\nt_s,qm_m,vir_V,fl_kN,qg_m\n");
    let mut previous = q;
    // A periodic disturbance's phase, from the seed (the noise's sequence stays the records').
    let phase = (seed as f64 * 0.618_033_988_749).fract() * std::f64::consts::TAU;
    for k in 0..(seconds * 1000.0) as usize {
        let t = k as f64 * dt;
        let reference = profile.at(t);
        let measured = (q / 5e-8).round() * 5e-8;
        let speed = (measured - previous) / dt;
        previous = measured;
        let u = (240.0 * (160.0 * (reference - measured) - speed)).clamp(-10.0, 10.0)
            + 0.005 * noise.next();
        let load = if extras
            .iter()
            .any(|e| matches!(e, Extra::LoadCoulomb { .. }))
        {
            150.0 + 250.0 * (std::f64::consts::TAU * 0.13 * t).sin()
        } else {
            0.0
        };
        text.push_str(&format!("{t},{measured},{u},{},{reference}\n", load * 1e-3));
        for i in 0..sub {
            let time = t + i as f64 * h;
            // A smooth sign: the axis never sticks for long here, and stiction is not the test.
            let sign = (v / 1e-4).tanh();
            let mut coulomb = fc * sign;
            let mut motor_mass = m;
            let mut drive = GAIN * u;
            let mut extra_force = 0.0;
            for extra in extras {
                extra_force += match *extra {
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
                    Extra::ViscousDrift { n_s_m_per_s } => n_s_m_per_s * time * v,
                    Extra::Periodic {
                        amplitude_n,
                        frequency_hz,
                    } => amplitude_n * (std::f64::consts::TAU * frequency_hz * time + phase).sin(),
                    Extra::Profile { cos_n, linear_n } => {
                        let x = q / 0.2;
                        sign * (cos_n * (std::f64::consts::PI * x).cos() + linear_n * x)
                    }
                    Extra::RoughSpot {
                        amplitude_n,
                        at_m,
                        width_m,
                    } => amplitude_n * sign * (-((q - at_m) / width_m).powi(2)).exp(),
                    Extra::SpeedBump {
                        amplitude_n,
                        speed_m_s,
                        width_m_s,
                    } => amplitude_n * sign * (-((v.abs() - speed_m_s) / width_m_s).powi(2)).exp(),
                    Extra::InputSag { above_n, ratio } => {
                        let commanded = GAIN * u;
                        if commanded.abs() > above_n {
                            drive = commanded.signum()
                                * (above_n + ratio * (commanded.abs() - above_n));
                        }
                        0.0
                    }
                    Extra::Payload { mass_kg, at_s } => {
                        if time >= at_s {
                            motor_mass += mass_kg;
                        }
                        0.0
                    }
                };
            }
            let a = (drive + load - fv * v - coulomb - offset - extra_force) / motor_mass;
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
    // No false alarm: the residual is the encoder's quantisation through the filters.
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
    assert!(
        !entries(&report["diagnostics"], "tests").is_empty(),
        "{report}"
    );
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
    let written = dir.join("improved.toml");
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
            "--write-plant",
            written.to_str().unwrap(),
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
    // Friction against velocity is more than the declared line: a free-form curve explains
    // it better than any library effect of velocity, but on the pulse record it makes the
    // open-loop simulation worse, and viscous friction that differs by direction takes its
    // place there (the benchmark's own asymmetric model has Fv+ 166.7 and Fv− 240.4 N·s/m).
    let curve = &found[0];
    assert_eq!(curve["learned"]["variable"], "velocity", "{report}");
    assert!(
        curve["instead_of"]
            .as_array()
            .is_some_and(|i| i.iter().any(|e| e == "asymmetric_viscous")),
        "{report}"
    );
    assert!(
        entries(&report, "not_generalising")
            .iter()
            .any(|n| n["effect"] == "learned" && n["replaced_by"] == "asymmetric_viscous"),
        "{report}"
    );
    let plant: toml::Table = std::fs::read_to_string(&written)
        .expect("written plant")
        .parse()
        .expect("TOML");
    let rig = &plant["rig"];
    let viscous = rig["viscous_n_s_m"].as_float().expect("viscous");
    let difference = rig["effects"]
        .as_array()
        .and_then(|e| {
            e.iter()
                .find(|e| e["effect"].as_str() == Some("asymmetric_viscous"))
        })
        .and_then(|e| e["viscous_difference_n_s_m"].as_float())
        .unwrap_or_else(|| panic!("asymmetric_viscous not written: {plant}"));
    assert!((150.0..180.0).contains(&(viscous + difference)), "{plant}");
    assert!((225.0..265.0).contains(&(viscous - difference)), "{plant}");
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
    // Lower equation error on the fit and on the validation record. On the fit by more than
    // 40 %: the effects found (asymmetric viscosity, the friction profile, the lead's ripple, a
    // Stribeck dip, a weak spring) take it from 3.31 % to 1.86 % (measured, ratio 0.56; the
    // benchmark's own asymmetric model alone gets 3.11 %). The records and the search are
    // fixed, so only a change of the identification moves it.
    let e = |which: &[&str]| f(&report, which);
    let (after, before) = (
        e(&["after", "force_relerr_pct"]),
        e(&["before", "force_relerr_pct"]),
    );
    assert!(after < 0.6 * before, "{after} % after, {before} % before");
    assert!(
        e(&["validation", "after", "force_relerr_pct"])
            < e(&["validation", "before", "force_relerr_pct"])
    );
    // The model written is no worse than the declared one on the record it was not fitted on,
    // in every measure; the ripple, fitted to the training record's positions, is out of phase
    // on the pulse record (its position zero is another motor angle) and is left out.
    for measure in [
        "force_relerr_pct",
        "sim_position_rms_m",
        "closed_loop_force_relerr_pct",
        "closed_loop_position_relerr_pct",
    ] {
        assert!(
            e(&["validation", "after", measure]) <= e(&["validation", "before", measure]),
            "{measure}: {report}"
        );
    }
    let left_out = entries(&report, "not_generalising");
    let ripple = left_out
        .iter()
        .find(|n| n["effect"] == "position_ripple")
        .unwrap_or_else(|| panic!("{report}"));
    assert!(
        ripple["worse"]
            .as_array()
            .is_some_and(|w| w.iter().any(|m| m == "force_relerr_pct")),
        "{ripple}"
    );
    assert!(f(ripple, &["with", "force_relerr_pct"]) > f(ripple, &["without", "force_relerr_pct"]));
    let plant = std::fs::read_to_string(&written).expect("written plant");
    assert!(plant.contains("asymmetric_viscous"), "{plant}");
    for n in left_out {
        let name = n["effect"].as_str().expect("name");
        assert!(!plant.contains(&format!("\"{name}\"")), "{name} in {plant}");
    }
    // A user who wants them all the same says so.
    let all = dir.join("all.toml");
    let kept = ident(
        &dir,
        &data("emps/emps_train.csv"),
        Some(&data("emps/emps_test_pulses.csv")),
        &[
            "--reference",
            "qg_m",
            "--validate-input-disturbance",
            "pulses_N",
            "--keep-all",
            "--write-plant",
            all.to_str().unwrap(),
        ],
    );
    let plant = std::fs::read_to_string(&all).expect("written plant");
    assert!(plant.contains("\"position_ripple\""), "{plant}");
    assert!(
        entries(&kept, "not_generalising")
            .iter()
            .all(|n| n["kept"] == true)
    );
    // Friction along the travel is found and holds on the pulse record: the model written
    // has it.
    assert!(effect("position_coulomb")["share_of_residual"].as_f64() > Some(0.1));
    assert!(report_has_written(&written, "position_coulomb"));
    // What the residual still holds is listed with its evidence.
    let left = entries(&report, "unexplained");
    assert!(!left.is_empty(), "{report}");
    for u in left {
        assert!(
            f(u, &["p_value"]) < 0.01 && f(u, &["share_of_residual"]) >= 0.02,
            "{u}"
        );
    }
    // The model written runs under `hil up`, and its recording gives the same two effects back
    // and nothing else.
    let again = ident_mcap(&dir, &up(&dir, "emps-improved", Some(&written)), &[]);
    let names: Vec<&serde_json::Value> = entries(&again, "found")
        .iter()
        .map(|e| &e["effect"])
        .collect();
    assert_eq!(names, ["asymmetric_viscous", "position_coulomb"], "{again}");
    assert!(entries(&again, "unexplained").is_empty(), "{again}");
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
    assert!(reason("lugre").contains("turned down"), "{report}");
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
            vec!["ident", "--data", train, "--rows", "500..100"],
            "500..100",
        ),
        (
            vec!["ident", "--data", train, "--rows", "0..99999999"],
            "the record has 24841 rows",
        ),
        (
            vec![
                "ident",
                "--data",
                train,
                "--sample-rate-hz=-5",
                "--input",
                "vir_V",
            ],
            "--sample-rate-hz",
        ),
        (
            vec!["ident", "--data", train, "--refine", "closed-loop"],
            "--reference",
        ),
        (
            vec!["ident", "--data", train, "--test", "/nonexistent/test.csv"],
            "/nonexistent/test.csv",
        ),
        (
            vec![
                "ident",
                "--data",
                train,
                "--test-periodic",
                "/nonexistent/period.csv",
            ],
            "/nonexistent/period.csv",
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
    assert!(entries(&clean, "unexplained").is_empty(), "{clean}");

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

/// The first effect found, which must be a table learned in `variable` times `times`.
fn first_learned<'a>(
    report: &'a serde_json::Value,
    variable: &str,
    times: &str,
) -> &'a serde_json::Value {
    let first = &entries(report, "found")[0];
    assert_eq!(first["effect"], "learned", "{report}");
    assert_eq!(first["learned"]["variable"], variable, "{report}");
    assert_eq!(first["learned"]["times"], times, "{report}");
    first
}

/// Whether the loop file `--write-plant` wrote has this effect.
fn report_has_written(path: &Path, effect: &str) -> bool {
    std::fs::read_to_string(path)
        .expect("written plant")
        .contains(&format!("effect = \"{effect}\""))
}

/// The entries of a report's list (`found`, `unexplained`, ...).
fn entries<'a>(report: &'a serde_json::Value, list: &str) -> &'a Vec<serde_json::Value> {
    report[list]
        .as_array()
        .unwrap_or_else(|| panic!("{list} in {report}"))
}

/// What `unexplained` holds against `against`, if anything.
fn unexplained<'a>(report: &'a serde_json::Value, against: &str) -> Option<&'a serde_json::Value> {
    entries(report, "unexplained")
        .iter()
        .find(|u| u["against"] == against)
}

/// No effect named with a large share of the residual: what the record holds is not in the
/// library, and the tool must not pass it off as something it is not.
fn nothing_large_found(report: &serde_json::Value) {
    for e in entries(report, "found") {
        assert!(f(e, &["share_of_residual"]) < 0.2, "{e} named in {report}");
    }
}

#[test]
fn a_drifting_viscous_coefficient_is_found_and_without_its_candidate_shows_against_time() {
    let dir = scratch("ident-drift");
    let mut noise = Noise::new(41);
    let rate = noise.within(1.0, 3.0);
    let data = dir.join("drift.csv");
    record_of(
        &data,
        &[Extra::ViscousDrift { n_s_m_per_s: rate }],
        Profile::TwoTone,
        25.0,
        41,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "viscous_drift", "{report}");
    let got = f(&found[0], &["params", "n_s_m_per_s"]);
    assert!((got - rate).abs() < 0.05 * rate, "{got} vs {rate}");
    assert!(entries(&report, "unexplained").is_empty(), "{report}");

    // Without the candidate it is learned: a viscous coefficient rising over time, at the rate
    // drawn.
    let report = ident(&dir, &data, None, &["--without", "viscous_drift"]);
    let first = &entries(&report, "found")[0];
    assert_eq!(first["learned"]["variable"], "time", "{report}");
    assert_eq!(first["learned"]["times"], "velocity", "{report}");
    let slope = f(&first["learned"]["shape_params"], &["slope"]);
    assert!((slope - rate).abs() < 0.1 * rate, "{slope} vs {rate}");
    // Without the free-form terms too, the residual still says where to look: a viscous
    // coefficient that trends in time, at the rate drawn.
    let report = ident(&dir, &data, None, &["--without", "viscous_drift,learned"]);
    nothing_large_found(&report);
    let first = &entries(&report, "unexplained")[0];
    assert_eq!(first["against"], "time", "{report}");
    assert_eq!(first["test"], "parameter_trend_f", "{report}");
    assert_eq!(first["detail"]["parameter"], "viscous_n_s_m", "{report}");
    let trend = f(first, &["detail", "trend_per_s"]);
    assert!((trend - rate).abs() < 0.1 * rate, "{trend} vs {rate}");
    assert!(f(first, &["p_value"]) < 1e-6 && f(first, &["share_of_residual"]) > 0.5);
}

#[test]
fn a_periodic_disturbance_is_found_at_its_frequency_and_without_its_candidate_shows_its_line() {
    let dir = scratch("ident-periodic");
    let mut noise = Noise::new(42);
    let frequency_hz = noise.within(3.0, 20.0);
    let amplitude_n = noise.within(2.0, 6.0);
    let data = dir.join("periodic.csv");
    record_of(
        &data,
        &[Extra::Periodic {
            amplitude_n,
            frequency_hz,
        }],
        Profile::TwoTone,
        25.0,
        42,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "periodic_disturbance", "{report}");
    let got = f(&found[0], &["params", "frequency_hz"]);
    assert!(
        (got - frequency_hz).abs() < 0.01 * frequency_hz,
        "{got} vs {frequency_hz}"
    );
    let amplitude = f(&found[0], &["params", "amplitude_n"]);
    assert!(
        (amplitude - amplitude_n).abs() < 0.05 * amplitude_n,
        "{amplitude}"
    );
    assert!(entries(&report, "unexplained").is_empty(), "{report}");

    let report = ident(&dir, &data, None, &["--without", "periodic_disturbance"]);
    let first = &entries(&report, "unexplained")[0];
    assert_eq!(first["against"], "time_frequency", "{report}");
    let line = f(first, &["detail", "frequency_hz"]);
    assert!(
        (line - frequency_hz).abs() < 0.01 * frequency_hz,
        "{line} vs {frequency_hz}"
    );
    assert!(f(first, &["share_of_residual"]) > 0.5, "{report}");
}

/// Two undeclared effects in one record, drawn at random: both found, the larger first.
fn two_effects(name: &str, seed: u64, draw: impl Fn(&mut Noise) -> [(Extra, &'static str); 2]) {
    let dir = scratch(&format!("ident-two-{name}"));
    let mut noise = Noise::new(seed);
    let extras = draw(&mut noise);
    let data = dir.join(format!("{name}.csv"));
    record_of(&data, &extras.map(|e| e.0), Profile::TwoTone, 25.0, seed);
    let report = ident(&dir, &data, None, &[]);
    let found: Vec<&serde_json::Value> = entries(&report, "found")
        .iter()
        .map(|e| &e["effect"])
        .collect();
    assert_eq!(found.len(), 2, "{extras:?}: {report}");
    for (_, effect) in &extras {
        assert!(found.iter().any(|e| *e == effect), "{effect} in {report}");
    }
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
    assert!(
        f(&report, &["after", "force_relerr_pct"])
            < 0.3 * f(&report, &["before", "force_relerr_pct"]),
        "{report}"
    );
}

#[test]
fn a_ripple_and_quadratic_drag_in_one_record_are_both_found() {
    two_effects("ripple-drag", 43, |n| {
        [
            (
                Extra::Ripple {
                    amplitude_n: n.within(3.0, 6.0),
                    period_m: n.within(2e-3, 3e-3),
                },
                "position_ripple",
            ),
            (
                Extra::QuadraticDrag {
                    n_s2_m2: n.within(2000.0, 3000.0),
                },
                "quadratic_drag",
            ),
        ]
    });
}

#[test]
fn a_periodic_disturbance_and_a_viscous_asymmetry_in_one_record_are_both_found() {
    two_effects("periodic-asymmetry", 44, |n| {
        [
            (
                Extra::Periodic {
                    amplitude_n: n.within(2.0, 4.0),
                    frequency_hz: n.within(4.0, 15.0),
                },
                "periodic_disturbance",
            ),
            (
                Extra::AsymmetricViscous {
                    difference_n_s_m: n.within(20.0, 40.0),
                },
                "asymmetric_viscous",
            ),
        ]
    });
}

/// Friction that rises around one speed (a screw's critical speed) is no effect of the library:
/// the residual shows it against velocity, where it is, and nothing is named in its place with
/// a large share. (At 70 mm/s, nearer the speeds of a Stribeck curve, 45 % of it is fitted as
/// a Stribeck curve of negative peak; the rest still shows against velocity.)
/// Friction rising around one speed (outside the library): no library effect explains it as a
/// free-form friction curve does, so the curve is learned, said to be a bump at its speed on
/// both sides, and carried into the written plant, which runs under `hil up` and exports as an
/// FMU with the table's numbers as parameters.
#[test]
fn friction_rising_around_one_speed_is_learned_as_a_bump_and_runs_as_the_plant() {
    let dir = scratch("ident-outside");
    let mut noise = Noise::new(45);
    let speed_m_s = noise.within(0.09, 0.13);
    let amplitude_n = noise.within(6.0, 10.0);
    let data = dir.join("speed_bump.csv");
    record_of(
        &data,
        &[Extra::SpeedBump {
            amplitude_n,
            speed_m_s,
            width_m_s: 0.015,
        }],
        Profile::TwoTone,
        25.0,
        46,
    );
    let written = dir.join("learned.toml");
    let report = ident(
        &dir,
        &data,
        None,
        &["--write-plant", written.to_str().unwrap()],
    );
    let found = entries(&report, "found");
    let first = &found[0];
    assert_eq!(first["effect"], "learned", "{report}");
    assert_eq!(first["learned"]["variable"], "velocity", "{report}");
    assert!(f(first, &["share_of_residual"]) > 0.8, "{report}");
    // The library effects of velocity were tried and explain less: the report names them.
    let instead: Vec<&str> = first["instead_of"]
        .as_array()
        .expect("instead_of")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert!(
        instead.contains(&"stribeck") && instead.contains(&"quadratic_drag"),
        "{report}"
    );
    // No library effect is named for what the table holds.
    for e in &found[1..] {
        assert!(f(e, &["share_of_residual"]) < 0.3, "{e} named in {report}");
    }
    // Its shape: a bump on each side at the speed (the knots' resolution: within 20 %), of
    // about the amplitude less what the declared line through it takes, odd as friction is.
    let shape = &first["learned"]["shape_params"];
    for (side, sign) in [("positive", 1.0), ("negative", -1.0)] {
        let at = f(shape, &[&format!("bump_at_{side}")]);
        assert!(
            (at - sign * speed_m_s).abs() < 0.2 * speed_m_s,
            "{at} vs {speed_m_s}: {report}"
        );
        let size = sign * f(shape, &[&format!("bump_size_{side}")]);
        assert!(
            (0.5 * amplitude_n..1.2 * amplitude_n).contains(&size),
            "{size}: {report}"
        );
    }
    assert!(f(shape, &["odd_share"]) > 0.9, "{report}");
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
    // Carried everywhere a model goes: the rig file, the simulated plant, the FMU.
    assert!(report_has_written(&written, "learned"));
    let again = ident_mcap(&dir, &up(&dir, "learned", Some(&written)), &[]);
    let first_again = &entries(&again, "found")[0];
    assert_eq!(first_again["learned"]["variable"], "velocity", "{again}");
    let at_again = f(
        &first_again["learned"]["shape_params"],
        &["bump_at_positive"],
    );
    assert!((at_again - speed_m_s).abs() < 0.2 * speed_m_s, "{again}");
    let fmu = dir.join("learned.fmu");
    hil_ok(&[
        "export-fmu",
        "--config",
        written.to_str().unwrap(),
        "--out",
        fmu.to_str().unwrap(),
    ]);
    let listing = std::process::Command::new("python3")
        .args([
            "-c",
            "import sys, zipfile; print(zipfile.ZipFile(sys.argv[1]).read('modelDescription.xml').decode())",
            fmu.to_str().unwrap(),
        ])
        .output()
        .expect("python3");
    let description = String::from_utf8_lossy(&listing.stdout);
    assert!(
        description.contains("effects[0].values[3]"),
        "{description}"
    );
}

/// An amplifier whose gain sags beyond a command the record often exceeds (outside the
/// library): learned in the input with the gain it falls to, and not named `compliance` or
/// `backlash`.
#[test]
fn an_amplifier_whose_gain_sags_is_learned_in_the_input_with_its_gain() {
    let dir = scratch("ident-sag");
    let data = dir.join("sag.csv");
    record_of(
        &data,
        &[Extra::InputSag {
            above_n: 50.0,
            ratio: 0.8,
        }],
        Profile::TwoTone,
        25.0,
        61,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    let first = &found[0];
    // A table of the input, with the gain it has at the largest commands: 0.8 of its gain at
    // small ones (measured 0.800).
    assert_eq!(first["effect"], "learned", "{report}");
    assert_eq!(first["learned"]["variable"], "input", "{report}");
    let ratio = f(&first["learned"]["shape_params"], &["gain_ratio"]);
    assert!((0.75..0.85).contains(&ratio), "{ratio}: {report}");
    for e in found {
        assert!(
            e["effect"] != "compliance" && e["effect"] != "backlash",
            "{e} in {report}"
        );
    }
    for e in &found[1..] {
        assert!(f(e, &["share_of_residual"]) < 0.3, "{e} named in {report}");
    }
}

/// A payload put on mid-record (outside the library): a mass that steps, at its time and by
/// its size, not a drift or an unexplained trend.
#[test]
fn a_payload_added_mid_record_is_a_step_of_the_mass_at_its_time() {
    let dir = scratch("ident-payload");
    let data = dir.join("payload.csv");
    record_of(
        &data,
        &[Extra::Payload {
            mass_kg: 15.0,
            at_s: 13.7,
        }],
        Profile::TwoTone,
        25.0,
        62,
    );
    let report = ident(&dir, &data, None, &[]);
    let first = first_learned(&report, "time", "acceleration");
    let shape = &first["learned"]["shape_params"];
    let at = f(shape, &["step_at_s"]);
    assert!((at - 13.7).abs() < 1.0, "{at}: {report}");
    let size = f(shape, &["step_size"]);
    assert!((size - 15.0).abs() < 0.15 * 15.0, "{size}: {report}");
}

/// Stribeck friction and a spring along the travel, both in the library: both named, beating
/// their free-form competitors, and nothing else (no drag, drift or ripple).
#[test]
fn stribeck_friction_and_a_spring_are_named_and_nothing_else() {
    let dir = scratch("ident-stribeck-spring");
    let data = dir.join("stribeck_spring.csv");
    record_of(
        &data,
        &[
            Extra::Stribeck {
                peak_n: 12.0,
                speed_m_s: 0.012,
            },
            Extra::Spring {
                stiffness_n_m: 150.0,
            },
        ],
        Profile::TwoTone,
        25.0,
        63,
    );
    let report = ident(&dir, &data, None, &[]);
    let names: Vec<&str> = entries(&report, "found")
        .iter()
        .filter_map(|e| e["effect"].as_str())
        .collect();
    assert!(
        names.contains(&"stribeck") && names.contains(&"position_spring"),
        "{report}"
    );
    for e in entries(&report, "found") {
        let name = e["effect"].as_str().unwrap_or_default();
        assert!(
            name == "stribeck" || name == "position_spring" || f(e, &["share_of_residual"]) < 0.3,
            "{e} in {report}"
        );
        if name != "learned" {
            assert!(e["free_form"]["held_out_rms_n"].is_f64(), "{e}");
        }
    }
}

/// A found `position_coulomb`'s profile at `q`: its Legendre coefficients over [from, to].
fn profile_at(effect: &serde_json::Value, q: f64) -> f64 {
    let p = |k: &str| f(effect, &["params", k]);
    let x = (2.0 * (q - p("from_m")) / (p("to_m") - p("from_m")) - 1.0).clamp(-1.0, 1.0);
    let legendre = [
        x,
        0.5 * (3.0 * x * x - 1.0),
        0.5 * (5.0 * x.powi(3) - 3.0 * x),
        0.125 * (35.0 * x.powi(4) - 30.0 * x * x + 3.0),
    ];
    (1..=4)
        .map(|k| p(&format!("profile_{k}_n")) * legendre[k - 1])
        .sum()
}

/// Friction that changes smoothly along the travel is found as a profile, which follows the
/// true one (its shape: the constant part is the declared Coulomb level's).
#[test]
fn a_friction_profile_along_the_travel_is_found_as_position_coulomb() {
    let dir = scratch("ident-profile");
    let mut noise = Noise::new(51);
    let (cos_n, linear_n) = (noise.within(2.0, 4.0), noise.within(-3.0, 3.0));
    let data = dir.join("profile.csv");
    record_of(
        &data,
        &[Extra::Profile { cos_n, linear_n }],
        Profile::TwoTone,
        25.0,
        51,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "position_coulomb", "{report}");
    let truth = |q: f64| {
        let x = q / 0.2;
        cos_n * (std::f64::consts::PI * x).cos() + linear_n * x
    };
    let (from, to) = (
        f(&found[0], &["params", "from_m"]),
        f(&found[0], &["params", "to_m"]),
    );
    let at: Vec<f64> = (0..=20)
        .map(|i| from + (to - from) * i as f64 / 20.0)
        .collect();
    let mean = |g: &dyn Fn(f64) -> f64| at.iter().map(|q| g(*q)).sum::<f64>() / at.len() as f64;
    let (found_mean, true_mean) = (mean(&|q| profile_at(&found[0], q)), mean(&truth));
    let span = at.iter().map(|q| truth(*q)).fold(f64::MIN, f64::max)
        - at.iter().map(|q| truth(*q)).fold(f64::MAX, f64::min);
    for q in &at {
        let (got, want) = (
            profile_at(&found[0], *q) - found_mean,
            truth(*q) - true_mean,
        );
        assert!((got - want).abs() < 0.1 * span, "at {q}: {got} vs {want}");
    }
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
}

/// A rough spot of the guide, narrower than a profile of degree 4 can follow: the profile is
/// named, and what it cannot follow still shows against position, where the spot is.
/// A rough spot of the guide, narrower than a friction profile of degree 4 can follow: the
/// free-form friction along the travel explains it better than `position_coulomb`, is learned,
/// and says where the spot is.
#[test]
fn a_rough_spot_narrower_than_a_profile_is_learned_along_the_travel() {
    let dir = scratch("ident-rough");
    let mut noise = Noise::new(52);
    let at_m = noise.within(0.05, 0.14);
    let amplitude_n = noise.within(4.0, 8.0);
    let data = dir.join("rough_spot.csv");
    record_of(
        &data,
        &[Extra::RoughSpot {
            amplitude_n,
            at_m,
            width_m: noise.within(0.004, 0.008),
        }],
        Profile::TwoTone,
        25.0,
        52,
    );
    let report = ident(&dir, &data, None, &[]);
    let first = first_learned(&report, "position", "direction");
    assert!(
        first["instead_of"]
            .as_array()
            .is_some_and(|i| i.iter().any(|e| e == "position_coulomb")),
        "{report}"
    );
    // Where it is, to the knots' resolution: within 1 cm.
    let shape = &first["learned"]["shape_params"];
    let at = f(shape, &["bump_at"]);
    assert!((at - at_m).abs() < 0.01, "{at} vs {at_m}");
    assert!(f(shape, &["bump_size"]) > 0.5 * amplitude_n, "{report}");
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
}

/// A measured load given with the wrong sign, or the wrong gain: the residual follows the load,
/// and the diagnostics say by how much its gain is off.
#[test]
fn a_load_of_the_wrong_sign_or_gain_shows_against_the_load_with_the_factor_it_wants() {
    let dir = scratch("ident-load-sign");
    let data = dir.join("load.csv");
    record_of(
        &data,
        &[Extra::LoadCoulomb { per_load: 0.02 }],
        Profile::TwoTone,
        25.0,
        46,
    );
    for (gain, factor) in [("-1000", -1.0), ("700", 1000.0 / 700.0)] {
        let report = ident(&dir, &data, None, &["--load", "fl_kN", "--load-gain", gain]);
        nothing_large_found(&report);
        let load = unexplained(&report, "load").unwrap_or_else(|| panic!("{report}"));
        assert!(f(load, &["share_of_residual"]) > 0.5, "{report}");
        let got = f(load, &["detail", "load_gain_factor"]);
        assert!(
            (got - factor).abs() < 0.05 * factor.abs(),
            "{got} vs {factor}"
        );
    }
}

/// Records shaped like a positioning test: minimum-jerk moves with dwells and slow crawls.
/// Quadratic drag is found even when the fast moves are all in one stretch shorter than a
/// fifth of the record (held-out blocks interleaved through it, not one per fold), and a
/// Stribeck speed below the 2 %-of-top-speed exclusion is found from the crawls.
#[test]
fn drag_and_low_speed_friction_are_found_on_records_of_moves_and_crawls() {
    let dir = scratch("ident-crawls");
    let mut noise = Noise::new(47);
    let drag = noise.within(2000.0, 3500.0);
    let data = dir.join("drag_late.csv");
    let late = Profile::CrawlsThenMoves {
        crawl_m_s: 0.005,
        seconds: 20.0,
    };
    record_of(
        &data,
        &[Extra::QuadraticDrag { n_s2_m2: drag }],
        late,
        20.0,
        47,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "quadratic_drag", "{report}");
    let got = f(&found[0], &["params", "n_s2_m2"]);
    assert!((got - drag).abs() < 0.02 * drag, "{got} vs {drag}");

    let speed_m_s = noise.within(0.003, 0.005);
    let data = dir.join("stribeck_slow.csv");
    record_of(
        &data,
        &[Extra::Stribeck {
            peak_n: noise.within(6.0, 10.0),
            speed_m_s,
        }],
        Profile::MovesAndCrawls { crawl_m_s: 0.005 },
        20.0,
        48,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "stribeck", "{report}");
    let got = f(&found[0], &["params", "speed_m_s"]);
    assert!(
        (got - speed_m_s).abs() < 0.15 * speed_m_s,
        "{got} vs {speed_m_s}"
    );
}

/// The ripple's second harmonic (the screw's lead twice per revolution) is one more pair of
/// coefficients of the same `position_ripple`, not a second effect.
#[test]
fn a_ripple_with_its_second_harmonic_is_one_ripple_with_two_harmonics() {
    let dir = scratch("ident-harmonic");
    let mut noise = Noise::new(49);
    let period_m = noise.within(2e-3, 3e-3);
    let (first, second) = (noise.within(3.0, 6.0), noise.within(1.5, 3.0));
    let data = dir.join("harmonic.csv");
    record_of(
        &data,
        &[
            Extra::Ripple {
                amplitude_n: first,
                period_m,
            },
            Extra::Ripple {
                amplitude_n: second,
                period_m: period_m / 2.0,
            },
        ],
        Profile::TwoTone,
        25.0,
        49,
    );
    let report = ident(&dir, &data, None, &[]);
    let found = entries(&report, "found");
    assert_eq!(found.len(), 1, "{report}");
    assert_eq!(found[0]["effect"], "position_ripple", "{report}");
    assert_eq!(f(&found[0], &["params", "harmonics"]), 2.0, "{report}");
    let got = f(&found[0], &["params", "amplitude_2_n"]);
    assert!((got - second).abs() < 0.1 * second, "{got} vs {second}");
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
}

/// The two candidates the diagnostics point to are rig effects too: a rig with a periodic
/// disturbance and a drifting viscous coefficient runs under `hil up`, and its recording gives
/// both back.
#[test]
fn a_rig_with_a_periodic_disturbance_and_a_viscous_drift_runs_and_is_identified() {
    let dir = scratch("ident-rig-effects");
    let rig = dir.join("disturbed.toml");
    std::fs::write(
        &rig,
        "[rig]\nkind = \"emps\"\n\n[[rig.effects]]\neffect = \"periodic_disturbance\"\n\
         sin_n = 2.0\ncos_n = 1.0\nfrequency_hz = 5.3\n\n[[rig.effects]]\n\
         effect = \"viscous_drift\"\nn_s_m_per_s = 1.5\n",
    )
    .unwrap();
    let report = ident_mcap(&dir, &up(&dir, "disturbed", Some(&rig)), &[]);
    let found = entries(&report, "found");
    let effect = |name: &str| {
        found
            .iter()
            .find(|e| e["effect"] == name)
            .unwrap_or_else(|| panic!("{name} in {report}"))
    };
    let periodic = effect("periodic_disturbance");
    assert!((f(periodic, &["params", "frequency_hz"]) - 5.3).abs() < 0.01 * 5.3);
    assert!((f(periodic, &["params", "amplitude_n"]) - 5f64.sqrt()).abs() < 0.05 * 5f64.sqrt());
    let drift = f(effect("viscous_drift"), &["params", "n_s_m_per_s"]);
    assert!((drift - 1.5).abs() < 0.05 * 1.5, "{drift}");
    assert!(entries(&report, "unexplained").is_empty(), "{report}");
}

/// The calibration study at a small N, as CI runs it: every family's counts in the JSON and
/// the table, and on these records the targets hold — nothing misnamed, no false alarm on the
/// clean record, the effects outside the library learned in their variables, the three of a
/// combination all found. (The large-N figures are in docs/ident.md.)
#[test]
fn the_identification_study_counts_found_misnamed_missed_and_false_alarms() {
    let dir = scratch("ident-study");
    let json = dir.join("study.json");
    let records = dir.join("records");
    let families = "clean,speed_bump,payload,rough_spot,stribeck,combination_of_three";
    let out = hil_ok(&[
        "ident",
        "study",
        "--n",
        "1",
        "--seed",
        "1",
        "--families",
        families,
        "--json",
        json.to_str().unwrap(),
        "--dir",
        records.to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&out.stdout);
    let study: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("study JSON")).expect("JSON");
    assert_eq!(study["seed"], 1);
    for family in families.split(',') {
        assert!(table.contains(family), "{family} not in {table}");
        let counts = &study["families"][family];
        for key in [
            "records",
            "found",
            "misnamed",
            "missed",
            "traced",
            "false_alarms",
        ] {
            assert!(counts[key].is_u64(), "{family}.{key} in {study}");
        }
        assert_eq!(counts["records"], 1, "{study}");
        assert_eq!(counts["misnamed"], 0, "{family}: {study}");
    }
    assert_eq!(study["families"]["clean"]["false_alarms"], 0, "{study}");
    for family in ["speed_bump", "payload", "rough_spot", "stribeck"] {
        assert_eq!(study["families"][family]["found"], 1, "{family}: {study}");
    }
    assert_eq!(
        study["families"]["combination_of_three"]["found"], 3,
        "{study}"
    );
    // The records identified are not left behind.
    let left = std::fs::read_dir(&records).map_or(0, |d| d.count());
    assert_eq!(left, 0);
}

/// The Silverbox benchmark (an electronic Duffing oscillator, m·ÿ + d·ẏ + k·y + k₃·y³ = u,
/// measured; `tests/data/silverbox/README.md`), read from its own file by its own split, with
/// the spring left out of the declaration, as a user of a rigid axis would: the delay is the
/// input's (none), the force the model lacks is a restoring spring in position that hardens,
/// odd about rest, and no mechanism of another variable is named — not an amplifier whose gain
/// sags (a table of the input took up the spring before), not backlash or compliance.
#[test]
fn the_silverbox_spring_is_found_as_a_hardening_force_of_position_and_nothing_is_misnamed() {
    let dir = scratch("ident-silverbox");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/silverbox/SNLS80mV.csv");
    let json = dir.join("silverbox.json");
    let plant = dir.join("silverbox.toml");
    let data = data.to_str().unwrap();
    hil_ok(&[
        "ident",
        "--data",
        data,
        "--rows",
        "40650..105712",
        "--validate",
        data,
        "--validate-rows",
        "100..40575",
        "--sample-rate-hz",
        "610.3515625",
        "--input",
        "V1",
        "--output",
        "V2",
        "--input-hold",
        "none",
        "--decimate",
        "1",
        "--cutoff-hz",
        "200",
        "--min-speed-share",
        "0.001",
        "--init-window",
        "50",
        "--declared",
        "inertia,viscous,offset",
        "--refine",
        "open-loop",
        "--json",
        json.to_str().unwrap(),
        "--write-plant",
        plant.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("json")).expect("JSON");
    assert_eq!(report["input_delay_samples"], 0, "{report}");
    let found = entries(&report, "found");
    assert!(!found.is_empty(), "{report}");
    for e in found {
        let spring_like = e["effect"] == "position_spring"
            || (e["effect"] == "learned" && e["learned"]["variable"] == "position");
        assert!(
            spring_like || f(e, &["share_of_residual"]) < 0.3,
            "{e} named in {report}"
        );
        assert!(
            e["effect"] != "learned" || e["learned"]["variable"] != "input",
            "{e} in {report}"
        );
    }
    let spring = found
        .iter()
        .find(|e| e["effect"] == "learned" && e["learned"]["variable"] == "position")
        .unwrap_or_else(|| panic!("no force of position in {report}"));
    let shape = &spring["learned"]["shape_params"];
    assert!(f(shape, &["stiffness_ratio"]) >= 1.1, "{spring}");
    assert!(f(shape, &["odd_share"]) >= 0.95, "{spring}");
    assert!(
        spring["learned"]["shape"]
            .as_str()
            .is_some_and(|s| s.contains("hardening")),
        "{spring}"
    );
    // On the arrow record (the benchmark's test), by its measure: the model found simulates it
    // better than the declared one and than a linear ARX(2,2) model fitted by least squares on
    // the same split (16.8 mV here), and the equation error falls.
    let validation = &report["validation"];
    for measure in ["force_relerr_pct", "sim_position_rms_m"] {
        let (before, after) = (
            f(&validation["before"], &[measure]),
            f(&validation["after"], &[measure]),
        );
        assert!(after < before, "{measure}: {before} → {after} in {report}");
    }
    let arx = arx22_arrow_rms(Path::new(data));
    let after = f(&validation["after"], &["sim_position_rms_m"]);
    assert!(after < arx, "{after} against ARX {arx} in {report}");
    // Refined by its simulation error on the training rows, the model simulates them better.
    let refined = &report["refined"];
    assert_eq!(refined["criterion"], "open_loop", "{report}");
    assert!(
        f(refined, &["fit_rms_after"]) < f(refined, &["fit_rms_before"]),
        "{refined}"
    );
    assert!(report_has_written(&plant, "learned"), "{plant:?}");
}

/// The Bouc–Wen benchmark (`tests/data/boucwen`) by its protocol: fitted on the first four
/// periods of the training record, every choice made with its fifth, judged on the two test
/// records alone. The hysteresis is named as what it is — `bouc_wen`, its α, βγ and βδ near the
/// benchmark's 5·10⁴ N/m, 800 and −1100 per metre, beating its free-form competitor (elasto-slide
/// elements of the position's history) on held-out blocks — and nothing else is named with 30 %
/// or more: not an amplifier whose gain sags (a table of the input took up the hysteresis before
/// the hysteresis was a candidate). The model written has the hysteresis and no table of the
/// input; it simulates the multisine test record far better than the declared model, and
/// (one steady-state period, judged after one to settle) better than the published PNLSS model's
/// 1.87·10⁻⁵ m.
#[test]
fn the_bouc_wen_hysteresis_is_named_with_its_parameters_and_the_test_records_are_simulated() {
    let dir = scratch("ident-boucwen");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/boucwen");
    let json = dir.join("boucwen.json");
    let plant = dir.join("boucwen.toml");
    let train = data.join("train_multisine.csv");
    let train = train.to_str().unwrap();
    let multisine = data.join("test_multisine.csv");
    hil_ok(&[
        "ident",
        "--data",
        train,
        "--rows",
        "0..32768",
        "--validate",
        train,
        "--validate-rows",
        "32768..40960",
        "--test-periodic",
        multisine.to_str().unwrap(),
        "--sample-rate-hz",
        "750",
        "--input",
        "u",
        "--output",
        "y",
        "--input-hold",
        "none",
        "--decimate",
        "1",
        "--cutoff-hz",
        "160",
        "--declared",
        "inertia,viscous,stiffness,offset",
        "--refine",
        "open-loop",
        "--json",
        json.to_str().unwrap(),
        "--write-plant",
        plant.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("json")).expect("JSON");
    let found = entries(&report, "found");
    for e in found {
        assert!(
            e["effect"] == "bouc_wen" || f(e, &["share_of_residual"]) < 0.3,
            "{e} named in {report}"
        );
    }
    let hysteresis = found
        .iter()
        .find(|e| e["effect"] == "bouc_wen")
        .unwrap_or_else(|| panic!("no bouc_wen in {report}"));
    assert!(f(hysteresis, &["share_of_residual"]) >= 0.5, "{hysteresis}");
    for (name, truth, within) in [
        ("hysteresis_stiffness_n_m", 5e4, 0.15),
        ("beta_gamma_per_m", 800.0, 0.2),
        ("beta_delta_per_m", -1100.0, 0.2),
    ] {
        let got = f(hysteresis, &["params", name]);
        assert!(
            (got - truth).abs() <= within * truth.abs(),
            "{name} {got} against {truth}: {hysteresis}"
        );
    }
    // Refined by the simulation of the training periods, shapes with the coefficients: the
    // benchmark's system within 5 %.
    let refined = &report["refined"]["params"];
    for (name, truth) in [
        ("mass_kg", 2.0),
        ("stiffness_n_m", 5e4),
        ("bouc_wen.hysteresis_stiffness_n_m", 5e4),
        ("bouc_wen.beta_gamma_per_m", 800.0),
        ("bouc_wen.beta_delta_per_m", -1100.0),
    ] {
        let got = f(refined, &[name]);
        assert!(
            (got - truth).abs() <= 0.05 * truth.abs(),
            "refined {name} {got} against {truth}: {refined}"
        );
    }
    let free_form = &hysteresis["free_form"];
    assert_eq!(free_form["variable"], "position_history", "{hysteresis}");
    assert!(
        f(free_form, &["effect_held_out_rms_n"]) < f(free_form, &["held_out_rms_n"]),
        "{hysteresis}"
    );
    let written = std::fs::read_to_string(&plant).expect("plant");
    assert!(written.contains("effect = \"bouc_wen\""), "{written}");
    assert!(!written.contains("variable = \"input\""), "{written}");
    let tests = entries(&report, "tests");
    assert_eq!(tests.len(), 1, "{report}");
    let before = f(&tests[0], &["before", "sim_position_rms_m"]);
    let refined = f(&tests[0], &["refined", "sim_position_rms_m"]);
    assert!(refined < 0.25 * before, "{before} → {refined}: {report}");
    assert_eq!(tests[0]["periodic"], true, "{report}");
    let multisine = f(&tests[0], &["refined", "sim_position_rms_m"]);
    assert!(multisine < 1.87e-5, "{multisine}: {report}");
}

/// The open-loop rms (V, after the first 50 samples) on the Silverbox's arrow rows of a linear
/// model y[k] = −a₁y[k−1] − a₂y[k−2] + b₀u[k] + b₁u[k−1] fitted by least squares on its training
/// rows: the baseline a model of the oscillator must beat.
fn arx22_arrow_rms(file: &Path) -> f64 {
    let text = std::fs::read_to_string(file).expect("silverbox");
    let rows: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut cells = l.split(',');
            Some((cells.next()?.parse().ok()?, cells.next()?.parse().ok()?))
        })
        .collect();
    let regressor =
        |y: &dyn Fn(usize) -> f64, k: usize| [-y(k - 1), -y(k - 2), rows[k].0, rows[k - 1].0];
    let measured = |k: usize| rows[k].1;
    let train: Vec<usize> = (40652..105712).collect();
    let a = nalgebra::DMatrix::from_fn(train.len(), 4, |i, j| regressor(&measured, train[i])[j]);
    let b = nalgebra::DVector::from_fn(train.len(), |i, _| rows[train[i]].1);
    let theta = a.svd(true, true).solve(&b, 1e-15).expect("least squares");
    let (from, to) = (100, 40575);
    let mut simulated = vec![rows[from].1, rows[from + 1].1];
    for k in from + 2..to {
        let y = |j: usize| simulated[j - from];
        let x = regressor(&y, k);
        simulated.push(x.iter().zip(&theta).map(|(a, b)| a * b).sum());
    }
    let errors: Vec<f64> = (from + 50..to)
        .map(|k| simulated[k - from] - rows[k].1)
        .collect();
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}
