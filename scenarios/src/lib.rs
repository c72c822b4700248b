//! Reference generators: what the loop should track, and the exogenous inputs (disturbances)
//! that act on the plant, per tick. A scenario is a pure function of the tick.
//!
//! Every scenario publishes the tracked quantity and its two derivatives first
//! (`position_m, velocity_m_s, acceleration_m_s2`, or the load simulator's `force_n,
//! force_rate_n_s, force_accel_n_s2`), then its disturbances by name; plants bind to the
//! disturbances they know and ignore the others.

pub mod shaping;
pub mod table;

use std::path::PathBuf;

use hil_contract::Layout;
use hil_contract::process::UserProcess;
use hil_contract::tunable::{ParameterError, ParameterSpec};
use serde::{Deserialize, Serialize};

use table::{Table, TableError};

/// The benchmark's estimation record, shipped with the product so that the EMPS scenarios run
/// anywhere.
pub const EMPS_TRAIN_CSV: &str = include_str!("../../tests/data/emps/emps_train.csv");
/// The benchmark's validation record: the same reference plus voltage pulses.
pub const EMPS_PULSES_CSV: &str = include_str!("../../tests/data/emps/emps_test_pulses.csv");

pub const REFERENCE_SIGNALS: [&str; 3] = ["position_m", "velocity_m_s", "acceleration_m_s2"];

/// `[scenario]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum ScenarioConfig {
    /// The EMPS benchmark's reference `qg` of `emps_train.csv`.
    #[serde(rename = "emps-train")]
    EmpsTrain,
    /// The EMPS validation record: reference `qg` plus its voltage pulses on the drive input.
    #[serde(rename = "emps-pulses")]
    EmpsPulses,
    /// Replays a column of a CSV file as the position reference.
    #[serde(rename = "replay")]
    Replay(ReplayConfig),
    /// Point-to-point moves with trapezoidal velocity profiles.
    #[serde(rename = "p2p")]
    PointToPoint(PointToPointConfig),
    /// Track I of the positioning study: one move in one direction, near the amplifier's
    /// limits.
    #[serde(rename = "track1")]
    Track1(TrackConfig),
    /// Track II: out, reverse through zero speed without stopping, back, stop.
    #[serde(rename = "track2")]
    Track2(TrackConfig),
    /// Standstill, and a step of load force on the carriage (`load_force_n`).
    #[serde(rename = "force-step")]
    ForceStep(ForceStepConfig),
    /// Load simulator experiments (seed 000 §5.2): a sinusoidal force command while the tested
    /// actuator stands still ...
    #[serde(rename = "static")]
    StaticLoading(LoadingConfig),
    /// ... moves at 2 mm/s, 0.5 Hz, in phase with the command ...
    #[serde(rename = "dynamic")]
    DynamicLoading(LoadingConfig),
    /// ... with a phase of π/3 ...
    #[serde(rename = "out-of-phase")]
    OutOfPhaseLoading(LoadingConfig),
    /// ... or at 1.5 Hz.
    #[serde(rename = "frequency")]
    FrequencyLoading(LoadingConfig),
    /// A reference generator of the user's: a program publishing reference k through the node
    /// library; the loop's length is then `[loop] duration_s` or `ticks`.
    #[serde(rename = "process")]
    Process(UserProcess),
}

impl ScenarioConfig {
    /// The quantity its reference tracks: the load simulator's experiments track a force.
    pub fn tracked(&self) -> shaping::Tracked {
        match self {
            ScenarioConfig::StaticLoading(_)
            | ScenarioConfig::DynamicLoading(_)
            | ScenarioConfig::OutOfPhaseLoading(_)
            | ScenarioConfig::FrequencyLoading(_) => shaping::Tracked::Force,
            _ => shaping::Tracked::Position,
        }
    }

