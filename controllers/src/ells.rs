//! Force controllers of the load simulator (seed 000): NFC (PID plus the structure-invariance
//! velocity feedforward), FFC (the backstepping controller with the identified friction model
//! held fixed) and OBAC (§4: low-pass filter and three-stage ESO, virtual control, dynamic
//! surface, bristle-state observer with projection, adaptive friction scale ζ̂ with
//! projection).
//!
//! The printed equations lost their minus signs and some factors; where this code departs
//! from them the reason is stated at the place (and in `docs/rigs/ells.md`). All continuous
//! dynamics of the controller (filter, ESO, dynamic surface, ẑ) are advanced exactly over the
//! sample with their inputs held, so no gain is limited by a forward-Euler step.

use hil_contract::Layout;
use hil_control::{Mat, StateSpace, c2d};
use hil_rig::ells::{EllsNominal, ImprovedLuGre, LoadFriction};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::parameters::{self, ParameterError, Tunable, positive, within};
use crate::{ControllerError, Needs};

pub const NEEDS: Needs = Needs {
    sensor: &["force_n", "motor_speed_rad_s", "actuator_velocity_m_s"],
    reference: &["force_n", "force_rate_n_s", "force_accel_n_s2"],
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EllsScheme {
    Nfc,
    Ffc,
    Obac,
}

impl EllsScheme {
    pub const ALL: [EllsScheme; 3] = [EllsScheme::Nfc, EllsScheme::Ffc, EllsScheme::Obac];

    pub fn name(self) -> &'static str {
        match self {
            EllsScheme::Nfc => "nfc",
            EllsScheme::Ffc => "ffc",
            EllsScheme::Obac => "obac",
        }
    }
}

/// What `hil set` may change in a running load simulator controller; the filters they feed
/// are discretised again, the observers' and adaptation's state kept.
pub const PARAMETERS: [Tunable<EllsGains>; 9] = [
    positive("pid_bandwidth_hz", "Hz", 100.0, |g| &mut g.pid_bandwidth_hz),
    positive("k1", "1/s", 1e4, |g| &mut g.k1),
    positive("k2", "1/s", 1e5, |g| &mut g.k2),
    within("k3", "", 0.0, 1e3, |g| &mut g.k3),
    within("lambda0", "", 0.0, 1e3, |g| &mut g.lambda0),
    within("zeta_gain", "", 0.0, 1e3, |g| &mut g.zeta_gain),
    positive("tau_s", "s", 1.0, |g| &mut g.tau_s),
    positive("omega_c", "rad/s", 1e5, |g| &mut g.omega_c),
    positive("omega_0", "rad/s", 1e5, |g| &mut g.omega_0),
];

/// Gains: §5.2's where the paper gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EllsGains {
    /// NFC: the PID's closed-loop poles, all three at this frequency on the rig's linear model
    /// [Hz]. The paper does not publish its PID; this is the one value calibrated so that NFC
    /// reproduces the paper's NFC (Tables 2-3, see `docs/rigs/ells.md`).
    pub pid_bandwidth_hz: f64,
    /// k1 [1/s], k2 [1/s] of (25) and (44).
    pub k1: f64,
    pub k2: f64,
    /// k3 of the bristle observer (31); see `docs/rigs/ells.md` on the printed 0.001.
    pub k3: f64,
    /// Gain of (31)'s e2 injection. As printed (1) it closes a loop e2 → ẑ → T̂f → e2 at
    /// about 7 krad/s, beyond any sample rate here; even at 1e-3 it drives ẑ harder than the
    /// speed does and the friction estimate to the projection bounds. 0: the bristle observer
    /// is the model's own, which estimates the rig's friction within 15 %.
    pub z_injection: f64,
    /// λ0: leak of ζ̂ toward the identified model (1).
    pub lambda0: f64,
    /// Adaptation gain of ζ̂ (50 has none printed: 1).
    pub zeta_gain: f64,
    /// Projection bounds of ζ̂.
    pub zeta_min: f64,
    pub zeta_max: f64,
    /// τ of the dynamic surface filter (38) [s].
    pub tau_s: f64,
    /// ωc of the force low-pass filter (14) [rad/s].
    pub omega_c: f64,
    /// ω0, the ESO's bandwidth (18) [rad/s].
    pub omega_0: f64,
}

