//! The EMPS axis (Janot, Gautier, Brunot, 2019): a DC motor and ball screw moving a carriage,
//! seen from the load side, `M q̈ = gτ·u − Fv·q̇ − Fc·sign(q̇) − offset`.

use serde::{Deserialize, Serialize};

use crate::RigError;
use crate::effects::{BRISTLE_TOLERANCE, Effect, MAX_LOADS};
use crate::learned::MAX_HISTORY_ELEMENTS;
use crate::signal::{Signal, named};

/// The benchmark's sample rate.
pub const RATE_HZ: f64 = 1000.0;

/// The declared model's parameters; defaults are the benchmark's published IDIM-LS estimates
/// (PDF §3.4). What the cascade is tuned for and what identification estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct EmpsNominal {
    /// M1, moving mass seen on the load side [kg].
    pub mass_kg: f64,
    /// Fv1, viscous friction [N·s/m].
    pub viscous_n_s_m: f64,
    /// Fc1, Coulomb friction; also the break-away level at standstill [N].
    pub coulomb_n: f64,
    /// OF1, constant force offset, subtracted from the drive force [N].
    pub offset_n: f64,
    /// gτ, drive gain from command voltage to force [N/V].
    pub drive_gain_n_v: f64,
    /// Encoder resolution on the load side: 2.5 mm per motor turn / 50000 counts [m].
    pub encoder_step_m: f64,
    /// Ticks between a command and the drive force it makes (a drive's transport delay); the
    /// first command acts until then.
    pub input_delay_samples: usize,
}

impl Default for EmpsNominal {
    fn default() -> Self {
        EmpsNominal {
            mass_kg: 95.1089,
            viscous_n_s_m: 203.5034,
            coulomb_n: 20.3935,
            offset_n: -3.1648,
            drive_gain_n_v: 35.15065188248547,
            encoder_step_m: 5e-8,
            input_delay_samples: 0,
        }
    }
}

/// How a simulated EMPS axis departs from its declared model.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EmpsDeviations {
    pub initial_position_m: f64,
    /// Effects beyond the declared model, as `hil ident --data --write-plant` writes them
    /// (`[[rig.effects]]`). With none, the motion is solved exactly; with some, in sub-steps.
    pub effects: Vec<Effect>,
}

/// `[rig] kind = "emps"`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "EmpsSection", into = "EmpsSection")]
pub struct EmpsRig {
    pub nominal: EmpsNominal,
    pub simulated: EmpsDeviations,
}

/// The EMPS axis's signals: the encoder, and the drive's voltage command.
pub const SENSOR: [&str; 1] = ["position_m"];
/// The carriage's motion, unquantised.
pub const TRUTH: [&str; 2] = ["true_position_m", "true_velocity_m_s"];
pub const INPUTS: [&str; 1] = ["vir_v"];
/// Exogenous inputs from the scenario: a voltage added to the saturated command before the
/// drive gain (the benchmark's pulses), and an external force on the carriage.
pub const DISTURBANCES: [&str; 2] = ["input_disturbance_v", "load_force_n"];

impl EmpsRig {
    pub fn sensor() -> Vec<Signal> {
        named(&SENSOR)
    }

    pub fn inputs() -> Vec<Signal> {
        named(&INPUTS)
    }

