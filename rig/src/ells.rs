//! The electric linear load simulator (ELLS) of the OBAC study (seed 000): a servo motor and
//! ball screw push, through a force sensor of stiffness kp, against an actuator under test that
//! moves on its own. Eq. (6) of the paper:
//!
//! ```text
//! F_L = kp·(θ/ks − x_p)                      force sensor, ks = 2π/ls
//! J·ω̇ = kt·i − ζ(t, x)·Tf(ω, F_L, z) − F_L/ks
//! τ_i·di/dt = sat(u[k−1]) − i                current loop (~500 Hz), one sample of delay
//! ```
//!
//! `Tf` is the improved LuGre model of eqs. (7)-(9): Coulomb and static torques linear in
//! |F_L|, per direction (Table 1). `ζ(t, x)` is how far the rig's friction is from that model
//! (a deviation of the simulated rig, which the adaptive controller estimates). Every value the
//! paper does not give is chosen and documented in `docs/rigs/ells.md`.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::RigError;
use crate::friction::{self, Levels};
use crate::signal::{Signal, named};

/// The loop rate of the rig. The paper gives none; with §5.2's k2 = 750 1/s the speed loop
/// needs the sample, the drive's current loop and the speed measurement to cost less than
/// about 1 ms together, which a 1 kHz loop with one sample of delay does not leave (13° of
/// phase margin; it chatters at the current limit). 5 kHz leaves 59°.
pub const RATE_HZ: f64 = 5000.0;

/// One direction of Table 1: `Tc = ac·|F_L| + bc`, `Ts = as·|F_L| + bs`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadFriction {
    pub a_c: f64,
    pub b_c: f64,
    pub a_s: f64,
    pub b_s: f64,
    pub sigma2: f64,
    pub omega_st: f64,
}

impl LoadFriction {
    /// The Stribeck curve's levels at load `force_n`.
    pub fn at(&self, force_n: f64) -> Levels {
        Levels {
            coulomb: self.a_c * force_n.abs() + self.b_c,
            stribeck_peak: self.a_s * force_n.abs() + self.b_s,
            viscous: self.sigma2,
            stribeck_velocity: self.omega_st,
        }
    }
}

/// The improved LuGre model with load effect, eq. (9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImprovedLuGre {
    pub sigma0: f64,
    pub sigma1: f64,
    pub positive: LoadFriction,
    pub negative: LoadFriction,
}

impl ImprovedLuGre {
    /// Table 1 of the paper: the identified parameters.
    pub fn table1() -> ImprovedLuGre {
        ImprovedLuGre {
            sigma0: 351.03,
            sigma1: 0.9014,
            positive: LoadFriction {
                a_c: 1.01e-4,
                b_c: 0.3317,
                a_s: 1.13e-4,
                b_s: 0.5189,
                sigma2: 0.0173,
                omega_st: 0.3468,
            },
            negative: LoadFriction {
                a_c: 1.07e-4,
                b_c: 0.2755,
                a_s: 1.46e-4,
                b_s: 0.5006,
                sigma2: 0.0234,
                omega_st: 0.3431,
            },
        }
    }

    pub fn direction(&self, speed: f64) -> &LoadFriction {
        if speed < 0.0 {
            &self.negative
        } else {
            &self.positive
        }
    }

    /// `g(ω, F_L)` of eq. (9).
    pub fn g(&self, speed: f64, force_n: f64) -> f64 {
        friction::stribeck(self.direction(speed).at(force_n), speed)
    }

    /// As the shared LuGre model sees it, for one step at load `force_n`.
    pub fn lugre(&self) -> friction::LuGreParams {
        friction::LuGreParams {
            sigma0: self.sigma0,
            sigma1: self.sigma1,
            memory_s: 0.0,
            positive: self.positive.at(0.0),
            negative: self.negative.at(0.0),
        }
    }

