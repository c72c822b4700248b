//! The simulated electric linear load simulator (ELLS) of the OBAC study (seed 000), its
//! parameters `hil_rig::ells`'s: a servo motor and ball screw push, through a force sensor of
//! stiffness kp, against an actuator under test that moves on its own. Eq. (6) of the paper,
//! with the rig's imperfections that the paper's errors come from:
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

use hil_contract::Layout;
use hil_rig::RigError;
use hil_rig::ells::{EllsRig, ImprovedLuGre};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::Plant;
use crate::friction::{self, LuGreState};

const MAX_SUBSTEP_S: f64 = 20e-6;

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
    rig: EllsRig,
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
    pub fn new(rig: EllsRig, dt_s: f64, seed: u64) -> Result<Self, RigError> {
        rig.validate()?;
        let ks = rig.nominal.ks();
        let angle = ks * rig.simulated.initial_force_n / rig.true_stiffness();
        let mut plant = EllsPlant {
            state: EllsState {
                motor_angle_rad: angle,
                friction_scale: rig.simulated.drift.scale(0.0, angle / ks),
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
            rig,
        };
        plant.previous_counts = plant.counts();
        plant.draw_noise();
        Ok(plant)
    }

    /// Binds the tested actuator's motion of `hil_rig::ells::DISTURBANCES` if the scenario
    /// has both signals.
    pub fn bound(mut self, reference: &Layout) -> Self {
        // The load simulator's scenario is the tested actuator's motion and the force command;
        // the motion is what the rig itself is pushed by.
        self.actuator_index = reference
            .position("actuator_position_m")
            .zip(reference.position("actuator_velocity_m_s"));
        self
    }

    pub fn state(&self) -> EllsState {
        self.state
    }

    pub fn force_n(&self) -> f64 {
        let r = &self.rig;
        r.true_stiffness()
            * (self.state.motor_angle_rad / r.nominal.ks() - self.state.actuator_position_m)
    }

    fn counts(&self) -> f64 {
        (self.state.motor_angle_rad / TAU * self.rig.nominal.encoder_counts_per_rev).round()
    }

    fn draw_noise(&mut self) {
        let p = &self.rig.simulated;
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
        let (p, dev) = (&self.rig.nominal, &self.rig.simulated);
        let (ks, kp, j, kt) = (
            p.ks(),
            self.rig.true_stiffness(),
            self.rig.true_inertia(),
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
            x.friction_scale = dev.drift.scale(x.time_s + tau, x.motor_angle_rad / ks);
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
    fn measure(&self, _tick: u64, out: &mut [f64]) {
        let counts = self.counts();
        let x = &self.state;
        let force = self.force_n();
        let rad_per_count = TAU / self.rig.nominal.encoder_counts_per_rev;
        out[0] = force + self.noise[0];
        out[1] = (counts - self.previous_counts) * rad_per_count / self.dt_s;
        out[2] = counts * rad_per_count;
        out[3] = x.actuator_position_m + self.noise[1];
        out[4] = self.actuator_speed + self.noise[2];
    }

    fn truth(&self, out: &mut [f64]) {
        out[0] = self.force_n();
        out[1] = self.state.friction_nm;
        out[2] = self.state.friction_scale;
    }

    fn advance(&mut self, command: &[f64], reference: &[f64]) {
        let (position, speed) = self
            .actuator_index
            .map_or((self.state.actuator_position_m, 0.0), |(p, v)| {
                (reference[p], reference[v])
            });
        let delay = self.rig.nominal.delay_samples as usize;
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
        rig: &EllsRig,
        speed: f64,
        load_n: f64,
        settle_s: f64,
        average_s: f64,
        rate_hz: f64,
        noise: BenchNoise,
        rng: &mut ChaCha8Rng,
    ) -> f64 {
        let model = &rig.nominal.friction;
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
            sum += friction + rig.nominal.torque_constant_nm_a * ni - nf / rig.nominal.ks();
        }
        sum / n as f64
    }

    /// The pre-slip test: no load, the motor torque ramps up slowly at `rate_nm_s`; returns
    /// (time, torque, encoder angle) at `sample_hz`.
    pub fn preslip(
        rig: &EllsRig,
        friction: &ImprovedLuGre,
        rate_nm_s: f64,
        duration_s: f64,
        sample_hz: f64,
    ) -> Vec<(f64, f64, f64)> {
        let lugre = friction.lugre();
        let h = 50e-6;
        let per_sample = (1.0 / sample_hz / h).round().max(1.0) as usize;
        let rad_per_count = TAU / rig.nominal.encoder_counts_per_rev;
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
    use hil_rig::ells::{EllsDeviations, FrictionDrift, RATE_HZ};

    fn quiet() -> EllsRig {
        EllsRig {
            simulated: EllsDeviations {
                force_noise_n: 0.0,
                ..Default::default()
            },
            ..Default::default()
        }
    }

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
        let rig = quiet();
        let start = rig.simulated.initial_force_n;
        let hold = start / (rig.nominal.ks() * rig.nominal.torque_constant_nm_a);
        let mut plant = EllsPlant::new(rig, 1.0 / RATE_HZ, 1).unwrap();
        let (mut y, mut truth) = ([0.0; 5], [0.0; 3]);
        plant.measure(0, &mut y);
        assert!((y[0] - start).abs() < 1e-9, "{}", y[0]);
        // Holding the current that balances the load: the force stays (friction holds it).
        for _ in 0..5000 {
            plant.advance(&[hold], &[]);
        }
        plant.truth(&mut truth);
        assert!((truth[0] - start).abs() < 5.0, "{}", truth[0]);
        // Pushing harder than friction allows moves the nut and changes the force.
        for _ in 0..2000 {
            plant.advance(&[hold - 2.0], &[]);
        }
        plant.truth(&mut truth);
        assert!(truth[0] < start - 50.0, "{}", truth[0]);
    }

    #[test]
    fn parameter_uncertainty_changes_the_rig_not_the_nominal_model() {
        let nominal = quiet();
        let mut stiffer = nominal.clone();
        stiffer.simulated.stiffness_scale = 1.2;
        let run = |p: &EllsRig| {
            let mut plant = EllsPlant::new(p.clone(), 1.0 / RATE_HZ, 1).unwrap();
            let mut truth = [0.0; 3];
            plant.truth(&mut truth);
            let start = truth[0];
            for _ in 0..500 {
                plant.advance(&[-3.0], &[]);
            }
            plant.truth(&mut truth);
            (start, truth[0] - start, plant.state().motor_angle_rad)
        };
        let (f0, df0, a0) = run(&nominal);
        let (f1, df1, a1) = run(&stiffer);
        assert!((f0 - f1).abs() < 1e-9, "both start at the command's centre");
        // The same motion changes the force 1.2× as much through the stiffer spring.
        let per_angle = |df: f64, a: f64, p: &EllsRig| {
            df / (a - p.nominal.ks() * p.simulated.initial_force_n / p.true_stiffness())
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