    /// The scenario's kind, as `[scenario] kind` and `--scenario` name it.
    pub fn name(&self) -> &'static str {
        match self {
            ScenarioConfig::EmpsTrain => "emps-train",
            ScenarioConfig::EmpsPulses => "emps-pulses",
            ScenarioConfig::Replay(_) => "replay",
            ScenarioConfig::PointToPoint(_) => "p2p",
            ScenarioConfig::Track1(_) => "track1",
            ScenarioConfig::Track2(_) => "track2",
            ScenarioConfig::ForceStep(_) => "force-step",
            ScenarioConfig::StaticLoading(_) => "static",
            ScenarioConfig::DynamicLoading(_) => "dynamic",
            ScenarioConfig::OutOfPhaseLoading(_) => "out-of-phase",
            ScenarioConfig::FrequencyLoading(_) => "frequency",
            ScenarioConfig::Process(_) => "process",
        }
    }

    /// The user's program, when the reference generator is one.
    pub fn process(&self) -> Option<&UserProcess> {
        match self {
            ScenarioConfig::Process(p) => Some(p),
            _ => None,
        }
    }

    /// The reference generator's parameter `name` (a program of the user's: the ones it
    /// declares; else the shaping of the scenario), or why there is none.
    pub fn parameter(&self, name: &str) -> Result<(usize, ParameterSpec), ParameterError> {
        match self {
            ScenarioConfig::Process(p) => p.parameter(name, "reference generator `process`"),
            _ => self.tracked().parameter(name),
        }
    }
}

/// A load simulator experiment: the force command `centre + amplitude·sin(2πft)` and the tested
/// actuator's speed `V·sin(2πf_a·t + φ)`. Unset motion parameters take the experiment's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadingConfig {
    pub force_amplitude_n: f64,
    pub force_centre_n: f64,
    pub force_frequency_hz: f64,
    /// Periods of the force command to run.
    pub cycles: u32,
    pub actuator_speed_m_s: Option<f64>,
    pub actuator_frequency_hz: Option<f64>,
    pub actuator_phase_rad: Option<f64>,
}

impl Default for LoadingConfig {
    fn default() -> Self {
        LoadingConfig {
            force_amplitude_n: 500.0,
            force_centre_n: -600.0,
            force_frequency_hz: 0.5,
            cycles: 5,
            actuator_speed_m_s: None,
            actuator_frequency_hz: None,
            actuator_phase_rad: None,
        }
    }
}

/// The signals of a load simulator scenario: the force command and its derivatives (the
/// tracked quantity's profile), then the tested actuator's motion (a disturbance).
pub const LOADING_SIGNALS: [&str; 5] = [
    "force_n",
    "force_rate_n_s",
    "force_accel_n_s2",
    "actuator_position_m",
    "actuator_velocity_m_s",
];

/// The tracks of the positioning study (its Figs. 4-5 are lost from the text): carriage
/// profiles with constant-acceleration pieces, at 80 % of the torque the rig can give beyond
/// friction, so that the command comes close to the amplifier's bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    pub max_velocity_m_s: f64,
    pub max_acceleration_m_s2: f64,
    /// Standstill before the track [s].
    pub dwell_s: f64,
    /// Standstill after the track, where limit cycles show [s].
    pub settle_s: f64,
    /// Times the track is run back to back (each with its dwell and settle).
    pub repeat: u32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            max_velocity_m_s: 0.08,
            max_acceleration_m_s2: 0.8,
            dwell_s: 0.1,
            settle_s: 0.6,
            repeat: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceStepConfig {
    pub force_n: f64,
    pub at_s: f64,
    pub duration_s: f64,
}

