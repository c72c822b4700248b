//! The electromechanical positioning system of the LQG friction compensation study (seed 001):
//! a DC motor drives a ball screw through a flexible coupling, the screw moves a carriage.
//!
//! States of the design model, in screw-angle coordinates: motor angle φm and speed ωm, screw
//! (load-side) angle φl and speed ωl, motor torque M (a current-controlled servo amplifier with
//! a first-order lag). Inputs: the amplifier's input voltage, and the load-side disturbance
//! torque.
//!
//! ```text
//! Jm·ω̇m = M − c(φm − φl) − d(ωm − ωl)
//! Jl·ω̇l = c(φm − φl) + d(ωm − ωl) − Mf − lead·F
//! T·Ṁ   = Ks·sat(u) − M
//! ```
//!
//! Every value the paper does not give is chosen in `docs/rigs/positioning.md`, with the
//! figure of the paper it was matched to.

use std::f64::consts::TAU;

use hil_control::{Mat, StateSpace};
use serde::{Deserialize, Serialize};

use crate::RigError;
use crate::friction::{Levels, LuGreParams};
use crate::signal::{Signal, named};

/// The loop rate of the rig: the paper's 300 µs sampling period.
pub const RATE_HZ: f64 = 1.0e9 / 300_000.0;

/// The rig as the controllers are designed for it.
#[derive(Debug, Clone, PartialEq)]
pub struct PositioningNominal {
    /// Jm: motor rotor and drive-side coupling half [kg·m²].
    pub motor_inertia_kg_m2: f64,
    /// Jl: screw, load-side coupling half, carriage reflected through the lead [kg·m²].
    pub load_inertia_kg_m2: f64,
    /// c: coupling stiffness [N·m/rad]; with the inertias it puts the resonance near 100 Hz.
    pub coupling_stiffness_nm_rad: f64,
    /// d: coupling damping [N·m·s/rad].
    pub coupling_damping_nm_s_rad: f64,
    /// Carriage travel per screw radian [m/rad]: the paper's 50 rad/s = 0.02 m/s.
    pub lead_m_rad: f64,
    /// Ks: amplifier gain from input voltage to motor torque [N·m/V].
    pub servo_gain_nm_v: f64,
    /// Amplifier input range, symmetric [V]: Ks·limit = 0.1575 N·m, the motor's maximum.
    pub servo_limit_v: f64,
    /// T: lag of the current loop from command to torque [s].
    pub torque_lag_s: f64,
    /// Tachometer gain [V·s/rad].
    pub tacho_gain_v_s_rad: f64,
    /// Encoder counts per screw revolution (2500 lines, quadrature).
    pub encoder_counts_per_rev: f64,
    /// Load-side friction torque [N·m, rad, rad/s]: LuGre with Stribeck and memory.
    pub friction: LuGreParams,
}

impl Default for PositioningNominal {
    fn default() -> Self {
        PositioningNominal {
            motor_inertia_kg_m2: 3.0e-5,
            load_inertia_kg_m2: 2.0e-5,
            coupling_stiffness_nm_rad: 4.7,
            coupling_damping_nm_s_rad: 1.5e-3,
            lead_m_rad: 4.0e-4,
            servo_gain_nm_v: 0.01575,
            servo_limit_v: 10.0,
            torque_lag_s: 2.0e-4,
            tacho_gain_v_s_rad: 0.0286,
            encoder_counts_per_rev: 10_000.0,
            friction: LuGreParams {
                sigma0: 30.0,
                sigma1: 0.03,
                memory_s: 0.01,
                positive: Levels {
                    coulomb: 0.022,
                    stribeck_peak: 0.028,
                    viscous: 3.0e-5,
                    stribeck_velocity: 3.0,
                },
                negative: Levels {
                    coulomb: 0.020,
                    stribeck_peak: 0.025,
                    viscous: 3.0e-5,
                    stribeck_velocity: 3.0,
                },
            },
        }
    }
}

