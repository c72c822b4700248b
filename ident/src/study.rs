//! A calibration study anyone can rerun (`hil ident study`): records of every family —
//! each library effect, effects outside the library (a friction bump at one speed, an
//! amplifier whose gain sags, a payload put on mid-record, a rough spot of the guide),
//! combinations of three library effects, and clean records — with random parameters and
//! excitation drawn from one seed, each identified as a user would, and the outcome counted:
//! found, misnamed, missed (traced to its variable or not), false alarms.
//!
//! The records come from the product's simulated axis (`hil_sim::axis`), an EMPS-sized axis
//! in closed loop with a PD position controller, its encoder quantised to 50 nm and its
//! command noisy (5 mV); the effects outside the library are `learned` tables of the rig, so
//! that every family is simulated as `[[rig.effects]]` simulates it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hil_rig::effects::{Effect, EffectKind};
use hil_rig::learned::{Multiplier, Variable};
use hil_sim::axis::{Axis, AxisState};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::{IdentError, IdentOptions, IdentResult};

const GAIN_N_V: f64 = 35.15;

/// A family of records: what each of its records holds, and what identification should say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    Library(EffectKind),
    SpeedBump,
    InputSag,
    Payload,
    RoughSpot,
    /// Three library effects of different variables in one record.
    Combination,
    Clean,
}

/// Whether a record of its own is drawn for a library effect: not for an asymmetric Coulomb
/// level, which is the declared model's on moving samples (reported as equivalent, not found).
fn drawn_alone(kind: EffectKind) -> bool {
    kind != EffectKind::AsymmetricCoulomb
}

/// The library effects combinations are drawn from, grouped so that no two share a variable.
const COMBINABLE: [&[EffectKind]; 4] = [
    &[
        EffectKind::AsymmetricViscous,
        EffectKind::Stribeck,
        EffectKind::QuadraticDrag,
    ],
    &[EffectKind::PositionRipple, EffectKind::PositionSpring],
    &[EffectKind::PeriodicDisturbance],
    &[EffectKind::ViscousDrift],
];

impl Family {
    pub fn all() -> Vec<Family> {
        EffectKind::ALL
            .into_iter()
            .filter(|k| drawn_alone(*k))
            .map(Family::Library)
            .chain([
                Family::SpeedBump,
                Family::InputSag,
                Family::Payload,
                Family::RoughSpot,
                Family::Combination,
                Family::Clean,
            ])
            .collect()
    }

    pub fn name(self) -> String {
        match self {
            Family::Library(k) => k.name().to_string(),
            Family::SpeedBump => "speed_bump".into(),
            Family::InputSag => "input_sag".into(),
            Family::Payload => "payload".into(),
            Family::RoughSpot => "rough_spot".into(),
            Family::Combination => "combination_of_three".into(),
            Family::Clean => "clean".into(),
        }
    }
}

/// What a record should be found to hold: a library effect by name, or a learned table in
/// a variable (times a multiplier), which `unexplained` may trace under `against`.
#[derive(Debug, Clone, PartialEq)]
enum Expected {
    Named(EffectKind),
    Learned {
        variable: Variable,
        times: Multiplier,
        against: &'static str,
    },
}

/// One drawn record: its effects and what they should be found as.
struct Drawn {
    effects: Vec<Effect>,
    expected: Vec<Expected>,
    with_load: bool,
}