impl Default for ForceStepConfig {
    fn default() -> Self {
        // The study's disturbance experiment: 150 N on the carriage at 0.01 s.
        ForceStepConfig {
            force_n: 150.0,
            at_s: 0.01,
            duration_s: 0.3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    pub file: PathBuf,
    #[serde(default = "default_time_column")]
    pub time_column: String,
    #[serde(default = "default_position_column")]
    pub position_column: String,
    /// Extra columns published as disturbances: `{ column = "pulses_N", name = "input_disturbance_v" }`.
    #[serde(default)]
    pub disturbances: Vec<DisturbanceColumn>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceColumn {
    pub column: String,
    pub name: String,
    #[serde(default = "one")]
    pub gain: f64,
}

fn one() -> f64 {
    1.0
}
fn default_time_column() -> String {
    "t_s".into()
}
fn default_position_column() -> String {
    "qg_m".into()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointToPointConfig {
    /// Targets visited in order, starting from `start_m`.
    pub targets_m: Vec<f64>,
    pub start_m: f64,
    pub max_velocity_m_s: f64,
    pub max_acceleration_m_s2: f64,
    /// Standstill before the first move and after each.
    pub dwell_s: f64,
}

impl Default for PointToPointConfig {
    fn default() -> Self {
        // Moves of the EMPS axis's size: 0.2 m strokes at 0.25 m/s, well inside the ±10 V drive.
        PointToPointConfig {
            targets_m: vec![0.2, 0.05, 0.2, 0.0],
            start_m: 0.0,
            max_velocity_m_s: 0.25,
            max_acceleration_m_s2: 2.0,
            dwell_s: 0.5,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("[scenario]: {0}")]
    Invalid(String),
}

/// A scenario ready to be sampled at a given rate.
#[derive(Debug, Clone)]
pub struct Scenario {
    layout: Layout,
    source: Source,
    dt_s: f64,
}

#[derive(Debug, Clone)]
enum Source {
    /// Position and disturbances per tick, already at the loop rate.
    Samples {
        position: Vec<f64>,
        disturbances: Vec<Vec<f64>>,
    },
    Loading {
        force: (f64, f64, f64),
        /// Speed amplitude, frequency, phase of the tested actuator.
        actuator: (f64, f64, f64),
        ticks: u64,
    },
    Moves {
        segments: Vec<Segment>,
        /// Disturbances that switch from 0 to a value once: (time, value).
        steps: Vec<(f64, f64)>,
    },
}

/// One constant-acceleration piece of a point-to-point profile.
#[derive(Debug, Clone, Copy)]
struct Segment {
    t0: f64,
    q0: f64,
    v0: f64,
    a: f64,
}

impl Scenario {
    pub fn new(config: &ScenarioConfig, rate_hz: f64) -> Result<Scenario, ScenarioError> {
        let dt_s = 1.0 / rate_hz;
        match config {
            ScenarioConfig::EmpsTrain => {
                let table = Table::parse(EMPS_TRAIN_CSV, "emps_train.csv")?;
                Scenario::replay(&table, "t_s", "qg_m", &[], dt_s)
            }
            ScenarioConfig::EmpsPulses => {
                let table = Table::parse(EMPS_PULSES_CSV, "emps_test_pulses.csv")?;
                let pulses = DisturbanceColumn {
                    column: "pulses_N".into(),
                    name: "input_disturbance_v".into(),
                    gain: 1.0,
                };
                Scenario::replay(&table, "t_s", "qg_m", &[pulses], dt_s)
            }
            ScenarioConfig::Replay(c) => {
                let table = Table::read(&c.file)?;
                Scenario::replay(
                    &table,
                    &c.time_column,
                    &c.position_column,
                    &c.disturbances,
                    dt_s,
                )
            }
            ScenarioConfig::PointToPoint(c) => Scenario::point_to_point(c, dt_s),
            ScenarioConfig::StaticLoading(c) => Scenario::loading(c, (0.0, 0.5, 0.0), dt_s),
            ScenarioConfig::DynamicLoading(c) => Scenario::loading(c, (2e-3, 0.5, 0.0), dt_s),
            ScenarioConfig::OutOfPhaseLoading(c) => {
                Scenario::loading(c, (2e-3, 0.5, std::f64::consts::FRAC_PI_3), dt_s)
            }
            ScenarioConfig::FrequencyLoading(c) => Scenario::loading(c, (2e-3, 1.5, 0.0), dt_s),
            ScenarioConfig::Process(p) => Err(ScenarioError::Invalid(format!(
                "kind `process` (`{}`) runs as a process of its own, which `hil up` starts; it cannot run inside this one",
                p.shown()
            ))),
            ScenarioConfig::Track1(c) => Scenario::track(c, false, dt_s),
            ScenarioConfig::Track2(c) => Scenario::track(c, true, dt_s),
            ScenarioConfig::ForceStep(c) => {
                if !(c.force_n.is_finite() && c.at_s >= 0.0 && c.duration_s > c.at_s) {
                    return Err(ScenarioError::Invalid(
                        "force_n must be finite, 0 <= at_s < duration_s".into(),
                    ));
                }
                let rest = |t0| Segment {
                    t0,
                    q0: 0.0,
                    v0: 0.0,
                    a: 0.0,
                };
                Ok(Scenario {
                    layout: Layout::new(REFERENCE_SIGNALS.iter().copied().chain(["load_force_n"])),
                    source: Source::Moves {
                        segments: vec![rest(0.0), rest(c.duration_s)],
                        steps: vec![(c.at_s, c.force_n)],
                    },
                    dt_s,
                })
            }
        }
    }

    fn loading(
        c: &LoadingConfig,
        experiment: (f64, f64, f64),
        dt_s: f64,
    ) -> Result<Scenario, ScenarioError> {
        let actuator = (
            c.actuator_speed_m_s.unwrap_or(experiment.0),
            c.actuator_frequency_hz.unwrap_or(experiment.1),
            c.actuator_phase_rad.unwrap_or(experiment.2),
        );
        let finite = [
            c.force_amplitude_n,
            c.force_centre_n,
            actuator.0,
            actuator.2,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !(finite && c.force_frequency_hz > 0.0 && actuator.1 > 0.0 && c.cycles >= 1) {
            return Err(ScenarioError::Invalid(
                "force and actuator parameters must be finite, frequencies positive, cycles at \
                 least 1"
                    .into(),
            ));
        }
        let seconds = c.cycles as f64 / c.force_frequency_hz;
        Ok(Scenario {
            layout: Layout::new(LOADING_SIGNALS),
            source: Source::Loading {
                force: (c.force_centre_n, c.force_amplitude_n, c.force_frequency_hz),
                actuator,
                ticks: (seconds / dt_s).round() as u64 + 1,
            },
            dt_s,
        })
    }

    fn track(c: &TrackConfig, reversal: bool, dt_s: f64) -> Result<Scenario, ScenarioError> {
        let limits = [c.max_velocity_m_s, c.max_acceleration_m_s2];
        if !(limits.iter().all(|x| x.is_finite() && *x > 0.0)
            && c.dwell_s >= 0.0
            && c.settle_s >= 0.0
            && c.repeat >= 1)
        {
            return Err(ScenarioError::Invalid(
                "max_velocity_m_s and max_acceleration_m_s2 must be positive, dwell_s and \
                 settle_s not negative, repeat at least 1"
                    .into(),
            ));
        }
        let (v, a) = (c.max_velocity_m_s, c.max_acceleration_m_s2);
        let ramp = v / a;
        // (duration, acceleration) pieces of one run of the track.
        let pieces: Vec<(f64, f64)> = if reversal {
            vec![
                (c.dwell_s, 0.0),
                (ramp, a),
                (2.0 * ramp, 0.0),
                (2.0 * ramp, -a), // through zero speed at its middle
                (2.0 * ramp, 0.0),
                (ramp, a),
                (c.settle_s, 0.0),
            ]
        } else {
            vec![
                (c.dwell_s, 0.0),
                (ramp, a),
                (3.0 * ramp, 0.0),
                (ramp, -a),
                (c.settle_s, 0.0),
            ]
        };
        let mut segments = Vec::new();
        let (mut t, mut q, mut vel) = (0.0, 0.0, 0.0);
        for _ in 0..c.repeat {
            for &(duration, accel) in &pieces {
                if duration <= 0.0 {
                    continue;
                }
                segments.push(Segment {
                    t0: t,
                    q0: q,
                    v0: vel,
                    a: accel,
                });
                q += vel * duration + 0.5 * accel * duration * duration;
                vel += accel * duration;
                // The pieces end at rest exactly where the profile says so: friction
                // compensation switches on the sign of the reference speed.
                if vel.abs() < 1e-12 * v {
                    vel = 0.0;
                }
                t += duration;
            }
        }
        segments.push(Segment {
            t0: t,
            q0: q,
            v0: 0.0,
            a: 0.0,
        });
        Ok(Scenario {
            layout: Layout::new(REFERENCE_SIGNALS),
            source: Source::Moves {
                segments,
                steps: Vec::new(),
            },
            dt_s,
        })
    }

    fn replay(
        table: &Table,
        time_column: &str,
        position_column: &str,
        disturbance_columns: &[DisturbanceColumn],
        dt_s: f64,
    ) -> Result<Scenario, ScenarioError> {
        let t = table.time_column(time_column)?;
        let q = table.column(position_column)?;
        let mut columns = Vec::new();
        for d in disturbance_columns {
            let values: Vec<f64> = table
                .column(&d.column)?
                .iter()
                .map(|v| v * d.gain)
                .collect();
            columns.push(values);
        }
        let span = t[t.len() - 1] - t[0];
        let file_dt = span / (t.len() - 1).max(1) as f64;
        // At the file's own rate, replay sample by sample: the recording's time stamps jitter
        // by tens of ns and interpolating them would alter the reference the rig saw.
        let same_rate = ((file_dt - dt_s) / dt_s).abs() < 1e-3;
        let (position, disturbances) = if same_rate {
            (q.to_vec(), columns)
        } else {
            let ticks = (span / dt_s).floor() as usize + 1;
            let at = |column: &[f64]| -> Vec<f64> {
                (0..ticks)
                    .map(|k| interpolate(t, column, t[0] + k as f64 * dt_s))
                    .collect()
            };
            (at(q), columns.iter().map(|c| at(c)).collect())
        };
        let names = REFERENCE_SIGNALS
            .iter()
            .map(|s| s.to_string())
            .chain(disturbance_columns.iter().map(|d| d.name.clone()));
        Ok(Scenario {
            layout: Layout::new(names),
            source: Source::Samples {
                position,
                disturbances,
            },
            dt_s,
        })
    }

    fn point_to_point(c: &PointToPointConfig, dt_s: f64) -> Result<Scenario, ScenarioError> {
        if !(c.max_velocity_m_s > 0.0 && c.max_acceleration_m_s2 > 0.0 && c.dwell_s >= 0.0) {
            return Err(ScenarioError::Invalid(
                "max_velocity_m_s and max_acceleration_m_s2 must be positive, dwell_s not negative"
                    .into(),
            ));
        }
        if c.targets_m.is_empty() || c.targets_m.iter().any(|x| !x.is_finite()) {
            return Err(ScenarioError::Invalid(
                "targets_m must list at least one finite position".into(),
            ));
        }
        let (vmax, amax) = (c.max_velocity_m_s, c.max_acceleration_m_s2);
        let mut segments = Vec::new();
        let mut t = 0.0;
        let mut q = c.start_m;
        segments.push(Segment {
            t0: 0.0,
            q0: q,
            v0: 0.0,
            a: 0.0,
        });
        t += c.dwell_s;
        for &target in &c.targets_m {
            let d = target - q;
            let s = d.signum();
            let dist = d.abs();
            // Trapezoid, or triangle when the stroke is too short to reach vmax.
            let (t_acc, v_peak) = if dist * amax >= vmax * vmax {
                (vmax / amax, vmax)
            } else {
                ((dist / amax).sqrt(), (dist * amax).sqrt())
            };
            let d_acc = 0.5 * amax * t_acc * t_acc;
            let t_cruise = (dist - 2.0 * d_acc) / v_peak.max(f64::MIN_POSITIVE);
            if dist > 0.0 {
                segments.push(Segment {
                    t0: t,
                    q0: q,
                    v0: 0.0,
                    a: s * amax,
                });
                t += t_acc;
                segments.push(Segment {
                    t0: t,
                    q0: q + s * d_acc,
                    v0: s * v_peak,
                    a: 0.0,
                });
                t += t_cruise.max(0.0);
                segments.push(Segment {
                    t0: t,
                    q0: target - s * d_acc,
                    v0: s * v_peak,
                    a: -s * amax,
                });
                t += t_acc;
            }
            q = target;
            segments.push(Segment {
                t0: t,
                q0: q,
                v0: 0.0,
                a: 0.0,
            });
            t += c.dwell_s;
        }
        // The profile ends one dwell after the last move; the terminal segment holds position.
        segments.push(Segment {
            t0: t,
            q0: q,
            v0: 0.0,
            a: 0.0,
        });
        Ok(Scenario {
            layout: Layout::new(REFERENCE_SIGNALS),
            source: Source::Moves {
                segments,
                steps: Vec::new(),
            },
            dt_s,
        })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The scenario's own length in ticks, used when the loop settings give none.
    pub fn natural_ticks(&self) -> u64 {
        match &self.source {
            Source::Samples { position, .. } => position.len() as u64,
            Source::Loading { ticks, .. } => *ticks,
            Source::Moves { segments, .. } => {
                let end = segments.last().map(|s| s.t0).unwrap_or(0.0);
                (end / self.dt_s).round() as u64 + 1
            }
        }
    }

    /// Reference and disturbances at tick k. Past the end of a recording the last row holds.
    pub fn sample(&self, tick: u64, out: &mut [f64]) {
        match &self.source {
            Source::Samples {
                position,
                disturbances,
            } => {
                let n = position.len();
                let at = |k: i64| position[k.clamp(0, n as i64 - 1) as usize];
                let k = tick as i64;
                let dt = self.dt_s;
                out[0] = at(k);
                // Central differences: the recording is known ahead, so no lag is needed.
                out[1] = (at(k + 1) - at(k - 1)) / (2.0 * dt);
                out[2] = (at(k + 1) - 2.0 * at(k) + at(k - 1)) / (dt * dt);
                for (i, d) in disturbances.iter().enumerate() {
                    out[3 + i] = d[(tick as usize).min(d.len() - 1)];
                }
            }
            Source::Loading {
                force: (centre, amplitude, f),
                actuator: (speed, fa, phase),
                ..
            } => {
                let t = tick as f64 * self.dt_s;
                let w = std::f64::consts::TAU * f;
                out[0] = centre + amplitude * (w * t).sin();
                out[1] = amplitude * w * (w * t).cos();
                out[2] = -amplitude * w * w * (w * t).sin();
                // x_p = ∫ V·sin(wa·t + φ) dt from 0.
                let wa = std::f64::consts::TAU * fa;
                out[3] = speed / wa * (phase.cos() - (wa * t + phase).cos());
                out[4] = speed * (wa * t + phase).sin();
            }
            Source::Moves { segments, steps } => {
                let t = tick as f64 * self.dt_s;
                for (i, &(at, value)) in steps.iter().enumerate() {
                    out[3 + i] = if t >= at { value } else { 0.0 };
                }
                let i = segments.partition_point(|s| s.t0 <= t).saturating_sub(1);
                let s = segments[i];
                let tau = t - s.t0;
                out[0] = s.q0 + s.v0 * tau + 0.5 * s.a * tau * tau;
                out[1] = s.v0 + s.a * tau;
                out[2] = s.a;
            }
        }
    }
}

fn interpolate(t: &[f64], y: &[f64], at: f64) -> f64 {
    let i = t.partition_point(|&x| x <= at);
    if i == 0 {
        return y[0];
    }
    if i >= t.len() {
        return y[t.len() - 1];
    }
    let w = (at - t[i - 1]) / (t[i] - t[i - 1]);
    y[i - 1] + w * (y[i] - y[i - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `name()` is the kind the configuration is written with.
    #[test]
    fn each_scenario_is_named_as_its_configuration_kind() {
        let loading = LoadingConfig::default();
        let track = TrackConfig::default();
        for config in [
            ScenarioConfig::EmpsTrain,
            ScenarioConfig::EmpsPulses,
            ScenarioConfig::Replay(ReplayConfig {
                file: "x.csv".into(),
                time_column: default_time_column(),
                position_column: default_position_column(),
                disturbances: Vec::new(),
            }),
            ScenarioConfig::PointToPoint(PointToPointConfig::default()),
            ScenarioConfig::Track1(track.clone()),
            ScenarioConfig::Track2(track),
            ScenarioConfig::ForceStep(ForceStepConfig::default()),
            ScenarioConfig::StaticLoading(loading.clone()),
            ScenarioConfig::DynamicLoading(loading.clone()),
            ScenarioConfig::OutOfPhaseLoading(loading.clone()),
            ScenarioConfig::FrequencyLoading(loading),
        ] {
            let json = serde_json::to_value(&config).unwrap();
            assert_eq!(json["kind"].as_str(), Some(config.name()));
            // What the shaping's offset is in: the unit of the first reference signal.
            if let Ok(scenario) = Scenario::new(&config, RATE) {
                let first = &scenario.layout().names()[0];
                let in_newtons = first.ends_with("_n");
                assert_eq!(
                    config.tracked() == shaping::Tracked::Force,
                    in_newtons,
                    "{first}"
                );
            }
        }
    }

    const RATE: f64 = 1e9 / 300_000.0;

    fn samples(config: &ScenarioConfig) -> Vec<Vec<f64>> {
        let s = Scenario::new(config, RATE).unwrap();
        (0..s.natural_ticks())
            .map(|k| {
                let mut out = vec![0.0; s.layout().len()];
                s.sample(k, &mut out);
                out
            })
            .collect()
    }

    #[test]
    fn track_two_reverses_without_stopping_and_returns_to_its_start() {
        let c = TrackConfig::default();
        let rows = samples(&ScenarioConfig::Track2(c.clone()));
        let last = rows.last().unwrap();
        assert!(last[0].abs() < 1e-12 && last[1] == 0.0, "{last:?}");
        let peak = rows.iter().map(|r| r[1]).fold(f64::MIN, f64::max);
        let trough = rows.iter().map(|r| r[1]).fold(f64::MAX, f64::min);
        assert!(
            (peak - c.max_velocity_m_s).abs() < 1e-12
                && (trough + c.max_velocity_m_s).abs() < 1e-12
        );
        // The speed changes sign once between the dwell and the settle, never resting at 0.
        let moving: Vec<f64> = rows
            .iter()
            .map(|r| r[1])
            .skip_while(|v| *v == 0.0)
            .take_while(|v| *v != 0.0)
            .collect();
        let reversals = moving
            .windows(2)
            .filter(|w| w[0] > 0.0 && w[1] < 0.0)
            .count();
        assert_eq!(reversals, 1);
        assert!(
            moving.len() as f64 / RATE > 0.79,
            "one move of {} s",
            moving.len() as f64 / RATE
        );
        // Acceleration within the limit, position continuous.
        for w in rows.windows(2) {
            assert!(w[0][2].abs() <= c.max_acceleration_m_s2 + 1e-12);
            assert!((w[1][0] - w[0][0]).abs() <= c.max_velocity_m_s / RATE + 1e-12);
        }
    }

    #[test]
    fn track_one_moves_one_way_and_repeats() {
        let once = samples(&ScenarioConfig::Track1(TrackConfig::default()));
        assert!(once.iter().all(|r| r[1] >= 0.0));
        let stroke = once.last().unwrap()[0];
        assert!((stroke - 0.032).abs() < 1e-9, "{stroke}");
        let twice = samples(&ScenarioConfig::Track1(TrackConfig {
            repeat: 2,
            ..TrackConfig::default()
        }));
        assert!((twice.last().unwrap()[0] - 2.0 * stroke).abs() < 1e-9);
    }

    #[test]
    fn force_step_switches_once_at_its_time() {
        let c = ForceStepConfig::default();
        let s = Scenario::new(&ScenarioConfig::ForceStep(c.clone()), RATE).unwrap();
        let i = s.layout().position("load_force_n").unwrap();
        let rows = samples(&ScenarioConfig::ForceStep(c.clone()));
        let first = rows.iter().position(|r| r[i] != 0.0).unwrap();
        assert_eq!(first, (c.at_s * RATE).ceil() as usize);
        assert!(
            rows[first..]
                .iter()
                .all(|r| r[i] == c.force_n && r[0] == 0.0)
        );
    }

    #[test]
    fn bad_tracks_are_refused() {
        let bad = TrackConfig {
            repeat: 0,
            ..TrackConfig::default()
        };
        assert!(Scenario::new(&ScenarioConfig::Track2(bad), RATE).is_err());
    }
}