/// How the simulated rig departs from the nominal one: noise, offset and ripple of its
/// analog parts, and parameter errors the controllers do not know of.
#[derive(Debug, Clone, PartialEq)]
pub struct PositioningDeviations {
    /// Standard deviation of the amplifier's input noise, per sample [V].
    pub servo_noise_v: f64,
    /// Offset voltage of the analog amplifier [V].
    pub servo_offset_v: f64,
    /// Standard deviation of the tachometer's noise, per sample [V].
    pub tacho_noise_v: f64,
    /// Commutator ripple as a fraction of the reading.
    pub tacho_ripple: f64,
    /// Ripple periods per motor revolution.
    pub tacho_ripple_per_rev: f64,
    /// The simulated rig's Jl·load_inertia_scale and c·stiffness_scale.
    pub load_inertia_scale: f64,
    pub stiffness_scale: f64,
    pub initial_position_m: f64,
}

impl Default for PositioningDeviations {
    fn default() -> Self {
        PositioningDeviations {
            servo_noise_v: 2e-3,
            servo_offset_v: 0.0,
            tacho_noise_v: 5e-3,
            tacho_ripple: 0.01,
            tacho_ripple_per_rev: 14.0,
            load_inertia_scale: 1.0,
            stiffness_scale: 1.0,
            initial_position_m: 0.0,
        }
    }
}

/// `[rig] kind = "emps-lqg"`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "PositioningSection", into = "PositioningSection")]
pub struct PositioningRig {
    pub nominal: PositioningNominal,
    pub simulated: PositioningDeviations,
}

/// The encoder on the screw as carriage position, and the tachometer on the motor.
pub const SENSOR: [&str; 2] = ["position_m", "tacho_v"];
/// The carriage's position, unquantised, and the load-side friction torque.
pub const TRUTH: [&str; 2] = ["true_position_m", "true_friction_nm"];
pub const INPUTS: [&str; 1] = ["u_servo_v"];
/// A force on the carriage.
pub const DISTURBANCES: [&str; 1] = ["load_force_n"];

impl PositioningRig {
    pub fn sensor() -> Vec<Signal> {
        named(&SENSOR)
    }

    pub fn inputs() -> Vec<Signal> {
        named(&INPUTS)
    }

    pub fn validate(&self) -> Result<(), RigError> {
        let (n, s) = (&self.nominal, &self.simulated);
        let positive = [
            ("motor_inertia_kg_m2", n.motor_inertia_kg_m2),
            ("load_inertia_kg_m2", n.load_inertia_kg_m2),
            ("coupling_stiffness_nm_rad", n.coupling_stiffness_nm_rad),
            ("lead_m_rad", n.lead_m_rad),
            ("servo_gain_nm_v", n.servo_gain_nm_v),
            ("servo_limit_v", n.servo_limit_v),
            ("torque_lag_s", n.torque_lag_s),
            ("tacho_gain_v_s_rad", n.tacho_gain_v_s_rad),
            ("encoder_counts_per_rev", n.encoder_counts_per_rev),
            ("load_inertia_scale", s.load_inertia_scale),
            ("stiffness_scale", s.stiffness_scale),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError(format!("{name} = {v}: must be positive")));
            }
        }
        let non_negative = [
            ("coupling_damping_nm_s_rad", n.coupling_damping_nm_s_rad),
            ("servo_noise_v", s.servo_noise_v),
            ("tacho_noise_v", s.tacho_noise_v),
            ("tacho_ripple", s.tacho_ripple),
            ("tacho_ripple_per_rev", s.tacho_ripple_per_rev),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!("{name} = {v}: must be zero or positive")));
            }
        }
        for (name, v) in [
            ("servo_offset_v", s.servo_offset_v),
            ("initial_position_m", s.initial_position_m),
        ] {
            if !v.is_finite() {
                return Err(RigError(format!("{name} = {v}: must be finite")));
            }
        }
        n.friction.validate("friction.").map_err(RigError)
    }
}

impl PositioningNominal {
    /// Carriage travel per encoder count [m].
    pub fn encoder_step_m(&self) -> f64 {
        TAU * self.lead_m_rad / self.encoder_counts_per_rev
    }

    /// Maximum motor torque [N·m].
    pub fn max_torque_nm(&self) -> f64 {
        self.servo_gain_nm_v * self.servo_limit_v
    }

