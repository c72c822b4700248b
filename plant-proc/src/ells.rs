//! The electric linear load simulator (ELLS) of the OBAC study (seed 000): a servo motor and
//! ball screw push, through a force sensor of stiffness kp, against an actuator under test that
//! moves on its own. Eq. (6) of the paper, with the rig's imperfections that the paper's errors
//! come from:
//!
//! ```text
//! F_L = kp·(θ/ks − x_p)                      force sensor, ks = 2π/ls
//! J·ω̇ = kt·i − ζ(t, x)·Tf(ω, F_L, z) − F_L/ks
//! τ_i·di/dt = sat(u[k−1]) − i                current loop (~500 Hz), one sample of delay
//! ```
//!
//! `Tf` is the improved LuGre model of eqs. (7)-(9): Coulomb and static torques linear in
//! |F_L|, per direction (Table 1). `ζ(t, x)` is how far the rig's friction is from that model:
//! a constant offset, a ripple with the nut's position and a rise with operating time (warm-up).
//! Measurements: the force sensor with white noise (an analog channel), the motor encoder
//! (angle quantised; speed as the drive reports it, the difference of counts per sample), the
//! tested actuator's position and speed with noise. Every value the paper does not give is
//! chosen and documented in `docs/rigs/ells.md`.

use std::f64::consts::TAU;

use hil_services::Layout;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::friction::{self, Levels, LuGreState};
use crate::{Plant, RigError};

/// The loop rate of the rig. The paper gives none; with §5.2's k2 = 750 1/s the speed loop
/// needs the sample, the drive's current loop and the speed measurement to cost less than
/// about 1 ms together, which a 1 kHz loop with one sample of delay does not leave (13° of
/// phase margin; it chatters at the current limit). 5 kHz leaves 59°.
pub const RATE_HZ: f64 = 5000.0;

const MAX_SUBSTEP_S: f64 = 20e-6;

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
    fn lugre(&self) -> friction::LuGreParams {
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EllsParams {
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
    /// Standard deviation of the force sensor's noise, per sample [N].
    pub force_noise_n: f64,
    /// Motor encoder counts per revolution.
    pub encoder_counts_per_rev: f64,
    /// Noise of the tested actuator's position and speed sensors [m, m/s].
    pub actuator_position_noise_m: f64,
    pub actuator_speed_noise_m_s: f64,
    /// The identified friction model (Table 1) ...
    pub friction: ImprovedLuGre,
    /// ... and how the rig's real friction departs from it.
    pub drift: FrictionDrift,
    /// The force the loop starts at (the command's centre) [N].
    pub initial_force_n: f64,
    /// d0 of eq. (6), the parameter uncertainty: the rig's kp and J are these multiples of the
    /// values above, which the controllers are designed with.
    pub stiffness_scale: f64,
    pub inertia_scale: f64,
}

impl Default for EllsParams {
    fn default() -> Self {
        EllsParams {
            inertia_kg_m2: 2.6e-3,
            torque_constant_nm_a: 1.65,
            lead_m: 2.54e-3,
            sensor_stiffness_n_m: 1.0e6,
            current_limit_a: 10.0,
            current_bandwidth_hz: 500.0,
            delay_samples: 1,
            force_noise_n: 8.0,
            encoder_counts_per_rev: 131_072.0,
            actuator_position_noise_m: 1e-6,
            actuator_speed_noise_m_s: 2e-5,
            friction: ImprovedLuGre::table1(),
            drift: FrictionDrift::default(),
            initial_force_n: -600.0,
            stiffness_scale: 1.0,
            inertia_scale: 1.0,
        }
    }
}

impl EllsParams {
    /// ks = 2π/ls [rad/m].
    pub fn ks(&self) -> f64 {
        TAU / self.lead_m
    }

    /// The rig's own kp and J (the nominal values times their uncertainty).
    fn true_stiffness(&self) -> f64 {
        self.sensor_stiffness_n_m * self.stiffness_scale
    }

    fn true_inertia(&self) -> f64 {
        self.inertia_kg_m2 * self.inertia_scale
    }

    pub fn validate(&self) -> Result<(), RigError> {
        for (name, v) in [
            ("inertia_kg_m2", self.inertia_kg_m2),
            ("torque_constant_nm_a", self.torque_constant_nm_a),
            ("lead_m", self.lead_m),
            ("sensor_stiffness_n_m", self.sensor_stiffness_n_m),
            ("current_limit_a", self.current_limit_a),
            ("current_bandwidth_hz", self.current_bandwidth_hz),
            ("encoder_counts_per_rev", self.encoder_counts_per_rev),
            ("drift.offset", self.drift.offset),
            ("drift.position_period_m", self.drift.position_period_m),
            (
                "drift.warmup_time_constant_s",
                self.drift.warmup_time_constant_s,
            ),
            ("stiffness_scale", self.stiffness_scale),
            ("inertia_scale", self.inertia_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError(format!("{name} = {v}: must be positive")));
            }
        }
        for (name, v) in [
            ("force_noise_n", self.force_noise_n),
            ("actuator_position_noise_m", self.actuator_position_noise_m),
            ("actuator_speed_noise_m_s", self.actuator_speed_noise_m_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!("{name} = {v}: must be zero or positive")));
            }
        }
        for (name, v) in [
            ("drift.position_amplitude", self.drift.position_amplitude),
            ("drift.warmup_amplitude", self.drift.warmup_amplitude),
            ("initial_force_n", self.initial_force_n),
        ] {
            if !v.is_finite() {
                return Err(RigError(format!("{name} = {v}: must be finite")));
            }
        }
        if self.delay_samples > 4 {
            return Err(RigError(format!(
                "delay_samples = {}: at most 4",
                self.delay_samples
            )));
        }
        self.friction.validate()
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EllsState {
    pub motor_angle_rad: f64,
    pub motor_speed_rad_s: f64,
    pub current_a: f64,
    pub friction: LuGreState,
    pub friction_nm: f64,
    pub friction_scale: f64,
    pub actuator_position_m: f64,
    pub time_s: f64,
}