    pub fn validate(&self) -> Result<(), RigError> {
        let (n, s) = (&self.nominal, &self.simulated);
        let positive = [("mass_kg", n.mass_kg), ("drive_gain_n_v", n.drive_gain_n_v)];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError(format!("{name} = {v}: must be positive")));
            }
        }
        let non_negative = [
            ("viscous_n_s_m", n.viscous_n_s_m),
            ("coulomb_n", n.coulomb_n),
            ("encoder_step_m", n.encoder_step_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!("{name} = {v}: must be zero or positive")));
            }
        }
        for (name, v) in [
            ("offset_n", n.offset_n),
            ("initial_position_m", s.initial_position_m),
        ] {
            if !v.is_finite() {
                return Err(RigError(format!("{name} = {v}: must be finite")));
            }
        }
        for (i, e) in s.effects.iter().enumerate() {
            e.validate(&format!("effects[{i}]"), n.mass_kg)
                .map_err(RigError)?;
        }
        let hystereses = s
            .effects
            .iter()
            .filter(|e| matches!(e, Effect::BoucWen { .. }))
            .count();
        if hystereses > 1 {
            return Err(RigError(format!(
                "effects: {hystereses} bouc_wen hystereses, at most one"
            )));
        }
        let elements: usize = s.effects.iter().map(|e| e.history_elements().len()).sum();
        if elements > MAX_HISTORY_ELEMENTS {
            return Err(RigError(format!(
                "effects: {elements} elasto-slide elements of the position's history, at most \
                 {MAX_HISTORY_ELEMENTS}"
            )));
        }
        let loads: Vec<f64> = s.effects.iter().filter_map(Effect::load_mass_kg).collect();
        if loads.len() > MAX_LOADS {
            return Err(RigError(format!(
                "effects: {} compliance and backlash loads, at most {MAX_LOADS}",
                loads.len()
            )));
        }
        if loads.iter().sum::<f64>() >= n.mass_kg {
            return Err(RigError(format!(
                "effects: the loads' masses add up to {} kg, not below mass_kg = {}",
                loads.iter().sum::<f64>(),
                n.mass_kg
            )));
        }
        let bristles: Vec<f64> = s
            .effects
            .iter()
            .filter_map(|e| match e {
                Effect::Lugre {
                    bristle_coulomb_n, ..
                } => Some(*bristle_coulomb_n),
                _ => None,
            })
            .collect();
        match bristles.as_slice() {
            [] => {}
            [level] if *level <= BRISTLE_TOLERANCE * n.coulomb_n => {}
            [level] => {
                return Err(RigError(format!(
                    "effects: lugre bristle_coulomb_n = {level} above coulomb_n = {}",
                    n.coulomb_n
                )));
            }
            _ => return Err(RigError("effects: lugre may appear once".into())),
        }
        Ok(())
    }
}

/// `[rig]` as a file holds it: one flat table, the declared model's values first.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct EmpsSection {
    mass_kg: f64,
    viscous_n_s_m: f64,
    coulomb_n: f64,
    offset_n: f64,
    drive_gain_n_v: f64,
    encoder_step_m: f64,
    initial_position_m: f64,
    #[serde(skip_serializing_if = "is_zero")]
    input_delay_samples: usize,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    effects: Vec<Effect>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Default for EmpsSection {
    fn default() -> Self {
        EmpsRig::default().into()
    }
}

impl From<EmpsSection> for EmpsRig {
    fn from(s: EmpsSection) -> Self {
        EmpsRig {
            nominal: EmpsNominal {
                mass_kg: s.mass_kg,
                viscous_n_s_m: s.viscous_n_s_m,
                coulomb_n: s.coulomb_n,
                offset_n: s.offset_n,
                drive_gain_n_v: s.drive_gain_n_v,
                encoder_step_m: s.encoder_step_m,
                input_delay_samples: s.input_delay_samples,
            },
            simulated: EmpsDeviations {
                initial_position_m: s.initial_position_m,
                effects: s.effects,
            },
        }
    }
}

impl From<EmpsRig> for EmpsSection {
    fn from(r: EmpsRig) -> Self {
        let (n, s) = (r.nominal, r.simulated);
        EmpsSection {
            mass_kg: n.mass_kg,
            viscous_n_s_m: n.viscous_n_s_m,
            coulomb_n: n.coulomb_n,
            offset_n: n.offset_n,
            drive_gain_n_v: n.drive_gain_n_v,
            encoder_step_m: n.encoder_step_m,
            initial_position_m: s.initial_position_m,
            input_delay_samples: n.input_delay_samples,
            effects: s.effects,
        }
    }
}