fn draw(family: Family, rng: &mut ChaCha8Rng) -> Drawn {
    let mut with_load = false;
    let (effects, expected) = match family {
        Family::Library(kind) => {
            with_load = kind == EffectKind::LoadCoulomb;
            (vec![library_effect(kind, rng)], vec![Expected::Named(kind)])
        }
        Family::Combination => {
            let mut groups: Vec<&[EffectKind]> = COMBINABLE.to_vec();
            // Three of the four groups, one effect of each.
            groups.remove(rng.random_range(0..groups.len()));
            let kinds: Vec<EffectKind> = groups
                .iter()
                .map(|g| g[rng.random_range(0..g.len())])
                .collect();
            (
                kinds.iter().map(|k| library_effect(*k, rng)).collect(),
                kinds.iter().map(|k| Expected::Named(*k)).collect(),
            )
        }
        Family::SpeedBump => {
            let at = rng.random_range(0.06..0.1);
            let size = rng.random_range(6.0..10.0);
            let knots: Vec<f64> = (0..=40)
                .map(|i| 0.002 + 0.2 * f64::from(i) / 40.0)
                .collect();
            let bump = |v: f64| size * (-((v - at) / 0.015_f64).powi(2)).exp();
            let values: Vec<f64> = knots.iter().map(|v| bump(*v)).collect();
            (
                vec![Effect::Learned {
                    variable: Variable::Velocity,
                    times: Multiplier::One,
                    knots: knots
                        .iter()
                        .rev()
                        .map(|k| -k)
                        .chain(knots.clone())
                        .collect(),
                    values: values
                        .iter()
                        .rev()
                        .map(|v| -v)
                        .chain(values.clone())
                        .collect(),
                }],
                vec![learned(Variable::Velocity, Multiplier::One, "velocity")],
            )
        }
        Family::InputSag => {
            // Above the median command of this excitation (about 35 N; 90 % of the commands
            // are below 75 N), so that the sag acts on a good part of the record.
            let above = rng.random_range(40.0..60.0);
            let ratio = rng.random_range(0.7..0.85);
            // The force the table takes away beyond `above`: (1 − ratio)·(|τ| − above).
            let lost = (1.0 - ratio) * (400.0 - above);
            (
                vec![Effect::Learned {
                    variable: Variable::Input,
                    times: Multiplier::One,
                    knots: vec![-400.0, -above, above, 400.0],
                    values: vec![-lost, 0.0, 0.0, lost],
                }],
                vec![learned(Variable::Input, Multiplier::One, "input")],
            )
        }
        Family::Payload => {
            let at = rng.random_range(8.0..17.0);
            let mass = rng.random_range(10.0..20.0);
            (
                vec![Effect::Learned {
                    variable: Variable::Time,
                    times: Multiplier::Acceleration,
                    knots: vec![at - 0.01, at + 0.01],
                    values: vec![0.0, mass],
                }],
                vec![learned(Variable::Time, Multiplier::Acceleration, "time")],
            )
        }
        Family::RoughSpot => {
            let at = rng.random_range(0.05..0.14);
            let size = rng.random_range(4.0..8.0);
            let width = rng.random_range(0.004..0.008);
            let knots: Vec<f64> = (0..=80).map(|i| 0.25 * f64::from(i) / 80.0).collect();
            (
                vec![Effect::Learned {
                    variable: Variable::Position,
                    times: Multiplier::Direction,
                    values: knots
                        .iter()
                        .map(|q| size * (-((q - at) / width).powi(2)).exp())
                        .collect(),
                    knots,
                }],
                vec![learned(
                    Variable::Position,
                    Multiplier::Direction,
                    "position",
                )],
            )
        }
        Family::Clean => (Vec::new(), Vec::new()),
    };
    Drawn {
        effects,
        expected,
        with_load,
    }
}

fn learned(variable: Variable, times: Multiplier, against: &'static str) -> Expected {
    Expected::Learned {
        variable,
        times,
        against,
    }
}

