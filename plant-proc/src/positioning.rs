//! The electromechanical positioning system of the LQG friction compensation study (seed 001):
//! a DC motor drives a ball screw through a flexible coupling, the screw moves a carriage.
//!
//! States, in screw-angle coordinates: motor angle φm and speed ωm, screw (load-side) angle φl
//! and speed ωl, motor torque M (a current-controlled servo amplifier with a first-order lag),
//! plus the friction model's internal state. Inputs: the amplifier's input voltage, and the
//! external load force F on the carriage (a disturbance, from the scenario).
//!
//! ```text
//! Jm·ω̇m = M − c(φm − φl) − d(ωm − ωl)
//! Jl·ω̇l = c(φm − φl) + d(ωm − ωl) − Mf − lead·F
//! T·Ṁ   = Ks·sat(u + noise + offset) − M
//! ```
//!
//! Measurements: a DC tachometer on the motor shaft (gain, white noise, commutator ripple) and
//! an incremental encoder on the screw, reported as carriage position `lead·φl` quantised to
//! counts. Every parameter the paper does not give is chosen here and documented in
//! `docs/rigs/positioning.md`, with the figure of the paper it was matched to.

use std::f64::consts::TAU;

use hil_services::Layout;
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::friction::{self, Levels, LuGreParams, LuGreState};
use crate::{Plant, RigError};

/// The loop rate of the rig: the paper's 300 µs sampling period.
pub const RATE_HZ: f64 = 1.0e9 / 300_000.0;

/// Integration step inside a tick; the presliding mode of the friction (≈ 200 Hz) and the
/// coupling (100 Hz) are resolved with two orders of magnitude to spare.
const MAX_SUBSTEP_S: f64 = 10e-6;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PositioningParams {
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
    /// Standard deviation of the amplifier's input noise, per sample [V].
    pub servo_noise_v: f64,
    /// Offset voltage of the analog amplifier [V].
    pub servo_offset_v: f64,
    /// Tachometer gain [V·s/rad].
    pub tacho_gain_v_s_rad: f64,
    /// Standard deviation of the tachometer's noise, per sample [V].
    pub tacho_noise_v: f64,
    /// Commutator ripple as a fraction of the reading.
    pub tacho_ripple: f64,
    /// Ripple periods per motor revolution.
    pub tacho_ripple_per_rev: f64,
    /// Encoder counts per screw revolution (2500 lines, quadrature).
    pub encoder_counts_per_rev: f64,
    /// Load-side friction torque [N·m, rad, rad/s]: LuGre with Stribeck and memory.
    pub friction: LuGreParams,
    /// The simulated rig's deviation from the nominal parameters above, which the
    /// controllers are designed with: Jl·load_inertia_scale, c·stiffness_scale.
    pub load_inertia_scale: f64,
    pub stiffness_scale: f64,
    pub initial_position_m: f64,
}

impl Default for PositioningParams {
    fn default() -> Self {
        PositioningParams {
            motor_inertia_kg_m2: 3.0e-5,
            load_inertia_kg_m2: 2.0e-5,
            coupling_stiffness_nm_rad: 4.7,
            coupling_damping_nm_s_rad: 1.5e-3,
            lead_m_rad: 4.0e-4,
            servo_gain_nm_v: 0.01575,
            servo_limit_v: 10.0,
            torque_lag_s: 2.0e-4,
            servo_noise_v: 2e-3,
            servo_offset_v: 0.0,
            tacho_gain_v_s_rad: 0.0286,
            tacho_noise_v: 5e-3,
            tacho_ripple: 0.01,
            tacho_ripple_per_rev: 14.0,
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
            load_inertia_scale: 1.0,
            stiffness_scale: 1.0,
            initial_position_m: 0.0,
        }
    }
}

/// The linear model the controllers are designed with: nominal parameters, viscous friction
/// only, no noise. `x = [φm, ωm, φl, ωl, M]`, `u` = amplifier voltage, `w` = load-side torque
/// (friction and `lead·F`, positive against positive motion), `y = [tacho_v, position_m]`.
#[derive(Debug, Clone)]
pub struct LinearModel {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub b_disturbance: DMatrix<f64>,
    pub c: DMatrix<f64>,
}