pub struct EllsPlant {
    params: EllsParams,
    state: EllsState,
    dt_s: f64,
    substeps: usize,
    /// Commands waiting out the delay, oldest first.
    pending: [f64; 4],
    actuator_index: Option<(usize, usize)>,
    rng: ChaCha8Rng,
    /// Encoder reading at the previous tick, for the drive's speed.
    previous_counts: f64,
    /// The tested actuator's speed over the last tick, which its sensor reports (0 before the
    /// first tick: the sensor has no reading yet).
    actuator_speed: f64,
    noise: [f64; 3],
}

impl EllsPlant {
    pub fn new(params: EllsParams, dt_s: f64, seed: u64) -> Result<Self, RigError> {
        params.validate()?;
        let ks = params.ks();
        let angle = ks * params.initial_force_n / params.true_stiffness();
        let mut plant = EllsPlant {
            state: EllsState {
                motor_angle_rad: angle,
                friction_scale: params.drift.scale(0.0, angle / ks),
                ..Default::default()
            },
            substeps: (dt_s / MAX_SUBSTEP_S).ceil().max(1.0) as usize,
            dt_s,
            pending: [0.0; 4],
            actuator_index: None,
            rng: ChaCha8Rng::seed_from_u64(seed),
            previous_counts: 0.0,
            actuator_speed: 0.0,
            noise: [0.0; 3],
            params,
        };
        plant.previous_counts = plant.counts();
        plant.draw_noise();
        Ok(plant)
    }

    pub fn state(&self) -> EllsState {
        self.state
    }

    pub fn force_n(&self) -> f64 {
        let p = &self.params;
        p.true_stiffness() * (self.state.motor_angle_rad / p.ks() - self.state.actuator_position_m)
    }

    fn counts(&self) -> f64 {
        (self.state.motor_angle_rad / TAU * self.params.encoder_counts_per_rev).round()
    }