/// A library effect of a size a drive engineer meets, drawn at random.
fn library_effect(kind: EffectKind, rng: &mut ChaCha8Rng) -> Effect {
    let mut r = |lo: f64, hi: f64| rng.random_range(lo..hi);
    let sign = if r(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
    match kind {
        EffectKind::AsymmetricViscous => Effect::AsymmetricViscous {
            viscous_difference_n_s_m: sign * r(20.0, 50.0),
        },
        EffectKind::AsymmetricCoulomb => Effect::AsymmetricCoulomb {
            coulomb_positive_n: r(2.0, 5.0),
            coulomb_negative_n: 0.0,
        },
        EffectKind::Stribeck => Effect::Stribeck {
            peak_minus_coulomb_n: r(8.0, 15.0),
            speed_m_s: r(0.01, 0.03),
        },
        EffectKind::PositionRipple => Effect::PositionRipple {
            sin_n: r(2.0, 4.0),
            cos_n: r(-2.0, 2.0),
            period_m: r(2e-3, 5e-3),
            harmonics: Vec::new(),
        },
        EffectKind::PositionSpring => Effect::PositionSpring {
            stiffness_n_m: r(100.0, 300.0),
        },
        EffectKind::QuadraticDrag => Effect::QuadraticDrag {
            n_s2_m2: r(400.0, 1000.0),
        },
        EffectKind::LoadCoulomb => Effect::LoadCoulomb {
            coulomb_per_load: r(0.02, 0.05),
        },
        EffectKind::ViscousDrift => Effect::ViscousDrift {
            n_s_m_per_s: sign * r(1.0, 3.0),
        },
        EffectKind::PeriodicDisturbance => Effect::PeriodicDisturbance {
            sin_n: r(2.0, 4.0),
            cos_n: r(-2.0, 2.0),
            frequency_hz: r(3.0, 8.0),
        },
        EffectKind::PositionCoulomb => Effect::PositionCoulomb {
            profile_1_n: r(2.0, 4.0),
            profile_2_n: r(-3.0, 3.0),
            profile_3_n: 0.0,
            profile_4_n: 0.0,
            from_m: 0.02,
            to_m: 0.18,
        },
        EffectKind::Compliance => Effect::Compliance {
            load_mass_kg: r(10.0, 25.0),
            frequency_hz: r(8.0, 20.0),
            damping_ratio: 0.05,
        },
        EffectKind::Backlash => Effect::Backlash {
            load_mass_kg: r(10.0, 25.0),
            gap_m: r(5e-5, 2e-4),
            contact_frequency_hz: 40.0,
        },
        EffectKind::Lugre => Effect::Lugre {
            bristle_coulomb_n: 19.0,
            bristle_damping_n_s_m: r(500.0, 2000.0),
            presliding_m: r(1e-5, 5e-5),
        },
        // A hysteresis of a mount or a guide that saturates over a few centimetres, at a
        // level of tens of newtons, its branches of either curvature.
        EffectKind::BoucWen => {
            let beta_gamma_per_m = r(30.0, 100.0);
            Effect::BoucWen {
                hysteresis_stiffness_n_m: r(2000.0, 5000.0),
                beta_gamma_per_m,
                beta_delta_per_m: beta_gamma_per_m * r(-0.5, 0.5),
            }
        }
    }
}

/// 25 s at 1 kHz of the axis with `effects` under a PD position loop following two tones of
/// random amplitude and frequency, written as a CSV (`t_s,qm_m,vir_V,fl_N,qg_m`).
fn simulate(
    path: &Path,
    effects: Vec<Effect>,
    with_load: bool,
    rng: &mut ChaCha8Rng,
) -> IdentResult<()> {
    let axis = Axis {
        mass_kg: 95.0,
        viscous_n_s_m: 200.0,
        coulomb_n: 20.0,
        offset_n: -3.0,
        effects,
    };
    let (a1, f1) = (rng.random_range(0.05..0.08), rng.random_range(0.15..0.3));
    let (a2, f2) = (rng.random_range(0.01..0.02), rng.random_range(0.6..1.0));
    let tau = std::f64::consts::TAU;
    let reference = |t: f64| 0.1 + a1 * (tau * f1 * t).sin() + a2 * (tau * f2 * t).sin();
    let dt = 1e-3;
    let mut x = AxisState::at_rest(reference(0.0));
    let mut previous = x.position_m;
    let mut text = String::from("t_s,qm_m,vir_V,fl_N,qg_m\n");
    for k in 0..25_000 {
        let t = k as f64 * dt;
        let r = reference(t);
        let measured = (x.position_m / 5e-8).round() * 5e-8;
        let speed = (measured - previous) / dt;
        previous = measured;
        let noise = 0.005 * (rng.random::<f64>() - 0.5);
        let u = (240.0 * (160.0 * (r - measured) - speed)).clamp(-10.0, 10.0) + noise;
        let load = if with_load {
            150.0 + 250.0 * (tau * 0.13 * t).sin()
        } else {
            0.0
        };
        let _ = writeln!(text, "{t},{measured},{u},{load},{r}");
        axis.step(&mut x, GAIN_N_V * u, load, dt);
    }
    std::fs::write(path, text).map_err(|source| IdentError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// The counts of one family.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Counts {
    pub records: usize,
    /// Expected effects found under their name (or, outside the library, learned in their
    /// variable).
    pub found: usize,
    /// Records where a library effect that is not there was named with 30 % of the residual
    /// or more.
    pub misnamed: usize,
    /// Expected effects not found.
    pub missed: usize,
    /// Of the missed, those `unexplained` traces to their variable.
    pub traced: usize,
    /// Clean records with anything found or unexplained.
    pub false_alarms: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Study {
    pub seed: u64,
    pub n: usize,
    pub families: BTreeMap<String, Counts>,
}

/// What a study tells as it goes.
pub trait StudyProgress: Sync {
    fn record(&self, _family: &str, _index: usize) {}
}

impl StudyProgress for () {}

/// Runs the study: `n` records per family from `seed` (each family's from a stream of its own,
/// so that a record is the same whichever families run), identified in `dir` (records written
/// there and removed after).
pub fn study(
    n: usize,
    seed: u64,
    families: &[Family],
    dir: &Path,
    progress: &dyn StudyProgress,
) -> IdentResult<Study> {
    std::fs::create_dir_all(dir).map_err(|source| IdentError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let mut counts = BTreeMap::new();
    for family in families {
        // Each family's records from its own stream: the same records whichever families run.
        let mut rng = ChaCha8Rng::seed_from_u64(family_seed(seed, &family.name()));
        let entry: &mut Counts = counts.entry(family.name()).or_default();
        for i in 0..n {
            progress.record(&family.name(), i);
            let drawn = draw(*family, &mut rng);
            let path: PathBuf = dir.join(format!("{}-{i}.csv", family.name()));
            simulate(&path, drawn.effects.clone(), drawn.with_load, &mut rng)?;
            let mut options = IdentOptions::of(path.clone());
            options.input_gain = GAIN_N_V;
            if drawn.with_load {
                options.load = Some("fl_N".into());
            }
            let (report, _) = crate::identify(&options, &())?;
            let _ = std::fs::remove_file(&path);
            let report = serde_json::to_value(&report)?;
            tally(entry, &drawn.expected, &report);
        }
    }
    Ok(Study {
        seed,
        n,
        families: counts,
    })
}

/// The seed of a family's stream: the study's seed and the family's name, mixed (FNV-1a).
fn family_seed(seed: u64, family: &str) -> u64 {
    family.bytes().fold(0xcbf2_9ce4_8422_2325 ^ seed, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Adds one record's outcome to its family's counts.
fn tally(counts: &mut Counts, expected: &[Expected], report: &serde_json::Value) {
    counts.records += 1;
    let empty = Vec::new();
    let found = report["found"].as_array().unwrap_or(&empty);
    let unexplained = report["unexplained"].as_array().unwrap_or(&empty);
    if expected.is_empty() {
        if !found.is_empty() || !unexplained.is_empty() {
            counts.false_alarms += 1;
        }
        return;
    }
    let is = |f: &serde_json::Value, e: &Expected| match e {
        Expected::Named(k) => f["effect"] == k.name(),
        Expected::Learned {
            variable, times, ..
        } => {
            f["effect"] == "learned"
                && f["learned"]["variable"] == variable.name()
                && f["learned"]["times"] == times.name()
        }
    };
    for e in expected {
        if found.iter().any(|f| is(f, e)) {
            counts.found += 1;
        } else {
            counts.missed += 1;
            let against = match e {
                Expected::Named(k) => crate::learned::Learned::competitor_of(*k).variable.name(),
                Expected::Learned { against, .. } => against,
            };
            if unexplained.iter().any(|u| u["against"] == against)
                || found.iter().any(|f| f["learned"]["variable"] == against)
            {
                counts.traced += 1;
            }
        }
    }
    let misnamed = found.iter().any(|f| {
        f["effect"] != "learned"
            && !expected.iter().any(|e| is(f, e))
            && f["share_of_residual"].as_f64().unwrap_or(0.0) >= 0.3
    });
    if misnamed {
        counts.misnamed += 1;
    }
}

impl Study {
    /// The confusion matrix as a table, one family per line.
    pub fn table(&self) -> String {
        let mut text = format!(
            "identification study: {} records per family, seed {}\n{:<24} {:>7} {:>6} {:>9} {:>7} {:>7} {:>13}\n",
            self.n,
            self.seed,
            "family",
            "records",
            "found",
            "misnamed",
            "missed",
            "traced",
            "false_alarms"
        );
        for (name, c) in &self.families {
            let _ = writeln!(
                text,
                "{name:<24} {:>7} {:>6} {:>9} {:>7} {:>7} {:>13}",
                c.records, c.found, c.misnamed, c.missed, c.traced, c.false_alarms
            );
        }
        text
    }
}

/// The families by name (`--families`), all by default.
pub fn parse_families(names: &[String]) -> IdentResult<Vec<Family>> {
    if names.is_empty() {
        return Ok(Family::all());
    }
    names
        .iter()
        .map(|n| {
            Family::all()
                .into_iter()
                .find(|f| f.name() == *n)
                .ok_or_else(|| {
                    IdentError::Input(format!(
                        "--families {n}: known families are {}",
                        Family::all()
                            .iter()
                            .map(|f| f.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })
        })
        .collect()
}