impl Default for EllsGains {
    fn default() -> Self {
        EllsGains {
            pid_bandwidth_hz: 1.7,
            k1: 0.003,
            k2: 750.0,
            k3: 1.0,
            z_injection: 0.0,
            lambda0: 0.001,
            zeta_gain: 1.0,
            zeta_min: 0.5,
            zeta_max: 2.0,
            tau_s: 0.01,
            omega_c: 35.0,
            omega_0: 120.0,
        }
    }
}

impl EllsGains {
    pub fn validate(&self) -> Result<(), ControllerError> {
        for (name, v) in [
            ("pid_bandwidth_hz", self.pid_bandwidth_hz),
            ("k2", self.k2),
            ("k3", self.k3),
            ("zeta_min", self.zeta_min),
            ("tau_s", self.tau_s),
            ("omega_c", self.omega_c),
            ("omega_0", self.omega_0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControllerError(format!("{name} = {v}: must be positive")));
            }
        }
        for (name, v) in [
            ("k1", self.k1),
            ("z_injection", self.z_injection),
            ("lambda0", self.lambda0),
            ("zeta_gain", self.zeta_gain),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControllerError(format!(
                    "{name} = {v}: must be zero or positive"
                )));
            }
        }
        if !(self.zeta_max > self.zeta_min && self.zeta_max.is_finite()) {
            return Err(ControllerError(format!(
                "zeta_max = {}: must exceed zeta_min = {}",
                self.zeta_max, self.zeta_min
            )));
        }
        if 3.0 * self.omega_0 <= self.omega_c {
            return Err(ControllerError(format!(
                "omega_0 = {}: the ESO's β1 = 3·ω0 − ωc must be positive (ωc = {})",
                self.omega_0, self.omega_c
            )));
        }
        Ok(())
    }
}

/// The ESO's gains by pole placement at −ω0 (19), with the sign the extraction lost:
/// `β1 = 3ω0 − ωc`, `β2 = 3ω0²/ωc`, `β3 = ω0³/ωc`.
pub fn eso_gains(omega_0: f64, omega_c: f64) -> [f64; 3] {
    [
        3.0 * omega_0 - omega_c,
        3.0 * omega_0 * omega_0 / omega_c,
        omega_0.powi(3) / omega_c,
    ]
}

/// The ESO (16) as a linear system, `Ż = Ae·Z + Be·[x1f, x2]`.
pub fn eso_system(omega_0: f64, omega_c: f64, b: f64) -> (Mat, Mat) {
    let [b1, b2, b3] = eso_gains(omega_0, omega_c);
    let a = Mat::from_row_slice(
        3,
        3,
        &[-omega_c - b1, omega_c, 0.0, -b2, 0.0, 1.0, -b3, 0.0, 0.0],
    );
    let bm = Mat::from_row_slice(3, 2, &[b1, 0.0, b2, b, b3, 0.0]);
    (a, bm)
}

/// What the controllers are built from: the rig's nominal parameters.
#[derive(Debug, Clone)]
pub struct EllsModel {
    pub j: f64,
    pub kt: f64,
    pub ks: f64,
    pub kp: f64,
    pub current_limit_a: f64,
    pub friction: ImprovedLuGre,
    pub dt_s: f64,
}

impl EllsModel {
    pub fn of(rig: &EllsNominal, dt_s: f64) -> EllsModel {
        EllsModel {
            j: rig.inertia_kg_m2,
            kt: rig.torque_constant_nm_a,
            ks: rig.ks(),
            kp: rig.sensor_stiffness_n_m,
            current_limit_a: rig.current_limit_a,
            friction: rig.friction.clone(),
            dt_s,
        }
    }