    fn draw_noise(&mut self) {
        let p = &self.params;
        let sds = [
            p.force_noise_n,
            p.actuator_position_noise_m,
            p.actuator_speed_noise_m_s,
        ];
        for (n, sd) in self.noise.iter_mut().zip(sds) {
            *n = if sd > 0.0 {
                Normal::new(0.0, sd).map_or(0.0, |d| d.sample(&mut self.rng))
            } else {
                0.0
            };
        }
    }

    fn integrate(&mut self, current_a: f64, actuator_position_m: f64, actuator_speed_m_s: f64) {
        let p = &self.params;
        let (ks, kp, j, kt) = (
            p.ks(),
            p.true_stiffness(),
            p.true_inertia(),
            p.torque_constant_nm_a,
        );
        let lugre = p.friction.lugre();
        let h = self.dt_s / self.substeps as f64;
        let lag = -(-h * TAU * p.current_bandwidth_hz).exp_m1();
        let target = current_a.clamp(-p.current_limit_a, p.current_limit_a);
        let x = &mut self.state;
        for n in 0..self.substeps {
            let tau = n as f64 * h;
            x.actuator_position_m = actuator_position_m + actuator_speed_m_s * tau;
            let force = kp * (x.motor_angle_rad / ks - x.actuator_position_m);
            let speed = x.motor_speed_rad_s;
            let levels = p.friction.direction(speed).at(force);
            x.friction_scale = p.drift.scale(x.time_s + tau, x.motor_angle_rad / ks);
            x.friction_nm =
                x.friction_scale * friction::step(&lugre, levels, &mut x.friction, speed, h);
            x.motor_speed_rad_s += h * (kt * x.current_a - x.friction_nm - force / ks) / j;
            x.motor_angle_rad += h * x.motor_speed_rad_s;
            x.current_a += (target - x.current_a) * lag;
        }
        x.actuator_position_m = actuator_position_m + actuator_speed_m_s * self.dt_s;
        x.time_s += self.dt_s;
    }
}

impl Plant for EllsPlant {
    fn sensor_layout(&self) -> Layout {
        Layout::new([
            "force_n",
            "motor_speed_rad_s",
            "motor_angle_rad",
            "actuator_position_m",
            "actuator_velocity_m_s",
            "true_force_n",
            "true_friction_nm",
            "true_friction_scale",
        ])
    }

    fn inputs(&self) -> usize {
        1
    }

    fn bind_disturbances(&mut self, reference: &Layout) -> Vec<&'static str> {
        // The load simulator's scenario is the tested actuator's motion and the force command;
        // the motion is what the rig itself is pushed by.
        self.actuator_index = reference
            .position("actuator_position_m")
            .zip(reference.position("actuator_velocity_m_s"));
        if self.actuator_index.is_some() {
            vec!["actuator_position_m", "actuator_velocity_m_s"]
        } else {
            Vec::new()
        }
    }

    fn tracked_signal(&self) -> &'static str {
        "force_n"
    }

    fn measure(&self, _tick: u64, out: &mut [f64]) {
        let counts = self.counts();
        let x = &self.state;
        let force = self.force_n();
        let rad_per_count = TAU / self.params.encoder_counts_per_rev;
        out[0] = force + self.noise[0];
        out[1] = (counts - self.previous_counts) * rad_per_count / self.dt_s;
        out[2] = counts * rad_per_count;
        out[3] = x.actuator_position_m + self.noise[1];
        out[4] = self.actuator_speed + self.noise[2];
        out[5] = force;
        out[6] = x.friction_nm;
        out[7] = x.friction_scale;
    }

    fn advance(&mut self, command: &[f64], reference: &[f64]) {
        let (position, speed) = self
            .actuator_index
            .map_or((self.state.actuator_position_m, 0.0), |(p, v)| {
                (reference[p], reference[v])
            });
        let delay = self.params.delay_samples as usize;
        let applied = if delay == 0 {
            command[0]
        } else {
            let oldest = self.pending[0];
            self.pending.copy_within(1..delay, 0);
            self.pending[delay - 1] = command[0];
            oldest
        };
        self.previous_counts = self.counts();
        self.integrate(applied, position, speed);
        self.actuator_speed = speed;
        self.draw_noise();
    }
}