    /// The undamped coupling resonance [Hz].
    pub fn resonance_hz(&self) -> f64 {
        let c = self.coupling_stiffness_nm_rad;
        (c * (1.0 / self.motor_inertia_kg_m2 + 1.0 / self.load_inertia_kg_m2)).sqrt() / TAU
    }

    /// The linear model the controllers are designed with: viscous friction only (the mean of
    /// the two directions), no noise. `x = [φm, ωm, φl, ωl, M]`, `u = [amplifier voltage,
    /// load-side torque w]` (w: friction and `lead·F`, positive against positive motion),
    /// `y = [tacho_v, position_m]`; continuous time.
    pub fn linear_model(&self) -> StateSpace {
        let (jm, jl) = (self.motor_inertia_kg_m2, self.load_inertia_kg_m2);
        let (c, d) = (
            self.coupling_stiffness_nm_rad,
            self.coupling_damping_nm_s_rad,
        );
        let viscous = 0.5 * (self.friction.positive.viscous + self.friction.negative.viscous);
        let t = self.torque_lag_s;
        #[rustfmt::skip]
        let a = Mat::from_row_slice(5, 5, &[
            0.0,      1.0,     0.0,     0.0,                 0.0,
            -c / jm,  -d / jm, c / jm,  d / jm,              1.0 / jm,
            0.0,      0.0,     0.0,     1.0,                 0.0,
            c / jl,   d / jl,  -c / jl, -(d + viscous) / jl, 0.0,
            0.0,      0.0,     0.0,     0.0,                 -1.0 / t,
        ]);
        #[rustfmt::skip]
        let b = Mat::from_row_slice(5, 2, &[
            0.0,                      0.0,
            0.0,                      0.0,
            0.0,                      0.0,
            0.0,                      -1.0 / jl,
            self.servo_gain_nm_v / t, 0.0,
        ]);
        #[rustfmt::skip]
        let c_out = Mat::from_row_slice(2, 5, &[
            0.0, self.tacho_gain_v_s_rad, 0.0, 0.0,             0.0,
            0.0, 0.0,                     self.lead_m_rad, 0.0, 0.0,
        ]);
        StateSpace {
            a,
            b,
            c: c_out,
            d: Mat::zeros(2, 2),
            dt: None,
        }
    }
}

/// `[rig]` as files have always held it: one flat table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct PositioningSection {
    motor_inertia_kg_m2: f64,
    load_inertia_kg_m2: f64,
    coupling_stiffness_nm_rad: f64,
    coupling_damping_nm_s_rad: f64,
    lead_m_rad: f64,
    servo_gain_nm_v: f64,
    servo_limit_v: f64,
    torque_lag_s: f64,
    servo_noise_v: f64,
    servo_offset_v: f64,
    tacho_gain_v_s_rad: f64,
    tacho_noise_v: f64,
    tacho_ripple: f64,
    tacho_ripple_per_rev: f64,
    encoder_counts_per_rev: f64,
    friction: LuGreParams,
    load_inertia_scale: f64,
    stiffness_scale: f64,
    initial_position_m: f64,
}

impl Default for PositioningSection {
    fn default() -> Self {
        PositioningRig::default().into()
    }
}

impl From<PositioningSection> for PositioningRig {
    fn from(s: PositioningSection) -> Self {
        PositioningRig {
            nominal: PositioningNominal {
                motor_inertia_kg_m2: s.motor_inertia_kg_m2,
                load_inertia_kg_m2: s.load_inertia_kg_m2,
                coupling_stiffness_nm_rad: s.coupling_stiffness_nm_rad,
                coupling_damping_nm_s_rad: s.coupling_damping_nm_s_rad,
                lead_m_rad: s.lead_m_rad,
                servo_gain_nm_v: s.servo_gain_nm_v,
                servo_limit_v: s.servo_limit_v,
                torque_lag_s: s.torque_lag_s,
                tacho_gain_v_s_rad: s.tacho_gain_v_s_rad,
                encoder_counts_per_rev: s.encoder_counts_per_rev,
                friction: s.friction,
            },
            simulated: PositioningDeviations {
                servo_noise_v: s.servo_noise_v,
                servo_offset_v: s.servo_offset_v,
                tacho_noise_v: s.tacho_noise_v,
                tacho_ripple: s.tacho_ripple,
                tacho_ripple_per_rev: s.tacho_ripple_per_rev,
                load_inertia_scale: s.load_inertia_scale,
                stiffness_scale: s.stiffness_scale,
                initial_position_m: s.initial_position_m,
            },
        }
    }
}