    /// PID gains `[Kp, Ki, Kd]` [A/N, A/(N·s), A·s/N] placing all three closed-loop poles of
    /// `J·ω̇ = kt·i − σ2·ω − F/ks`, `Ḟ = kp·ω/ks` at `−2π·f`.
    pub fn pid(&self, bandwidth_hz: f64) -> [f64; 3] {
        let w = std::f64::consts::TAU * bandwidth_hz;
        let sigma2 = 0.5 * (self.friction.positive.sigma2 + self.friction.negative.sigma2);
        let per_current = self.ks / (self.kt * self.kp);
        [
            (3.0 * self.j * w * w - self.kp / (self.ks * self.ks)) * per_current,
            self.j * w.powi(3) * per_current,
            (3.0 * self.j * w - sigma2) * per_current,
        ]
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EllsState {
    pub integral: f64,
    pub filtered_force: f64,
    pub eso: [f64; 3],
    pub x2_alpha: f64,
    pub z_hat: f64,
    pub zeta_hat: f64,
    pub started: bool,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EllsOutput {
    pub current_a: f64,
    pub force_error_n: f64,
    pub friction_estimate_nm: f64,
    /// Z3, the lumped disturbance d = −kp·ẋp + d0 [N/s].
    pub disturbance_estimate_n_s: f64,
    /// Z3 as a speed of the tested actuator (−Z3/kp), as the paper plots it [m/s].
    pub disturbance_speed_m_s: f64,
    pub zeta_hat: f64,
    pub z_hat: f64,
    pub virtual_speed_rad_s: f64,
    pub speed_error_rad_s: f64,
}

pub const COMMAND_SIGNALS: [&str; 9] = [
    "current_a",
    "force_error_n",
    "friction_estimate_nm",
    "disturbance_estimate_n_s",
    "disturbance_speed_m_s",
    "zeta_hat",
    "z_hat",
    "virtual_speed_rad_s",
    "speed_error_rad_s",
];

#[derive(Debug, Clone, Copy)]
pub struct EllsInputs {
    pub force_n: f64,
    pub motor_speed_rad_s: f64,
    pub actuator_velocity_m_s: f64,
    pub reference: [f64; 3],
}

/// A compiled controller: gains and the exact discretisations of its filters.
#[derive(Debug, Clone)]
pub struct EllsController {
    pub scheme: EllsScheme,
    pub gains: EllsGains,
    pub model: EllsModel,
    pid: [f64; 3],
    eso_a: SMatrix<f64, 3, 3>,
    eso_b: SMatrix<f64, 3, 2>,
    lpf: f64,
    surface: f64,
    z_bound: f64,
}

impl EllsController {
    pub fn new(
        scheme: EllsScheme,
        gains: EllsGains,
        model: EllsModel,
    ) -> Result<EllsController, ControllerError> {
        gains.validate()?;
        let b = model.kp / model.ks;
        let (a, bm) = eso_system(gains.omega_0, gains.omega_c, b);
        let d = c2d(
            &StateSpace {
                a,
                b: bm,
                c: Mat::zeros(1, 3),
                d: Mat::zeros(1, 2),
                dt: None,
            },
            model.dt_s,
        )
        .map_err(|e| ControllerError(format!("ESO: {e}")))?;
        let eso_a = SMatrix::<f64, 3, 3>::from_fn(|i, j| d.a[(i, j)]);
        let eso_b = SMatrix::<f64, 3, 2>::from_fn(|i, j| d.b[(i, j)]);
        // Projection bounds of ẑ: the bristle deflection at the largest break-away torque the
        // rig can reach (the current limit's force).
        let f_max = model.kt * model.current_limit_a * model.ks;
        let peak = |d: &LoadFriction| d.a_s * f_max + d.b_s;
        let z_bound = peak(&model.friction.positive).max(peak(&model.friction.negative))
            / model.friction.sigma0;
        Ok(EllsController {
            pid: model.pid(gains.pid_bandwidth_hz),
            lpf: -(-gains.omega_c * model.dt_s).exp_m1(),
            surface: -(-model.dt_s / gains.tau_s).exp_m1(),
            scheme,
            gains,
            model,
            eso_a,
            eso_b,
            z_bound,
        })
    }

    pub fn initial_state(&self) -> EllsState {
        EllsState {
            zeta_hat: 1.0,
            ..Default::default()
        }
    }

    pub fn pid_gains(&self) -> [f64; 3] {
        self.pid
    }

    pub fn z_bound(&self) -> f64 {
        self.z_bound
    }

    pub fn update(&self, x: &EllsState, input: &EllsInputs) -> (EllsState, EllsOutput) {
        let m = &self.model;
        let [f_ref, f_rate, _] = input.reference;
        let x1 = input.force_n;
        let x2 = input.motor_speed_rad_s;
        let mut next = *x;
        if !x.started {
            // The filters start where the rig is, not at 0 N.
            next.filtered_force = x1;
            next.eso = [x1, x1, 0.0];
            next.x2_alpha = m.ks / m.kp * f_rate;
            next.started = true;
        }
        let limit = m.current_limit_a;
        match self.scheme {
            EllsScheme::Nfc => {
                let [kp_, ki, kd] = self.pid;
                let e = f_ref - x1;
                // The force's rate from the motor's and the tested actuator's speeds, Ḟ =
                // kp·(ω/ks − ẋp): the derivative without differentiating a noisy sensor; its
                // ẋp part feeds the tested actuator's speed forward (the "VF" of PID + VF).
                let force_rate = m.kp * (x2 / m.ks - input.actuator_velocity_m_s);
                let unclamped = kp_ * e + ki * next.integral + kd * (f_rate - force_rate);
                let u = unclamped.clamp(-limit, limit);
                // Integrate only while the drive can follow (no wind-up at the limit).
                if u == unclamped || (unclamped > limit) != (e > 0.0) {
                    next.integral += e * m.dt_s;
                }
                (
                    next,
                    EllsOutput {
                        current_a: u,
                        force_error_n: e,
                        ..Default::default()
                    },
                )
            }
            EllsScheme::Ffc | EllsScheme::Obac => self.backstepping(&mut next, input, x1, x2),
        }
    }

    fn backstepping(
        &self,
        x: &mut EllsState,
        input: &EllsInputs,
        x1: f64,
        x2: f64,
    ) -> (EllsState, EllsOutput) {
        let m = &self.model;
        let g = &self.gains;
        let [f_ref, f_rate, _] = input.reference;
        let b = m.kp / m.ks;
        // The ESO's estimate of the force (Z2) stands in for the sensor in the control law: the
        // raw sensor's noise through (kp/ks)·J/kt is amperes.
        let z = x.eso;
        let force = z[1];
        let e1 = force - f_ref;
        // (25), with the signs the extraction lost: x2r = ks/kp·(Ḟref − k1·e1 − Z3).
        let x2r = (f_rate - g.k1 * e1 - z[2]) / b;
        let x2_alpha_rate = (x2r - x.x2_alpha) / g.tau_s;
        let e2 = x2 - x.x2_alpha;

        let fr = &m.friction;
        let gf = fr.g(x2, force);
        let sigma2 = fr.direction(x2).sigma2;
        let z_rate_gain = fr.sigma0 * x2.abs() / gf;
        // (30): the σ1 term is the model's bristle rate, not the observer's (31).
        let phi = fr.sigma0 * x.z_hat + fr.sigma1 * (x2 - z_rate_gain * x.z_hat) + sigma2 * x2;
        let friction = x.zeta_hat * phi;
        // (44): u = J/kt·(−k2·e2 − kp/ks·e1 + x1/(J·ks) + T̂f/J + ẋ2α).
        let u = m.j / m.kt
            * (-g.k2 * e2 - b * e1 + force / (m.j * m.ks) + friction / m.j + x2_alpha_rate);
        let u = u.clamp(-m.current_limit_a, m.current_limit_a);

        // The filters and observers advance over [t_k, t_k+1) with this tick's inputs held:
        // the ESO sees the filter's output at t_k.
        let zv = self.eso_a * SVector::<f64, 3>::from(z)
            + self.eso_b * SVector::<f64, 2>::new(x.filtered_force, x2);
        x.eso = [zv[0], zv[1], zv[2]];
        x.filtered_force += (x1 - x.filtered_force) * self.lpf;
        x.x2_alpha = x2r + (x.x2_alpha - x2r) * (1.0 - self.surface);
        // (31): ż = x2 − σ0|x2|/(k3·g)·ẑ − injection·e2·(σ0 − σ0σ1|x2|/g), exactly for held
        // inputs, then the projection (32)-(33).
        let drive = x2 - g.z_injection * e2 * (fr.sigma0 - fr.sigma0 * fr.sigma1 * x2.abs() / gf);
        let rate = z_rate_gain / g.k3;
        let h = m.dt_s;
        x.z_hat = if rate * h < 1e-12 {
            x.z_hat + drive * h
        } else {
            let inf = drive / rate;
            inf + (x.z_hat - inf) * (-rate * h).exp()
        };
        x.z_hat = x.z_hat.clamp(-self.z_bound, self.z_bound);
        if self.scheme == EllsScheme::Obac {
            // (50) corrected: an adaptation gain, and the leak toward the identified model
            // (ζ = 1) instead of toward no friction at all.
            let rate = -g.zeta_gain * e2 * phi / m.j - g.lambda0 * (x.zeta_hat - 1.0);
            x.zeta_hat = (x.zeta_hat + rate * h).clamp(g.zeta_min, g.zeta_max);
        }
        (
            *x,
            EllsOutput {
                current_a: u,
                force_error_n: f_ref - x1,
                friction_estimate_nm: friction,
                disturbance_estimate_n_s: z[2],
                disturbance_speed_m_s: -z[2] / m.kp,
                zeta_hat: x.zeta_hat,
                z_hat: x.z_hat,
                virtual_speed_rad_s: x2r,
                speed_error_rad_s: e2,
            },
        )
    }
}

/// The controller of the loop.
pub struct Ells {
    controller: EllsController,
    state: EllsState,
    index: [usize; 3],
    reference_index: [usize; 3],
}

impl Ells {
    pub fn new(
        scheme: EllsScheme,
        gains: EllsGains,
        rig: &EllsNominal,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Ells, ControllerError> {
        let controller = EllsController::new(scheme, gains, EllsModel::of(rig, dt_s))?;
        let err = |e: hil_contract::layout::MissingSignal| ControllerError(e.to_string());
        Ok(Ells {
            state: controller.initial_state(),
            controller,
            index: [
                sensor.require("sensor", "force_n").map_err(err)?,
                sensor.require("sensor", "motor_speed_rad_s").map_err(err)?,
                sensor
                    .require("sensor", "actuator_velocity_m_s")
                    .map_err(err)?,
            ],
            reference_index: [
                reference.require("reference", "force_n").map_err(err)?,
                reference
                    .require("reference", "force_rate_n_s")
                    .map_err(err)?,
                reference
                    .require("reference", "force_accel_n_s2")
                    .map_err(err)?,
            ],
        })
    }
}

impl crate::Controller for Ells {
    fn update(&mut self, _tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]) {
        let input = EllsInputs {
            force_n: sensor[self.index[0]],
            motor_speed_rad_s: sensor[self.index[1]],
            actuator_velocity_m_s: sensor[self.index[2]],
            reference: self.reference_index.map(|i| reference[i]),
        };
        let (state, o) = self.controller.update(&self.state, &input);
        self.state = state;
        command[..COMMAND_SIGNALS.len()].copy_from_slice(&[
            o.current_a,
            o.force_error_n,
            o.friction_estimate_nm,
            o.disturbance_estimate_n_s,
            o.disturbance_speed_m_s,
            o.zeta_hat,
            o.z_hat,
            o.virtual_speed_rad_s,
            o.speed_error_rad_s,
        ]);
    }

    fn set_parameter(&mut self, index: usize, value: f64) -> Result<f64, ParameterError> {
        let c = &self.controller;
        let (gains, old) = parameters::changed(&PARAMETERS, &c.gains, index, value)?;
        let spec = PARAMETERS[index].spec;
        self.controller = EllsController::new(c.scheme, gains, c.model.clone()).map_err(|e| {
            ParameterError::Refused {
                name: spec.name,
                value,
                reason: e.0,
            }
        })?;
        Ok(old)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_rig::ells::RATE_HZ;

    fn model() -> EllsModel {
        EllsModel::of(&EllsNominal::default(), 1.0 / RATE_HZ)
    }

    #[test]
    fn the_eso_poles_are_all_at_minus_omega_0() {
        let (a, _) = eso_system(120.0, 35.0, 404.0);
        let poles = hil_control::eigenvalues(&a);
        for p in poles {
            // A triple pole is ill-conditioned: the computed ones lie on a small circle.
            assert!(
                (p - hil_control::Complex::new(-120.0, 0.0)).norm() < 0.05 * 120.0,
                "{p}"
            );
        }
        let [b1, b2, b3] = eso_gains(120.0, 35.0);
        // (s+ω0)³ = s³ + (ωc+β1)s² + ωc·β2·s + ωc·β3.
        assert!((35.0 + b1 - 360.0).abs() < 1e-9);
        assert!((35.0 * b2 - 3.0 * 120.0 * 120.0).abs() < 1e-6);
        assert!((35.0 * b3 - 120f64.powi(3)).abs() < 1e-3);
    }

    #[test]
    fn the_eso_estimates_the_disturbance_of_the_loading_subsystem() {
        // ẋ1 = b·x2 + d with a constant speed and a disturbance ramp: Z3 converges to d.
        let m = model();
        let c = EllsController::new(EllsScheme::Obac, EllsGains::default(), m.clone()).unwrap();
        let b = m.kp / m.ks;
        let dt = m.dt_s;
        let (mut x1, mut x1f) = (-600.0, -600.0);
        let mut z = SVector::<f64, 3>::new(-600.0, -600.0, 0.0);
        let x2 = 0.3;
        let mut d = 0.0;
        let lpf = -(-35.0 * dt).exp_m1();
        for k in 0..20_000 {
            d = -2e-3 * m.kp + 50.0 * (k as f64 * dt); // −kp·ẋp plus a slow drift
            z = c.eso_a * z + c.eso_b * SVector::<f64, 2>::new(x1f, x2);
            x1f += (x1 - x1f) * lpf;
            x1 += (b * x2 + d) * dt;
        }
        // A drifting d leaves the observer a lag error of the order ḋ·3/ω0 (about 1 N/s
        // here), small against d itself.
        assert!((z[2] - d).abs() < 0.01 * d.abs(), "{} vs {d}", z[2]);
        assert!((z[1] - x1).abs() < 1.0, "{} vs {x1}", z[1]);
    }

    #[test]
    fn projections_keep_z_hat_and_zeta_hat_in_their_bounds() {
        let gains = EllsGains {
            z_injection: 1.0,
            zeta_gain: 1e6,
            ..EllsGains::default()
        };
        let c = EllsController::new(EllsScheme::Obac, gains.clone(), model()).unwrap();
        let mut x = c.initial_state();
        for k in 0..5000 {
            let wild = if (k / 37) % 2 == 0 { 1.0 } else { -1.0 };
            let input = EllsInputs {
                force_n: -600.0 + 3000.0 * wild,
                motor_speed_rad_s: 80.0 * wild,
                actuator_velocity_m_s: 0.0,
                reference: [-600.0, 1e5 * wild, 0.0],
            };
            let (next, out) = c.update(&x, &input);
            x = next;
            assert!(x.z_hat.abs() <= c.z_bound(), "{}", x.z_hat);
            assert!((gains.zeta_min..=gains.zeta_max).contains(&x.zeta_hat));
            assert!(out.current_a.abs() <= 10.0);
        }
    }

    #[test]
    fn the_nfc_pid_places_the_linear_loops_poles_at_its_bandwidth() {
        let m = model();
        let [kp_, ki, kd] = m.pid(2.0);
        let sigma2 = 0.5 * (m.friction.positive.sigma2 + m.friction.negative.sigma2);
        // J s³ + (σ2 + Kd·g) s² + (kp/ks² + Kp·g) s + Ki·g, g = kt·kp/ks.
        let g = m.kt * m.kp / m.ks;
        let coefficients = [m.j, sigma2 + kd * g, m.kp / (m.ks * m.ks) + kp_ * g, ki * g];
        let w = std::f64::consts::TAU * 2.0;
        let expected = [1.0, 3.0 * w, 3.0 * w * w, w.powi(3)];
        for (c, e) in coefficients.iter().zip(expected) {
            assert!((c / m.j - e).abs() < 1e-9 * e.max(1.0), "{c} vs {e}");
        }
    }

    #[test]
    fn bad_gains_are_named() {
        let bad = EllsGains {
            omega_0: 10.0,
            ..EllsGains::default()
        };
        let err = EllsController::new(EllsScheme::Obac, bad, model()).unwrap_err();
        assert!(err.to_string().contains("omega_0"), "{err}");
    }
}