/// The friction identification experiments of §3, run on the rig's own friction model.
pub mod bench {
    use super::*;

    /// The sensors of the bench: current (the drive's measurement) and force.
    #[derive(Debug, Clone, Copy)]
    pub struct BenchNoise {
        pub current_sd_a: f64,
        pub force_sd_n: f64,
    }

    /// One constant-speed run: the bench holds the motor at `speed` while the tested actuator
    /// keeps the load at `load_n`; after `settle_s` the friction torque is measured as
    /// `kt·i − F_L/ks` (no acceleration), averaged over `average_s` at `rate_hz`.
    #[allow(clippy::too_many_arguments)]
    pub fn constant_speed(
        rig: &EllsParams,
        speed: f64,
        load_n: f64,
        settle_s: f64,
        average_s: f64,
        rate_hz: f64,
        noise: BenchNoise,
        rng: &mut ChaCha8Rng,
    ) -> f64 {
        let model = &rig.friction;
        let lugre = model.lugre();
        let levels = model.direction(speed).at(load_n);
        let mut x = LuGreState::default();
        let h = 1.0 / rate_hz;
        let substeps = 20;
        let step = |x: &mut LuGreState| {
            let mut f = 0.0;
            for _ in 0..substeps {
                f = friction::step(&lugre, levels, x, speed, h / substeps as f64);
            }
            f
        };
        for _ in 0..(settle_s * rate_hz) as usize {
            step(&mut x);
        }
        let current = Normal::new(0.0, noise.current_sd_a.max(1e-300)).ok();
        let force = Normal::new(0.0, noise.force_sd_n.max(1e-300)).ok();
        let n = (average_s * rate_hz).max(1.0) as usize;
        let mut sum = 0.0;
        for _ in 0..n {
            let friction = step(&mut x);
            let ni = current.map_or(0.0, |d| d.sample(rng));
            let nf = force.map_or(0.0, |d| d.sample(rng));
            // kt·i = Tf + F/ks exactly; the sensors add their noise.
            sum += friction + rig.torque_constant_nm_a * ni - nf / rig.ks();
        }
        sum / n as f64
    }