impl PositioningParams {
    pub fn validate(&self) -> Result<(), RigError> {
        let positive = [
            ("motor_inertia_kg_m2", self.motor_inertia_kg_m2),
            ("load_inertia_kg_m2", self.load_inertia_kg_m2),
            ("coupling_stiffness_nm_rad", self.coupling_stiffness_nm_rad),
            ("lead_m_rad", self.lead_m_rad),
            ("servo_gain_nm_v", self.servo_gain_nm_v),
            ("servo_limit_v", self.servo_limit_v),
            ("torque_lag_s", self.torque_lag_s),
            ("tacho_gain_v_s_rad", self.tacho_gain_v_s_rad),
            ("encoder_counts_per_rev", self.encoder_counts_per_rev),
            ("load_inertia_scale", self.load_inertia_scale),
            ("stiffness_scale", self.stiffness_scale),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(RigError(format!("{name} = {v}: must be positive")));
            }
        }
        let non_negative = [
            ("coupling_damping_nm_s_rad", self.coupling_damping_nm_s_rad),
            ("servo_noise_v", self.servo_noise_v),
            ("tacho_noise_v", self.tacho_noise_v),
            ("tacho_ripple", self.tacho_ripple),
            ("tacho_ripple_per_rev", self.tacho_ripple_per_rev),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RigError(format!("{name} = {v}: must be zero or positive")));
            }
        }
        for (name, v) in [
            ("servo_offset_v", self.servo_offset_v),
            ("initial_position_m", self.initial_position_m),
        ] {
            if !v.is_finite() {
                return Err(RigError(format!("{name} = {v}: must be finite")));
            }
        }
        self.friction.validate("friction.").map_err(RigError)
    }

    /// Carriage travel per encoder count [m].
    pub fn encoder_step_m(&self) -> f64 {
        TAU * self.lead_m_rad / self.encoder_counts_per_rev
    }

    /// Maximum motor torque [N·m].
    pub fn max_torque_nm(&self) -> f64 {
        self.servo_gain_nm_v * self.servo_limit_v
    }

    /// The undamped coupling resonance of the nominal rig [Hz].
    pub fn resonance_hz(&self) -> f64 {
        let c = self.coupling_stiffness_nm_rad;
        (c * (1.0 / self.motor_inertia_kg_m2 + 1.0 / self.load_inertia_kg_m2)).sqrt() / TAU
    }

    pub fn linear_model(&self) -> LinearModel {
        let (jm, jl) = (self.motor_inertia_kg_m2, self.load_inertia_kg_m2);
        let (c, d) = (
            self.coupling_stiffness_nm_rad,
            self.coupling_damping_nm_s_rad,
        );
        // The design model's viscous friction: the mean of the two directions.
        let viscous = 0.5 * (self.friction.positive.viscous + self.friction.negative.viscous);
        let t = self.torque_lag_s;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(5, 5, &[
            0.0,      1.0,     0.0,     0.0,                 0.0,
            -c / jm,  -d / jm, c / jm,  d / jm,              1.0 / jm,
            0.0,      0.0,     0.0,     1.0,                 0.0,
            c / jl,   d / jl,  -c / jl, -(d + viscous) / jl, 0.0,
            0.0,      0.0,     0.0,     0.0,                 -1.0 / t,
        ]);
        let b = DMatrix::from_column_slice(5, 1, &[0.0, 0.0, 0.0, 0.0, self.servo_gain_nm_v / t]);
        let b_disturbance = DMatrix::from_column_slice(5, 1, &[0.0, 0.0, 0.0, -1.0 / jl, 0.0]);
        #[rustfmt::skip]
        let c_out = DMatrix::from_row_slice(2, 5, &[
            0.0, self.tacho_gain_v_s_rad, 0.0, 0.0,             0.0,
            0.0, 0.0,                     self.lead_m_rad, 0.0, 0.0,
        ]);
        LinearModel {
            a,
            b,
            b_disturbance,
            c: c_out,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PositioningState {
    pub motor_angle_rad: f64,
    pub motor_speed_rad_s: f64,
    pub load_angle_rad: f64,
    pub load_speed_rad_s: f64,
    pub torque_nm: f64,
    pub friction: LuGreState,
    /// Friction torque over the last sub-step [N·m].
    pub friction_nm: f64,
}

pub struct PositioningPlant {
    params: PositioningParams,
    state: PositioningState,
    dt_s: f64,
    substeps: usize,
    load_force_index: Option<usize>,
    rng: ChaCha8Rng,
    /// Noise of the next measurement and of the next tick's amplifier input, drawn in
    /// `advance` so that `measure` stays a pure function of the state.
    tacho_noise_v: f64,
    servo_noise_v: f64,
}

impl PositioningPlant {
    pub fn new(params: PositioningParams, dt_s: f64, seed: u64) -> Result<Self, RigError> {
        params.validate()?;
        let substeps = (dt_s / MAX_SUBSTEP_S).ceil().max(1.0) as usize;
        let mut plant = PositioningPlant {
            state: PositioningState {
                load_angle_rad: params.initial_position_m / params.lead_m_rad,
                motor_angle_rad: params.initial_position_m / params.lead_m_rad,
                ..Default::default()
            },
            params,
            dt_s,
            substeps,
            load_force_index: None,
            rng: ChaCha8Rng::seed_from_u64(seed),
            tacho_noise_v: 0.0,
            servo_noise_v: 0.0,
        };
        plant.draw_noise();
        Ok(plant)
    }

    pub fn state(&self) -> PositioningState {
        self.state
    }

    fn draw_noise(&mut self) {
        let p = &self.params;
        let mut normal = |sd: f64| {
            if sd > 0.0 {
                Normal::new(0.0, sd).map_or(0.0, |n| n.sample(&mut self.rng))
            } else {
                0.0
            }
        };
        self.tacho_noise_v = normal(p.tacho_noise_v);
        self.servo_noise_v = normal(p.servo_noise_v);
    }

    /// Integrates over one tick with the amplifier input `u_v` and load force `force_n` held.
    fn integrate(&mut self, u_v: f64, force_n: f64) {
        let p = &self.params;
        let jm = p.motor_inertia_kg_m2;
        let jl = p.load_inertia_kg_m2 * p.load_inertia_scale;
        let c = p.coupling_stiffness_nm_rad * p.stiffness_scale;
        let d = p.coupling_damping_nm_s_rad;
        let limit = p.servo_limit_v;
        let torque_target =
            p.servo_gain_nm_v * (u_v + self.servo_noise_v + p.servo_offset_v).clamp(-limit, limit);
        let load_torque = p.lead_m_rad * force_n;
        let h = self.dt_s / self.substeps as f64;
        let lag = -(-h / p.torque_lag_s).exp_m1();
        let x = &mut self.state;
        for _ in 0..self.substeps {
            let twist = c * (x.motor_angle_rad - x.load_angle_rad)
                + d * (x.motor_speed_rad_s - x.load_speed_rad_s);
            let v = x.load_speed_rad_s;
            let levels = p.friction.levels(v);
            x.friction_nm = friction::step(&p.friction, levels, &mut x.friction, v, h);
            // Semi-implicit Euler: velocities first, positions with the new velocities.
            x.motor_speed_rad_s += h * (x.torque_nm - twist) / jm;
            x.load_speed_rad_s += h * (twist - x.friction_nm - load_torque) / jl;
            x.motor_angle_rad += h * x.motor_speed_rad_s;
            x.load_angle_rad += h * x.load_speed_rad_s;
            x.torque_nm += (torque_target - x.torque_nm) * lag;
        }
    }
}

impl Plant for PositioningPlant {
    fn sensor_layout(&self) -> Layout {
        // The last two are the simulation's truth, for plots and analysis; controllers must
        // not bind them (a real rig has no such sensor).
        Layout::new([
            "position_m",
            "tacho_v",
            "true_position_m",
            "true_friction_nm",
        ])
    }

    fn inputs(&self) -> usize {
        1
    }

    fn bind_disturbances(&mut self, reference: &Layout) -> Vec<&'static str> {
        self.load_force_index = reference.position("load_force_n");
        self.load_force_index
            .map(|_| vec!["load_force_n"])
            .unwrap_or_default()
    }

    fn tracked_signal(&self) -> &'static str {
        "position_m"
    }

    fn measure(&self, _tick: u64, out: &mut [f64]) {
        let p = &self.params;
        let x = &self.state;
        let step = p.encoder_step_m();
        let position = p.lead_m_rad * x.load_angle_rad;
        out[0] = (position / step).round() * step;
        let ripple = 1.0 + p.tacho_ripple * (p.tacho_ripple_per_rev * x.motor_angle_rad).sin();
        out[1] = p.tacho_gain_v_s_rad * x.motor_speed_rad_s * ripple + self.tacho_noise_v;
        out[2] = position;
        out[3] = x.friction_nm;
    }

    fn advance(&mut self, command: &[f64], reference: &[f64]) {
        let force = self.load_force_index.map_or(0.0, |i| reference[i]);
        self.integrate(command[0], force);
        self.draw_noise();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> PositioningParams {
        PositioningParams {
            servo_noise_v: 0.0,
            tacho_noise_v: 0.0,
            tacho_ripple: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn defaults_match_the_papers_figures() {
        let p = PositioningParams::default();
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
    }

    #[test]
    fn stands_still_below_break_away_and_moves_above() {
        let p = quiet();
        let dt = 300e-6;
        let below = 0.8 * p.friction.positive.coulomb / p.servo_gain_nm_v;
        let mut plant = PositioningPlant::new(p.clone(), dt, 1).unwrap();
        // Ramped, so that the lightly damped coupling does not overshoot past break-away.
        for k in 0..2000 {
            plant.advance(&[below * (k as f64 / 1000.0).min(1.0)], &[]);
        }
        // Presliding only: about a micrometre (LuGre's creep, −(g/σ0)·ln(1 − F/g) of screw
        // angle, is 0.6 µm of carriage here).
        let moved = plant.state().load_angle_rad * p.lead_m_rad;
        assert!(moved.abs() < 1e-6, "{moved}");
        assert!(plant.state().load_speed_rad_s.abs() < 1e-3);
        let above = 1.5 * p.friction.positive.stribeck_peak / p.servo_gain_nm_v;
        for _ in 0..2000 {
            plant.advance(&[above], &[]);
        }
        assert!(plant.state().load_speed_rad_s > 1.0);
    }

    #[test]
    fn the_linear_model_agrees_with_the_simulation_without_friction_levels() {
        // With Coulomb levels near zero and no presliding, the simulation is the linear model.
        let mut p = quiet();
        p.friction.positive.coulomb = 1e-12;
        p.friction.positive.stribeck_peak = 1e-12;
        p.friction.negative = p.friction.positive;
        p.friction.sigma1 = 0.0;
        let dt = 300e-6;
        let model = p.linear_model();
        let sys = hil_control_free_c2d(&model.a, &model.b, dt);
        let mut plant = PositioningPlant::new(p, dt, 1).unwrap();
        let mut x = nalgebra::DVector::zeros(5);
        for k in 0..400 {
            let u = if k < 200 { 3.0 } else { -2.0 };
            plant.advance(&[u], &[]);
            x = &sys.0 * &x + &sys.1 * u;
        }
        let s = plant.state();
        let rel = (s.load_speed_rad_s - x[3]).abs() / x[3].abs().max(1.0);
        assert!(rel < 2e-3, "{} vs {}", s.load_speed_rad_s, x[3]);
        let rel = (s.load_angle_rad - x[2]).abs() / x[2].abs().max(1e-3);
        assert!(rel < 2e-3, "{} vs {}", s.load_angle_rad, x[2]);
    }

    /// ZOH discretisation by the matrix exponential (the control crate does the same; the
    /// plant crate does not depend on it).
    fn hil_control_free_c2d(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        dt: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = a.nrows();
        let mut big = DMatrix::zeros(n + 1, n + 1);
        big.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
        big.view_mut((0, n), (n, 1)).copy_from(&(b * dt));
        let e = big.exp();
        (
            e.view((0, 0), (n, n)).into_owned(),
            e.view((0, n), (n, 1)).into_owned(),
        )
    }

    #[test]
    fn the_encoder_counts_quarter_micrometres() {
        let p = PositioningParams::default();
        let step = p.encoder_step_m();
        assert!((step - 0.2513e-6).abs() < 1e-10, "{step}");
        let mut plant = PositioningPlant::new(p, 300e-6, 1).unwrap();
        plant.state.load_angle_rad = 1.3 * step / plant.params.lead_m_rad;
        let mut y = [0.0; 4];
        plant.measure(0, &mut y);
        assert!((y[0] - step).abs() < 1e-15);
    }

    #[test]
    fn the_same_seed_gives_the_same_noise() {
        let run = |seed| {
            let mut plant =
                PositioningPlant::new(PositioningParams::default(), 300e-6, seed).unwrap();
            let mut y = [0.0; 4];
            for _ in 0..10 {
                plant.advance(&[1.0], &[]);
            }
            plant.measure(10, &mut y);
            y
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3)[1], run(4)[1]);
    }
}