impl From<PositioningRig> for PositioningSection {
    fn from(r: PositioningRig) -> Self {
        let (n, s) = (r.nominal, r.simulated);
        PositioningSection {
            motor_inertia_kg_m2: n.motor_inertia_kg_m2,
            load_inertia_kg_m2: n.load_inertia_kg_m2,
            coupling_stiffness_nm_rad: n.coupling_stiffness_nm_rad,
            coupling_damping_nm_s_rad: n.coupling_damping_nm_s_rad,
            lead_m_rad: n.lead_m_rad,
            servo_gain_nm_v: n.servo_gain_nm_v,
            servo_limit_v: n.servo_limit_v,
            torque_lag_s: n.torque_lag_s,
            servo_noise_v: s.servo_noise_v,
            servo_offset_v: s.servo_offset_v,
            tacho_gain_v_s_rad: n.tacho_gain_v_s_rad,
            tacho_noise_v: s.tacho_noise_v,
            tacho_ripple: s.tacho_ripple,
            tacho_ripple_per_rev: s.tacho_ripple_per_rev,
            encoder_counts_per_rev: n.encoder_counts_per_rev,
            friction: n.friction,
            load_inertia_scale: s.load_inertia_scale,
            stiffness_scale: s.stiffness_scale,
            initial_position_m: s.initial_position_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_the_papers_figures() {
        let p = PositioningNominal::default();
        assert!((p.max_torque_nm() - 0.1575).abs() < 1e-12);
        let f = p.resonance_hz();
        assert!((95.0..105.0).contains(&f), "resonance {f} Hz");
        // Maximum friction near 20 % of the maximum torque (at the tracks' top speed).
        let top_speed = 0.08 / p.lead_m_rad;
        let max_friction = p
            .friction
            .positive
            .stribeck_peak
            .max(p.friction.positive.coulomb + p.friction.positive.viscous * top_speed);
        let share = max_friction / p.max_torque_nm();
        assert!((0.15..0.25).contains(&share), "{share}");
        // 50 rad/s of the screw is 0.02 m/s of the carriage.
        assert!((50.0 * p.lead_m_rad - 0.02).abs() < 1e-12);
        assert!((p.encoder_step_m() - 0.2513e-6).abs() < 1e-10);
    }

    #[test]
    fn the_linear_model_has_the_coupling_resonance_and_a_rigid_body_mode() {
        let p = PositioningNominal::default();
        let sys = p.linear_model();
        assert_eq!((sys.states(), sys.inputs(), sys.outputs()), (5, 2, 2));
        let poles = sys.poles();
        // One pole at the origin (position), the torque lag at −1/T, and the coupling's pair
        // near its undamped frequency.
        assert!(poles.iter().any(|p| p.norm() < 1e-9), "{poles:?}");
        assert!(
            poles
                .iter()
                .any(|z| (z.re + 1.0 / p.torque_lag_s).abs() < 1e-6 && z.im == 0.0),
            "{poles:?}"
        );
        let pair = poles
            .iter()
            .find(|z| z.im > 0.0)
            .expect("the coupling's pair");
        assert!(
            (pair.norm() / TAU - p.resonance_hz()).abs() < 2.0,
            "{poles:?}"
        );
    }

    #[test]
    fn the_section_reads_and_writes_one_flat_table() {
        let text = "servo_noise_v = 0.0\nlead_m_rad = 5e-4\n";
        let rig: PositioningRig = toml::from_str(text).unwrap();
        assert_eq!(rig.nominal.lead_m_rad, 5e-4);
        assert_eq!(rig.simulated.servo_noise_v, 0.0);
        let back = toml::to_string(&rig).unwrap();
        let again: PositioningRig = toml::from_str(&back).unwrap();
        assert_eq!(again, rig);
        assert!(toml::from_str::<PositioningRig>("bogus = 1\n").is_err());
    }
}