    pub fn validate(&self) -> Result<(), RigError> {
        for (name, v) in [("sigma0", self.sigma0), ("sigma1", self.sigma1)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!(
                    "friction.{name} = {v}: must be zero or positive"
                )));
            }
        }
        for (dir, d) in [("positive", &self.positive), ("negative", &self.negative)] {
            for (name, v) in [
                ("a_c", d.a_c),
                ("b_c", d.b_c),
                ("a_s", d.a_s),
                ("b_s", d.b_s),
                ("sigma2", d.sigma2),
                ("omega_st", d.omega_st),
            ] {
                // g(ω, F) divides the bristle rate: the unloaded levels must be positive.
                let strictly = matches!(name, "omega_st" | "b_c" | "b_s");
                if !(v.is_finite() && v >= 0.0) || (strictly && v == 0.0) {
                    let need = if strictly {
                        "positive"
                    } else {
                        "zero or positive"
                    };
                    return Err(RigError(format!(
                        "friction.{dir}.{name} = {v}: must be {need}"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// How far the rig's friction is from the identified model: `ζ = offset·(1 + a_x·sin(2π·x/λ))
/// ·(1 + a_t·(1 − e^{−t/τ}))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionDrift {
    pub offset: f64,
    pub position_amplitude: f64,
    pub position_period_m: f64,
    pub warmup_amplitude: f64,
    pub warmup_time_constant_s: f64,
}

impl Default for FrictionDrift {
    fn default() -> Self {
        FrictionDrift {
            offset: 1.25,
            position_amplitude: 0.1,
            position_period_m: 2.54e-3,
            warmup_amplitude: -0.2,
            warmup_time_constant_s: 8.0,
        }
    }
}

impl FrictionDrift {
    pub fn scale(&self, time_s: f64, position_m: f64) -> f64 {
        let ripple =
            1.0 + self.position_amplitude * (TAU * position_m / self.position_period_m).sin();
        let warmup =
            1.0 + self.warmup_amplitude * -(-time_s / self.warmup_time_constant_s).exp_m1();
        self.offset * ripple * warmup
    }
}

/// The rig as the controllers are designed for it.
#[derive(Debug, Clone, PartialEq)]
pub struct EllsNominal {
    /// J: motor and screw, with the nut's mass reflected [kg·m²] (§5.2).
    pub inertia_kg_m2: f64,
    /// kt [N·m/A] (§5.2).
    pub torque_constant_nm_a: f64,
    /// ls: screw lead [m] (§5.2).
    pub lead_m: f64,
    /// kp: stiffness between the load simulator and the tested actuator (force sensor, fixture
    /// and load spring) [N/m]. The paper gives none; its gains fix it: the cross term
    /// −(kp/ks)·e1 of (44) and k2 make `s² + k2·s + (kp/ks)²`, well damped (ζ = 0.93) at
    /// 1 kN/mm and undamped at a rigid sensor's 50 kN/mm.
    pub sensor_stiffness_n_m: f64,
    /// Maximum current [A] (§5.1).
    pub current_limit_a: f64,
    /// Bandwidth of the drive's current loop [Hz] (Remark 1: up to 500 Hz).
    pub current_bandwidth_hz: f64,
    /// Samples between the command and its effect (computation and transfer to the drive).
    pub delay_samples: u32,
    /// Motor encoder counts per revolution.
    pub encoder_counts_per_rev: f64,
    /// The identified friction model (Table 1).
    pub friction: ImprovedLuGre,
}

impl Default for EllsNominal {
    fn default() -> Self {
        EllsNominal {
            inertia_kg_m2: 2.6e-3,
            torque_constant_nm_a: 1.65,
            lead_m: 2.54e-3,
            sensor_stiffness_n_m: 1.0e6,
            current_limit_a: 10.0,
            current_bandwidth_hz: 500.0,
            delay_samples: 1,
            encoder_counts_per_rev: 131_072.0,
            friction: ImprovedLuGre::table1(),
        }
    }
}

impl EllsNominal {
    /// ks = 2π/ls [rad/m].
    pub fn ks(&self) -> f64 {
        TAU / self.lead_m
    }
}

/// How the simulated rig departs from the nominal one.
#[derive(Debug, Clone, PartialEq)]
pub struct EllsDeviations {
    /// Standard deviation of the force sensor's noise, per sample [N].
    pub force_noise_n: f64,
    /// Noise of the tested actuator's position and speed sensors [m, m/s].
    pub actuator_position_noise_m: f64,
    pub actuator_speed_noise_m_s: f64,
    /// How the rig's real friction departs from the identified model.
    pub drift: FrictionDrift,
    /// The force the loop starts at (the command's centre) [N].
    pub initial_force_n: f64,
    /// d0 of eq. (6), the parameter uncertainty: the rig's kp and J are these multiples of the
    /// nominal values, which the controllers are designed with.
    pub stiffness_scale: f64,
    pub inertia_scale: f64,
}

impl Default for EllsDeviations {
    fn default() -> Self {
        EllsDeviations {
            force_noise_n: 8.0,
            actuator_position_noise_m: 1e-6,
            actuator_speed_noise_m_s: 2e-5,
            drift: FrictionDrift::default(),
            initial_force_n: -600.0,
            stiffness_scale: 1.0,
            inertia_scale: 1.0,
        }
    }
}

/// `[rig] kind = "ells"`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "EllsSection", into = "EllsSection")]
pub struct EllsRig {
    pub nominal: EllsNominal,
    pub simulated: EllsDeviations,
}

/// The force sensor, the motor encoder (speed as the drive reports it), the tested actuator's
/// position and speed sensors.
pub const SENSOR: [&str; 5] = [
    "force_n",
    "motor_speed_rad_s",
    "motor_angle_rad",
    "actuator_position_m",
    "actuator_velocity_m_s",
];
/// The force without sensor noise, the friction torque, and the drift ζ of the friction.
pub const TRUTH: [&str; 3] = ["true_force_n", "true_friction_nm", "true_friction_scale"];
pub const INPUTS: [&str; 1] = ["current_a"];
/// The tested actuator's motion, which pushes the rig (both or neither).
pub const DISTURBANCES: [&str; 2] = ["actuator_position_m", "actuator_velocity_m_s"];

impl EllsRig {
    pub fn sensor() -> Vec<Signal> {
        named(&SENSOR)
    }

    pub fn inputs() -> Vec<Signal> {
        named(&INPUTS)
    }

    /// The rig's own kp and J (the nominal values times their uncertainty).
    pub fn true_stiffness(&self) -> f64 {
        self.nominal.sensor_stiffness_n_m * self.simulated.stiffness_scale
    }

    pub fn true_inertia(&self) -> f64 {
        self.nominal.inertia_kg_m2 * self.simulated.inertia_scale
    }

    pub fn validate(&self) -> Result<(), RigError> {
        let (n, s) = (&self.nominal, &self.simulated);
        for (name, v) in [
            ("inertia_kg_m2", n.inertia_kg_m2),
            ("torque_constant_nm_a", n.torque_constant_nm_a),
            ("lead_m", n.lead_m),
            ("sensor_stiffness_n_m", n.sensor_stiffness_n_m),
            ("current_limit_a", n.current_limit_a),
            ("current_bandwidth_hz", n.current_bandwidth_hz),
            ("encoder_counts_per_rev", n.encoder_counts_per_rev),
            ("drift.offset", s.drift.offset),
            ("drift.position_period_m", s.drift.position_period_m),
            (
                "drift.warmup_time_constant_s",
                s.drift.warmup_time_constant_s,
            ),
            ("stiffness_scale", s.stiffness_scale),
            ("inertia_scale", s.inertia_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError(format!("{name} = {v}: must be positive")));
            }
        }
        for (name, v) in [
            ("force_noise_n", s.force_noise_n),
            ("actuator_position_noise_m", s.actuator_position_noise_m),
            ("actuator_speed_noise_m_s", s.actuator_speed_noise_m_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!("{name} = {v}: must be zero or positive")));
            }
        }
        for (name, v) in [
            ("drift.position_amplitude", s.drift.position_amplitude),
            ("drift.warmup_amplitude", s.drift.warmup_amplitude),
            ("initial_force_n", s.initial_force_n),
        ] {
            if !v.is_finite() {
                return Err(RigError(format!("{name} = {v}: must be finite")));
            }
        }
        if n.delay_samples > 4 {
            return Err(RigError(format!(
                "delay_samples = {}: at most 4",
                n.delay_samples
            )));
        }
        n.friction.validate()
    }
}

/// `[rig]` as files have always held it: one flat table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct EllsSection {
    inertia_kg_m2: f64,
    torque_constant_nm_a: f64,
    lead_m: f64,
    sensor_stiffness_n_m: f64,
    current_limit_a: f64,
    current_bandwidth_hz: f64,
    delay_samples: u32,
    force_noise_n: f64,
    encoder_counts_per_rev: f64,
    actuator_position_noise_m: f64,
    actuator_speed_noise_m_s: f64,
    friction: ImprovedLuGre,
    drift: FrictionDrift,
    initial_force_n: f64,
    stiffness_scale: f64,
    inertia_scale: f64,
}

impl Default for EllsSection {
    fn default() -> Self {
        EllsRig::default().into()
    }
}

impl From<EllsSection> for EllsRig {
    fn from(s: EllsSection) -> Self {
        EllsRig {
            nominal: EllsNominal {
                inertia_kg_m2: s.inertia_kg_m2,
                torque_constant_nm_a: s.torque_constant_nm_a,
                lead_m: s.lead_m,
                sensor_stiffness_n_m: s.sensor_stiffness_n_m,
                current_limit_a: s.current_limit_a,
                current_bandwidth_hz: s.current_bandwidth_hz,
                delay_samples: s.delay_samples,
                encoder_counts_per_rev: s.encoder_counts_per_rev,
                friction: s.friction,
            },
            simulated: EllsDeviations {
                force_noise_n: s.force_noise_n,
                actuator_position_noise_m: s.actuator_position_noise_m,
                actuator_speed_noise_m_s: s.actuator_speed_noise_m_s,
                drift: s.drift,
                initial_force_n: s.initial_force_n,
                stiffness_scale: s.stiffness_scale,
                inertia_scale: s.inertia_scale,
            },
        }
    }
}

impl From<EllsRig> for EllsSection {
    fn from(r: EllsRig) -> Self {
        let (n, s) = (r.nominal, r.simulated);
        EllsSection {
            inertia_kg_m2: n.inertia_kg_m2,
            torque_constant_nm_a: n.torque_constant_nm_a,
            lead_m: n.lead_m,
            sensor_stiffness_n_m: n.sensor_stiffness_n_m,
            current_limit_a: n.current_limit_a,
            current_bandwidth_hz: n.current_bandwidth_hz,
            delay_samples: n.delay_samples,
            force_noise_n: s.force_noise_n,
            encoder_counts_per_rev: n.encoder_counts_per_rev,
            actuator_position_noise_m: s.actuator_position_noise_m,
            actuator_speed_noise_m_s: s.actuator_speed_noise_m_s,
            friction: n.friction,
            drift: s.drift,
            initial_force_n: s.initial_force_n,
            stiffness_scale: s.stiffness_scale,
            inertia_scale: s.inertia_scale,
        }
    }
}