    /// The pre-slip test: no load, the motor torque ramps up slowly at `rate_nm_s`; returns
    /// (time, torque, encoder angle) at `sample_hz`.
    pub fn preslip(
        rig: &EllsParams,
        friction: &ImprovedLuGre,
        rate_nm_s: f64,
        duration_s: f64,
        sample_hz: f64,
    ) -> Vec<(f64, f64, f64)> {
        let lugre = friction.lugre();
        let h = 50e-6;
        let per_sample = (1.0 / sample_hz / h).round().max(1.0) as usize;
        let rad_per_count = TAU / rig.encoder_counts_per_rev;
        let (mut angle, mut speed) = (0.0_f64, 0.0_f64);
        let mut z = LuGreState::default();
        let mut out = Vec::new();
        let steps = (duration_s / h) as usize;
        for k in 0..=steps {
            let t = k as f64 * h;
            if k % per_sample == 0 {
                out.push((
                    t,
                    rate_nm_s * t,
                    (angle / rad_per_count).round() * rad_per_count,
                ));
            }
            let levels = friction.direction(speed).at(0.0);
            let f = friction::step(&lugre, levels, &mut z, speed, h);
            speed += h * (rate_nm_s * t - f) / rig.true_inertia();
            angle += h * speed;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_sliding_friction_is_the_load_dependent_stribeck_curve_plus_viscous() {
        let model = ImprovedLuGre::table1();
        let lugre = model.lugre();
        for (speed, load) in [
            (2.0, -600.0),
            (0.3, -1100.0),
            (-0.5, -100.0),
            (-5.0, -900.0),
        ] {
            let levels = model.direction(speed).at(load);
            let mut x = LuGreState::default();
            let mut f = 0.0;
            for _ in 0..200_000 {
                f = friction::step(&lugre, levels, &mut x, speed, 1e-5);
            }
            let d = model.direction(speed);
            let expected = model.g(speed, load) * f64::signum(speed) + d.sigma2 * speed;
            assert!(
                (f - expected).abs() < 1e-9,
                "ω {speed}, F {load}: {f} vs {expected}"
            );
        }
        // Coulomb and static torques grow linearly with the load (eq. 8).
        let d = model.positive;
        let (t0, t1) = (d.at(0.0), d.at(1000.0));
        assert!((t1.coulomb - t0.coulomb - 1000.0 * d.a_c).abs() < 1e-12);
        assert!((t1.stribeck_peak - t0.stribeck_peak - 1000.0 * d.a_s).abs() < 1e-12);
    }

    #[test]
    fn starts_at_the_commands_centre_and_the_force_follows_the_sensor_spring() {
        let p = EllsParams {
            force_noise_n: 0.0,
            ..EllsParams::default()
        };
        let mut plant = EllsPlant::new(p.clone(), 1.0 / RATE_HZ, 1).unwrap();
        let mut y = [0.0; 8];
        plant.measure(0, &mut y);
        assert!((y[0] - p.initial_force_n).abs() < 1e-9, "{}", y[0]);
        // Holding the current that balances the load: the force stays (friction holds it).
        let hold = p.initial_force_n / (p.ks() * p.torque_constant_nm_a);
        for _ in 0..5000 {
            plant.advance(&[hold], &[]);
        }
        plant.measure(1, &mut y);
        assert!((y[5] - p.initial_force_n).abs() < 5.0, "{}", y[5]);
        // Pushing harder than friction allows moves the nut and changes the force.
        for _ in 0..2000 {
            plant.advance(&[hold - 2.0], &[]);
        }
        plant.measure(2, &mut y);
        assert!(y[5] < p.initial_force_n - 50.0, "{}", y[5]);
    }

    #[test]
    fn parameter_uncertainty_changes_the_rig_not_the_nominal_model() {
        let nominal = EllsParams {
            force_noise_n: 0.0,
            ..EllsParams::default()
        };
        let stiffer = EllsParams {
            stiffness_scale: 1.2,
            ..nominal.clone()
        };
        let run = |p: &EllsParams| {
            let mut plant = EllsPlant::new(p.clone(), 1.0 / RATE_HZ, 1).unwrap();
            let mut y = [0.0; 8];
            plant.measure(0, &mut y);
            let start = y[5];
            for _ in 0..500 {
                plant.advance(&[-3.0], &[]);
            }
            plant.measure(1, &mut y);
            (start, y[5] - start, plant.state().motor_angle_rad)
        };
        let (f0, df0, a0) = run(&nominal);
        let (f1, df1, a1) = run(&stiffer);
        assert!((f0 - f1).abs() < 1e-9, "both start at the command's centre");
        // The same motion changes the force 1.2× as much through the stiffer spring.
        let per_angle = |df: f64, a: f64, p: &EllsParams| {
            df / (a - p.ks() * p.initial_force_n / (p.sensor_stiffness_n_m * p.stiffness_scale))
        };
        let ratio = per_angle(df1, a1, &stiffer) / per_angle(df0, a0, &nominal);
        assert!((ratio - 1.2).abs() < 1e-6, "{ratio}");
    }

    #[test]
    fn the_friction_drift_is_what_its_parameters_say() {
        let d = FrictionDrift::default();
        assert!((d.scale(0.0, 0.0) - d.offset).abs() < 1e-12);
        let late = d.scale(1e6, 0.0);
        assert!((late - d.offset * (1.0 + d.warmup_amplitude)).abs() < 1e-9);
        let quarter = d.scale(0.0, d.position_period_m / 4.0);
        assert!((quarter - d.offset * (1.0 + d.position_amplitude)).abs() < 1e-12);
    }
}
