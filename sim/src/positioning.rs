//! The simulated positioning system of the LQG friction compensation study (seed 001), its
//! parameters `hil_rig::positioning`'s: motor, flexible coupling, ball screw, carriage.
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

use hil_contract::Layout;
use hil_rig::RigError;
use hil_rig::positioning::PositioningRig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::Plant;
use crate::friction::{self, LuGreState};

/// Integration step inside a tick; the presliding mode of the friction (≈ 200 Hz) and the
/// coupling (100 Hz) are resolved with two orders of magnitude to spare.
const MAX_SUBSTEP_S: f64 = 10e-6;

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
    rig: PositioningRig,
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
    pub fn new(rig: PositioningRig, dt_s: f64, seed: u64) -> Result<Self, RigError> {
        rig.validate()?;
        let substeps = (dt_s / MAX_SUBSTEP_S).ceil().max(1.0) as usize;
        let start = rig.simulated.initial_position_m / rig.nominal.lead_m_rad;
        let mut plant = PositioningPlant {
            state: PositioningState {
                load_angle_rad: start,
                motor_angle_rad: start,
                ..Default::default()
            },
            rig,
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

    /// Binds the load force of `hil_rig::positioning::DISTURBANCES` if the scenario has it.
    pub fn bound(mut self, reference: &Layout) -> Self {
        self.load_force_index = reference.position("load_force_n");
        self
    }

    pub fn state(&self) -> PositioningState {
        self.state
    }

    fn draw_noise(&mut self) {
        let p = &self.rig.simulated;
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
        let (p, dev) = (&self.rig.nominal, &self.rig.simulated);
        let jm = p.motor_inertia_kg_m2;
        let jl = p.load_inertia_kg_m2 * dev.load_inertia_scale;
        let c = p.coupling_stiffness_nm_rad * dev.stiffness_scale;
        let d = p.coupling_damping_nm_s_rad;
        let limit = p.servo_limit_v;
        let torque_target = p.servo_gain_nm_v
            * (u_v + self.servo_noise_v + dev.servo_offset_v).clamp(-limit, limit);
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
    fn measure(&self, _tick: u64, out: &mut [f64]) {
        let (p, dev) = (&self.rig.nominal, &self.rig.simulated);
        let x = &self.state;
        let step = p.encoder_step_m();
        let position = p.lead_m_rad * x.load_angle_rad;
        out[0] = (position / step).round() * step;
        let ripple = 1.0 + dev.tacho_ripple * (dev.tacho_ripple_per_rev * x.motor_angle_rad).sin();
        out[1] = p.tacho_gain_v_s_rad * x.motor_speed_rad_s * ripple + self.tacho_noise_v;
    }

    fn truth(&self, out: &mut [f64]) {
        out[0] = self.rig.nominal.lead_m_rad * self.state.load_angle_rad;
        out[1] = self.state.friction_nm;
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
    use hil_rig::positioning::PositioningDeviations;

    fn quiet() -> PositioningRig {
        PositioningRig {
            simulated: PositioningDeviations {
                servo_noise_v: 0.0,
                tacho_noise_v: 0.0,
                tacho_ripple: 0.0,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    #[test]
    fn stands_still_below_break_away_and_moves_above() {
        let rig = quiet();
        let p = rig.nominal.clone();
        let dt = 300e-6;
        let below = 0.8 * p.friction.positive.coulomb / p.servo_gain_nm_v;
        let mut plant = PositioningPlant::new(rig, dt, 1).unwrap();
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
        let mut rig = quiet();
        let f = &mut rig.nominal.friction;
        f.positive.coulomb = 1e-12;
        f.positive.stribeck_peak = 1e-12;
        f.negative = f.positive;
        f.sigma1 = 0.0;
        let dt = 300e-6;
        let sys = hil_control::c2d(&rig.nominal.linear_model(), dt).unwrap();
        let mut plant = PositioningPlant::new(rig, dt, 1).unwrap();
        let mut x = nalgebra::DVector::zeros(5);
        for k in 0..400 {
            let u = if k < 200 { 3.0 } else { -2.0 };
            plant.advance(&[u], &[]);
            x = &sys.a * &x + sys.b.column(0) * u;
        }
        let s = plant.state();
        let rel = (s.load_speed_rad_s - x[3]).abs() / x[3].abs().max(1.0);
        assert!(rel < 2e-3, "{} vs {}", s.load_speed_rad_s, x[3]);
        let rel = (s.load_angle_rad - x[2]).abs() / x[2].abs().max(1e-3);
        assert!(rel < 2e-3, "{} vs {}", s.load_angle_rad, x[2]);
    }

    #[test]
    fn the_encoder_counts_quarter_micrometres() {
        let rig = PositioningRig::default();
        let step = rig.nominal.encoder_step_m();
        let lead = rig.nominal.lead_m_rad;
        let mut plant = PositioningPlant::new(rig, 300e-6, 1).unwrap();
        plant.state.load_angle_rad = 1.3 * step / lead;
        let mut y = [0.0; 2];
        plant.measure(0, &mut y);
        assert!((y[0] - step).abs() < 1e-15);
    }

    #[test]
    fn the_same_seed_gives_the_same_noise() {
        let run = |seed| {
            let mut plant = PositioningPlant::new(PositioningRig::default(), 300e-6, seed).unwrap();
            let mut y = [0.0; 2];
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
