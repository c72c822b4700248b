//! LQG position control of the positioning rig and the friction compensation schemes of the
//! study (seed 001), all on one observer-based structure:
//!
//! ```text
//! ν  = y − C·ξ                      innovation of the a-priori estimate ξ = x̂[k|k−1]
//! x̂  = ξ + M·ν                      current estimate (MATLAB dlqe's M)
//! d̂  = x̂_d + g·M·ν                  disturbance torque: model state and/or residual filter
//! u  = −Kx·x̂ − KI·xI + Kr·r + Kd·(d̂ [+ Mfs]) [+ Mfs/Ks]
//! ξ' = A·x̂ + B·(sat(u) [− Mfs/Ks]) [+ E·Mfs]
//! ```
//!
//! The plant model is the rig's linear model (nominal parameters), discretised by zero-order
//! hold at the loop's period; every gain comes from `hil-control` (`dlqr`, `dlqe`). The design
//! is discrete where the study designed continuously and discretised afterwards: at 300 µs
//! and a 100 Hz resonance the two agree closely, and the discrete design is exact for the
//! loop as it runs.
//!
//! Reference feedforward `Kr` comes from augmenting the plant with the reference model (a
//! triple integrator: position, velocity, acceleration): `Kr = Kx·Π + Γ` where `A·Π + B·Γ =
//! Π·Ar` and the carriage position of `Π` is the reference's. This is the limit of the LQR of
//! the augmented plant as the reference model's poles approach 1, and makes the linear loop
//! track up to parabolic profiles without steady-state error. `Kd` comes the same way from the
//! constant disturbance model.

use hil_contract::Layout;
use hil_control::{ControlError, Mat, Regulator, StateSpace, dlqe, dlqr, regulator, series};
use hil_rig::positioning::PositioningNominal;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::parameters::{self, ParameterError, Tunable, positive, within};
use crate::{ControllerError, Needs};

pub const NEEDS: Needs = Needs {
    sensor: &["tacho_v", "position_m"],
    reference: &["position_m", "velocity_m_s", "acceleration_m_s2"],
};

/// Observer states: the plant's five and one disturbance state (unused by schemes without
/// one: its gains are zero, so it stays 0). Fixed-size so that a tick does not allocate.
const NO: usize = 6;
type Vo = SVector<f64, NO>;

/// The friction compensation schemes of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// LQG with reference feedforward, no friction compensation (Fig. 6).
    Lqg,
    /// Integral feedback of the load-side position error (§2.1, Fig. 7).
    Integral,
    /// Linear model-based disturbance estimation and feedforward (§2.2, Fig. 11, App. A).
    DisturbanceFf,
    /// Residual-based disturbance estimation from the position residual (§2.3, eqs. 3-4).
    Residual,
    /// Residual-based plus linear model-based estimation (§2.3, Fig. 15).
    ResidualPlusFf,
    /// Nonlinear friction model pre-compensation with break-away adaptation (§2.4, Fig. 17).
    NonlinearAdaptive,
    /// The friction model inside the observer (Fig. 24, App. B).
    NonlinearObserver,
}

impl Scheme {
    pub const ALL: [Scheme; 7] = [
        Scheme::Lqg,
        Scheme::Integral,
        Scheme::DisturbanceFf,
        Scheme::Residual,
        Scheme::ResidualPlusFf,
        Scheme::NonlinearAdaptive,
        Scheme::NonlinearObserver,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Scheme::Lqg => "lqg",
            Scheme::Integral => "integral",
            Scheme::DisturbanceFf => "disturbance_ff",
            Scheme::Residual => "residual",
            Scheme::ResidualPlusFf => "residual_plus_ff",
            Scheme::NonlinearAdaptive => "nonlinear_adaptive",
            Scheme::NonlinearObserver => "nonlinear_observer",
        }
    }

    fn disturbance_state(self) -> bool {
        matches!(
            self,
            Scheme::DisturbanceFf
                | Scheme::ResidualPlusFf
                | Scheme::NonlinearAdaptive
                | Scheme::NonlinearObserver
        )
    }

    fn residual(self) -> bool {
        matches!(self, Scheme::Residual | Scheme::ResidualPlusFf)
    }

    pub fn friction_model(self) -> bool {
        matches!(self, Scheme::NonlinearAdaptive | Scheme::NonlinearObserver)
    }
}

/// Design parameters: allowed standard deviations (their reciprocal squares weight the LQR
/// cost, as in the study), noise intensities of the LQE, and the friction model's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LqgDesign {
    /// LQR: allowed carriage position error [m].
    pub position_sd_m: f64,
    /// LQR: allowed carriage velocity error [m/s].
    pub velocity_sd_m_s: f64,
    /// LQR: allowed carriage acceleration error [m/s²].
    pub acceleration_sd_m_s2: f64,
    /// LQR: allowed control signal [V].
    pub control_sd_v: f64,
    /// LQR (integral scheme): allowed integral of the position error [m·s]. The default puts
    /// the integral mode at the position loop's dominant mode (16 Hz): faster integral action
    /// costs damping (see the experiment's sweep).
    pub integral_sd_m_s: f64,
    /// LQE: intensity of the fictitious noise at the plant input [V]; large values recover
    /// the LQR's loop at the plant input (LTR).
    pub input_noise_v: f64,
    /// LQE: random walk of the load-side disturbance torque per sample [N·m]; sets the
    /// disturbance observer's bandwidth.
    pub disturbance_noise_nm: f64,
    /// LQE: tachometer noise [V]. The encoder's is its quantisation, step/√12.
    pub tacho_noise_v: f64,
    /// Residual schemes: scale of the disturbance filter gain m (the study needed 70 %).
    pub residual_gain: f64,
    /// Friction model: reference speeds inside (−f, f) are where break-away adapts [m/s].
    pub adapt_window_m_s: f64,
    /// Friction model: time constant of the adaptation's first-order lag [s].
    pub adapt_time_constant_s: f64,
    /// Friction model: initial break-away torques [N·m] (M_s− is negative).
    pub initial_ms_plus_nm: f64,
    pub initial_ms_minus_nm: f64,
    /// Friction model inputs of Figs. 17 and 24: `enable` (off: output 0) and `adapt`.
    pub enable: bool,
    pub adapt: bool,
}

impl Default for LqgDesign {
    fn default() -> Self {
        LqgDesign {
            position_sd_m: 2.0e-5,
            velocity_sd_m_s: 2.0e-3,
            acceleration_sd_m_s2: 2.0,
            control_sd_v: 10.0,
            integral_sd_m_s: 2.0e-7,
            input_noise_v: 1.0,
            disturbance_noise_nm: 5.0e-3,
            tacho_noise_v: 5.0e-3,
            residual_gain: 1.0,
            adapt_window_m_s: 0.02,
            adapt_time_constant_s: 0.5,
            initial_ms_plus_nm: 0.012,
            initial_ms_minus_nm: -0.012,
            enable: true,
            adapt: true,
        }
    }
}

impl LqgDesign {
    pub fn validate(&self) -> Result<(), ControllerError> {
        let positive = [
            ("position_sd_m", self.position_sd_m),
            ("velocity_sd_m_s", self.velocity_sd_m_s),
            ("acceleration_sd_m_s2", self.acceleration_sd_m_s2),
            ("control_sd_v", self.control_sd_v),
            ("integral_sd_m_s", self.integral_sd_m_s),
            ("input_noise_v", self.input_noise_v),
            ("disturbance_noise_nm", self.disturbance_noise_nm),
            ("tacho_noise_v", self.tacho_noise_v),
            ("adapt_window_m_s", self.adapt_window_m_s),
            ("adapt_time_constant_s", self.adapt_time_constant_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControllerError(format!("{name} = {v}: must be positive")));
            }
        }
        if !(self.residual_gain.is_finite() && self.residual_gain >= 0.0) {
            return Err(ControllerError(format!(
                "residual_gain = {}: must be zero or positive",
                self.residual_gain
            )));
        }
        if !(self.initial_ms_plus_nm >= 0.0 && self.initial_ms_minus_nm <= 0.0) {
            return Err(ControllerError(format!(
                "initial_ms_plus_nm = {}, initial_ms_minus_nm = {}: M_s+ must be >= 0, M_s- <= 0",
                self.initial_ms_plus_nm, self.initial_ms_minus_nm
            )));
        }
        Ok(())
    }
}

/// Everything computed from the rig's model and the design parameters.
#[derive(Debug, Clone)]
pub struct Gains {
    pub scheme: Scheme,
    pub dt_s: f64,
    /// Discrete plant, `x[k+1] = A x + B u + Bw w`, `y = C x` (nominal rig).
    pub plant: (Mat, Mat, Mat, Mat),
    /// State feedback of the plant states, and of the position error integral.
    pub kx: [f64; 5],
    pub ki: f64,
    /// Reference feedforward of screw angle, speed, acceleration.
    pub kr: [f64; 3],
    /// Disturbance torque feedforward [V/(N·m)].
    pub kd: f64,
    /// Observer: `A`, `B`, `E` (disturbance input), `C`, `M`.
    a: SMatrix<f64, NO, NO>,
    b: Vo,
    e: Vo,
    c: SMatrix<f64, 2, NO>,
    m: SMatrix<f64, NO, 2>,
    /// Disturbance filter on the residuals of [tacho, position] [N·m/V, N·m/m], 0 when unused.
    pub residual_filter: [f64; 2],
    pub lead_m_rad: f64,
    pub servo_gain_nm_v: f64,
    pub servo_limit_v: f64,
    /// Closed-loop poles of the regulator and of the observer (z-plane).
    pub regulator_poles: Vec<nalgebra::Complex<f64>>,
    pub observer_poles: Vec<nalgebra::Complex<f64>>,
}

fn to_err(e: ControlError) -> ControllerError {
    ControllerError(format!("LQG design: {e}"))
}

/// `[Ad, Bd]` of `[A, B]` by the matrix exponential.
fn zoh(a: &Mat, b: &Mat, dt: f64) -> Result<(Mat, Mat), ControllerError> {
    let sys = StateSpace {
        a: a.clone(),
        b: b.clone(),
        c: Mat::zeros(1, a.nrows()),
        d: Mat::zeros(1, b.ncols()),
        dt: None,
    };
    let d = hil_control::c2d(&sys, dt).map_err(to_err)?;
    Ok((d.a, d.b))
}

impl Gains {
    /// Every gain of `scheme` for the rig's nominal model at the loop's period `dt_s`, stage by
    /// stage: the plant discretised, the LQR, the feedforwards, the LQE, the residual filter,
    /// and the observer copied into the fixed-size matrices a tick uses.
    pub fn design(
        scheme: Scheme,
        rig: &PositioningNominal,
        d: &LqgDesign,
        dt_s: f64,
    ) -> Result<Gains, ControllerError> {
        d.validate()?;
        // Inputs [u, w]: the amplifier voltage and the load-side disturbance torque.
        let model = rig.linear_model();
        let lead = rig.lead_m_rad;
        let (ad, bdw) = zoh(&model.a, &model.b, dt_s)?;
        let bd = bdw.columns(0, 1).into_owned();
        let bw = bdw.columns(1, 1).into_owned();
        let c = model.c.clone();

        let StateFeedback {
            kx,
            ki,
            poles: regulator_poles,
        } = state_feedback(scheme, rig, d, &ad, &bd, dt_s)?;
        let kx_row = Mat::from_row_slice(1, 5, &kx);
        let (kr, kd) = feedforward(&ad, &bd, &bw, &kx_row, dt_s)?;

        let disturbance = scheme.disturbance_state();
        let observer = Observer::design(disturbance, &ad, &bd, &bw, &c, rig, d)?;
        let residual_filter = residual_filter(scheme, &observer, &ad, &bw, &c, d.residual_gain)?;
        let fixed = observer.fixed_size(disturbance, &bw, &c);
        Ok(Gains {
            scheme,
            dt_s,
            plant: (ad, bd, bw, c),
            kx,
            ki,
            kr,
            kd: if disturbance || scheme.residual() {
                kd
            } else {
                0.0
            },
            a: fixed.a,
            b: fixed.b,
            e: fixed.e,
            c: fixed.c,
            m: fixed.m,
            residual_filter,
            lead_m_rad: lead,
            servo_gain_nm_v: rig.servo_gain_nm_v,
            servo_limit_v: rig.servo_limit_v,
            regulator_poles,
            observer_poles: observer.lqe.poles,
        })
    }
}

/// The LQR's weights `(Q, R)`: the carriage's position, velocity and acceleration, each as a
/// row of states, weighted by the reciprocal square of its allowed standard deviation, as is
/// the control signal.
fn lqr_weights(rig: &PositioningNominal, d: &LqgDesign) -> (Mat, Mat) {
    let lead = rig.lead_m_rad;
    let (jl, cs, dc) = (
        rig.load_inertia_kg_m2,
        rig.coupling_stiffness_nm_rad,
        rig.coupling_damping_nm_s_rad,
    );
    let visc = 0.5 * (rig.friction.positive.viscous + rig.friction.negative.viscous);
    let z_pos = Mat::from_row_slice(1, 5, &[0.0, 0.0, lead, 0.0, 0.0]);
    let z_vel = Mat::from_row_slice(1, 5, &[0.0, 0.0, 0.0, lead, 0.0]);
    let z_acc = Mat::from_row_slice(
        1,
        5,
        &[
            lead * cs / jl,
            lead * dc / jl,
            -lead * cs / jl,
            -lead * (dc + visc) / jl,
            0.0,
        ],
    );
    let weight = |z: &Mat, sd: f64| z.transpose() * z / (sd * sd);
    let q = weight(&z_pos, d.position_sd_m)
        + weight(&z_vel, d.velocity_sd_m_s)
        + weight(&z_acc, d.acceleration_sd_m_s2);
    let r = Mat::from_element(1, 1, 1.0 / (d.control_sd_v * d.control_sd_v));
    (q, r)
}

/// The LQR's state feedback: `Kx` of the plant states, `KI` of the position error integral
/// (the integral scheme's sixth state; 0 for the others), and the regulator's closed-loop
/// poles.
struct StateFeedback {
    kx: [f64; 5],
    ki: f64,
    poles: Vec<nalgebra::Complex<f64>>,
}

fn state_feedback(
    scheme: Scheme,
    rig: &PositioningNominal,
    d: &LqgDesign,
    ad: &Mat,
    bd: &Mat,
    dt_s: f64,
) -> Result<StateFeedback, ControllerError> {
    let lead = rig.lead_m_rad;
    let (q, r) = lqr_weights(rig, d);
    if scheme == Scheme::Integral {
        // xI[k+1] = xI[k] + dt·(φl − φr): the integral of the position error [rad·s].
        let mut a6 = Mat::zeros(6, 6);
        a6.view_mut((0, 0), (5, 5)).copy_from(ad);
        a6[(5, 2)] = dt_s;
        a6[(5, 5)] = 1.0;
        let mut b6 = Mat::zeros(6, 1);
        b6.view_mut((0, 0), (5, 1)).copy_from(bd);
        let mut q6 = Mat::zeros(6, 6);
        q6.view_mut((0, 0), (5, 5)).copy_from(&q);
        let sd_rad_s = d.integral_sd_m_s / lead;
        q6[(5, 5)] = 1.0 / (sd_rad_s * sd_rad_s);
        let lqr = dlqr(&a6, &b6, &q6, &r).map_err(to_err)?;
        let mut kx = [0.0; 5];
        kx.copy_from_slice(&lqr.k.as_slice()[..5]);
        Ok(StateFeedback {
            kx,
            ki: lqr.k[(0, 5)],
            poles: lqr.poles,
        })
    } else {
        let lqr = dlqr(ad, bd, &q, &r).map_err(to_err)?;
        let mut kx = [0.0; 5];
        kx.copy_from_slice(lqr.k.as_slice());
        Ok(StateFeedback {
            kx,
            ki: 0.0,
            poles: lqr.poles,
        })
    }
}

/// The reference feedforward `Kr` (of screw angle, speed, acceleration) from the reference
/// model, a triple integrator that is exact for parabolas, and the disturbance torque's `Kd`
/// from the constant disturbance model: `K = Kx·Π + Γ` of each regulator equation.
fn feedforward(
    ad: &Mat,
    bd: &Mat,
    bw: &Mat,
    kx_row: &Mat,
    dt_s: f64,
) -> Result<([f64; 3], f64), ControllerError> {
    let s_ref = Mat::from_row_slice(
        3,
        3,
        &[1.0, dt_s, 0.5 * dt_s * dt_s, 0.0, 1.0, dt_s, 0.0, 0.0, 1.0],
    );
    let t_pos = Mat::from_row_slice(1, 5, &[0.0, 0.0, 1.0, 0.0, 0.0]);
    let Regulator { pi, gamma } = regulator(
        ad,
        bd,
        &Mat::zeros(5, 3),
        &s_ref,
        &t_pos,
        &Mat::from_row_slice(1, 3, &[1.0, 0.0, 0.0]),
    )
    .map_err(to_err)?;
    let kr_m = kx_row * &pi + &gamma;
    let kr = [kr_m[(0, 0)], kr_m[(0, 1)], kr_m[(0, 2)]];
    // And from the constant disturbance torque.
    let Regulator {
        pi: pi_d,
        gamma: gamma_d,
    } = regulator(ad, bd, bw, &Mat::identity(1, 1), &t_pos, &Mat::zeros(1, 1)).map_err(to_err)?;
    let kd = (kx_row * &pi_d + &gamma_d)[(0, 0)];
    Ok((kr, kd))
}

/// The observer at its designed size `n`: the plant's five states, and the disturbance's
/// when the scheme has one.
struct Observer {
    n: usize,
    a: Mat,
    b: Mat,
    lqe: hil_control::Lqe,
}

/// The observer in the fixed-size matrices of [`Gains`], so that a tick does not allocate.
struct FixedObserver {
    a: SMatrix<f64, NO, NO>,
    b: Vo,
    e: Vo,
    c: SMatrix<f64, 2, NO>,
    m: SMatrix<f64, NO, 2>,
}

impl Observer {
    /// LQE: fictitious noise at the plant input (LTR), the disturbance's random walk, and the
    /// real sensor noise (tachometer; encoder quantisation).
    fn design(
        disturbance: bool,
        ad: &Mat,
        bd: &Mat,
        bw: &Mat,
        c: &Mat,
        rig: &PositioningNominal,
        d: &LqgDesign,
    ) -> Result<Observer, ControllerError> {
        let n = if disturbance { 6 } else { 5 };
        let mut a_o = Mat::zeros(n, n);
        a_o.view_mut((0, 0), (5, 5)).copy_from(ad);
        let mut b_o = Mat::zeros(n, 1);
        b_o.view_mut((0, 0), (5, 1)).copy_from(bd);
        let mut c_o = Mat::zeros(2, n);
        c_o.view_mut((0, 0), (2, 5)).copy_from(c);
        let mut g = Mat::zeros(n, if disturbance { 2 } else { 1 });
        g.view_mut((0, 0), (5, 1)).copy_from(bd);
        let mut qn = Mat::from_element(1, 1, d.input_noise_v * d.input_noise_v);
        if disturbance {
            a_o.view_mut((0, 5), (5, 1)).copy_from(bw);
            a_o[(5, 5)] = 1.0;
            g[(5, 1)] = 1.0;
            qn = Mat::from_diagonal(&nalgebra::DVector::from_column_slice(&[
                d.input_noise_v * d.input_noise_v,
                d.disturbance_noise_nm * d.disturbance_noise_nm,
            ]));
        }
        let encoder_sd = rig.encoder_step_m() / 12f64.sqrt();
        let rn = Mat::from_diagonal(&nalgebra::DVector::from_column_slice(&[
            d.tacho_noise_v * d.tacho_noise_v,
            encoder_sd * encoder_sd,
        ]));
        let lqe = dlqe(&a_o, &g, &c_o, &qn, &rn).map_err(to_err)?;
        Ok(Observer {
            n,
            a: a_o,
            b: b_o,
            lqe,
        })
    }

    /// The observer copied into the fixed-size matrices; a scheme without a disturbance state
    /// keeps the sixth at 0.
    fn fixed_size(&self, disturbance: bool, bw: &Mat, c: &Mat) -> FixedObserver {
        let n = self.n;
        let mut a = SMatrix::<f64, NO, NO>::zeros();
        let mut b = Vo::zeros();
        let mut e = Vo::zeros();
        let mut cm = SMatrix::<f64, 2, NO>::zeros();
        let mut m = SMatrix::<f64, NO, 2>::zeros();
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = self.a[(i, j)];
            }
            b[i] = self.b[(i, 0)];
            m[(i, 0)] = self.lqe.l[(i, 0)];
            m[(i, 1)] = self.lqe.l[(i, 1)];
        }
        for i in 0..5 {
            e[i] = bw[(i, 0)];
        }
        for i in 0..2 {
            for j in 0..5 {
                cm[(i, j)] = c[(i, j)];
            }
        }
        if !disturbance {
            a[(5, 5)] = 1.0; // the unused disturbance state stays 0
        }
        FixedObserver { a, b, e, c: cm, m }
    }
}

/// The disturbance filter, for the discrete predictor: a constant torque w leaves the
/// estimation error e = (I − A + Lp C)⁻¹ Bw w and the residuals N w = C e. Alone, the filter
/// is N's left inverse over both residuals (C10); with the disturbance model, only the
/// position residual, with the plant rows Lp of the augmented gain (3)-(4). Zero for the
/// schemes without one.
fn residual_filter(
    scheme: Scheme,
    observer: &Observer,
    ad: &Mat,
    bw: &Mat,
    c: &Mat,
    residual_gain: f64,
) -> Result<[f64; 2], ControllerError> {
    if !scheme.residual() {
        return Ok([0.0, 0.0]);
    }
    let l_pred = &observer.a * &observer.lqe.l;
    let l_p = l_pred.rows(0, 5).into_owned();
    let err = (Mat::identity(5, 5) - ad + &l_p * c)
        .lu()
        .solve(bw)
        .ok_or_else(|| ControllerError("LQG design: residual filter singular".into()))?;
    let n = c * err;
    let filter = if scheme == Scheme::Residual {
        let ntn = (n.transpose() * &n)[(0, 0)];
        [n[(0, 0)] / ntn, n[(1, 0)] / ntn]
    } else {
        [0.0, 1.0 / n[(1, 0)]]
    };
    Ok(filter.map(|v| v * residual_gain))
}

/// The compensator's state between ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqgState {
    /// A-priori estimate x̂[k|k−1] of the plant and disturbance states.
    pub xi: Vo,
    /// Integral of the load-side position error [rad·s].
    pub integral: f64,
    pub adaptation: Adaptation,
}

/// The break-away torque adaptation of Fig. 18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adaptation {
    pub ms_plus_nm: f64,
    pub ms_minus_nm: f64,
    /// The first-order lag's output while a deceleration is being watched.
    pub filter_nm: f64,
    /// Which torque the lag is filtering for: +1, −1, or 0 when none.
    pub flag: i8,
    pub previous_speed: f64,
}

/// What one update produces besides the next state; the command layout in this order.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LqgOutput {
    pub u_v: f64,
    pub position_error_m: f64,
    pub velocity_estimate_m_s: f64,
    pub disturbance_estimate_nm: f64,
    pub residual_estimate_nm: f64,
    pub friction_model_nm: f64,
    pub friction_estimate_nm: f64,
    pub ms_plus_nm: f64,
    pub ms_minus_nm: f64,
    pub integral_m_s: f64,
}

pub const COMMAND_SIGNALS: [&str; 10] = [
    "u_servo_v",
    "position_error_m",
    "velocity_estimate_m_s",
    "disturbance_estimate_nm",
    "residual_estimate_nm",
    "friction_model_nm",
    "friction_estimate_nm",
    "ms_plus_nm",
    "ms_minus_nm",
    "integral_m_s",
];

/// Measurements and reference of one tick, in the rig's units (V, m, m/s, m/s²).
#[derive(Debug, Clone, Copy)]
pub struct LqgInputs {
    pub tacho_v: f64,
    pub position_m: f64,
    pub reference: [f64; 3],
}

/// Whether the update saturates and runs the friction model: the loop does; the linear
/// analysis (Bode, LTR) cuts both out, as the study did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nonlinear {
    On,
    Off,
}

pub fn initial_state(d: &LqgDesign) -> LqgState {
    LqgState {
        xi: Vo::zeros(),
        integral: 0.0,
        adaptation: Adaptation {
            ms_plus_nm: d.initial_ms_plus_nm,
            ms_minus_nm: d.initial_ms_minus_nm,
            filter_nm: 0.0,
            flag: 0,
            previous_speed: 0.0,
        },
    }
}

pub fn update(
    g: &Gains,
    d: &LqgDesign,
    x: &LqgState,
    input: &LqgInputs,
    nonlinear: Nonlinear,
) -> (LqgState, LqgOutput) {
    let lead = g.lead_m_rad;
    let y = SVector::<f64, 2>::new(input.tacho_v, input.position_m);
    let innovation = y - g.c * x.xi;
    let estimate = x.xi + g.m * innovation;
    let r = input.reference.map(|v| v / lead);
    let error_rad = r[0] - input.position_m / lead;

    let residual = g.residual_filter[0] * innovation[0] + g.residual_filter[1] * innovation[1];
    let disturbance = estimate[5] + residual;
    let model_on = nonlinear == Nonlinear::On && g.scheme.friction_model() && d.enable;
    let mut adaptation = x.adaptation;
    let friction_model = if model_on {
        friction_model(&adaptation, r[1], error_rad)
    } else {
        0.0
    };

    let mut u = -g
        .kx
        .iter()
        .zip(estimate.iter())
        .map(|(k, v)| k * v)
        .sum::<f64>()
        - g.ki * x.integral
        + g.kr.iter().zip(r.iter()).map(|(k, v)| k * v).sum::<f64>()
        + g.kd * disturbance;
    // Fig. 17 adds the model's torque after the observer's input tap, so that the observer
    // sees only the disturbance the model leaves; Fig. 24 feeds it through Kd, tells the
    // observer, and the observer sees the whole command.
    let (pre_compensation, injected) = match g.scheme {
        Scheme::NonlinearObserver => {
            u += g.kd * friction_model;
            (0.0, friction_model)
        }
        Scheme::NonlinearAdaptive => {
            let v = friction_model / g.servo_gain_nm_v;
            u += v;
            (v, 0.0)
        }
        _ => (0.0, 0.0),
    };
    let applied = match nonlinear {
        Nonlinear::On => u.clamp(-g.servo_limit_v, g.servo_limit_v),
        Nonlinear::Off => u,
    };
    let xi = g.a * estimate + g.b * (applied - pre_compensation) + g.e * injected;
    // The integral stops while the amplifier is at its bound and the error would drive it
    // further (conditional integration), so that it does not wind up at break-away.
    let winding_up = applied != u && (u > applied) == (error_rad > 0.0);
    let integral = if g.scheme != Scheme::Integral {
        0.0
    } else if winding_up {
        x.integral
    } else {
        x.integral - g.dt_s * error_rad
    };
    if model_on && d.adapt {
        adapt(&mut adaptation, d, g.dt_s, r[1], estimate[5], lead);
    }
    let friction_estimate = disturbance + friction_model;
    (
        LqgState {
            xi,
            integral,
            adaptation,
        },
        LqgOutput {
            u_v: applied,
            position_error_m: error_rad * lead,
            velocity_estimate_m_s: estimate[3] * lead,
            disturbance_estimate_nm: estimate[5],
            residual_estimate_nm: residual,
            friction_model_nm: friction_model,
            friction_estimate_nm: friction_estimate,
            ms_plus_nm: adaptation.ms_plus_nm,
            ms_minus_nm: adaptation.ms_minus_nm,
            integral_m_s: integral * lead,
        },
    )
}

/// The friction model's output: the break-away torque of the reference's direction; at zero
/// reference speed that of the position error's sign (0 when the error is 0).
fn friction_model(a: &Adaptation, reference_speed: f64, error_rad: f64) -> f64 {
    let direction = if reference_speed != 0.0 {
        reference_speed.signum()
    } else if error_rad != 0.0 {
        error_rad.signum()
    } else {
        0.0
    };
    if direction > 0.0 {
        a.ms_plus_nm
    } else if direction < 0.0 {
        a.ms_minus_nm
    } else {
        0.0
    }
}

/// Fig. 18: while the reference speed is inside (−f, f), not zero and decreasing in
/// magnitude, low-pass the disturbance estimate; when the speed reaches zero (or changes
/// sign), add the lag's output to the break-away torque of that direction, and reset.
fn adapt(a: &mut Adaptation, d: &LqgDesign, dt_s: f64, speed: f64, disturbance_nm: f64, lead: f64) {
    let window = d.adapt_window_m_s / lead;
    let decelerating = speed.abs() < a.previous_speed.abs();
    let ended = a.flag != 0 && (speed == 0.0 || speed.signum() as i8 != a.flag);
    if ended {
        if a.flag > 0 {
            a.ms_plus_nm = (a.ms_plus_nm + a.filter_nm).max(0.0);
        } else {
            a.ms_minus_nm = (a.ms_minus_nm + a.filter_nm).min(0.0);
        }
        a.flag = 0;
        a.filter_nm = 0.0;
    } else if speed != 0.0 && speed.abs() < window {
        if decelerating {
            a.flag = speed.signum() as i8;
            let w = -(-dt_s / d.adapt_time_constant_s).exp_m1();
            a.filter_nm += (disturbance_nm - a.filter_nm) * w;
        } else if a.flag != 0 {
            // Accelerating again before standstill: no stop to learn from.
            a.flag = 0;
            a.filter_nm = 0.0;
        }
    }
    a.previous_speed = speed;
}

/// The compensator, linear part only, as a discrete system from the measurements
/// `[tacho_v, position_m]` to the command, with the observer fed by the compensator's own
/// output: the loop cut at the plant input (the study's LTR check).
pub fn compensator(g: &Gains, d: &LqgDesign) -> StateSpace {
    let n = NO + 1;
    let flatten = |x: &LqgState| {
        let mut v = x.xi.iter().copied().collect::<Vec<_>>();
        v.push(x.integral);
        v
    };
    let unflatten = |v: &[f64]| LqgState {
        xi: Vo::from_column_slice(&v[..NO]),
        integral: v[NO],
        adaptation: initial_state(d).adaptation,
    };
    let run = |state: &[f64], y: [f64; 2]| {
        let input = LqgInputs {
            tacho_v: y[0],
            position_m: y[1],
            reference: [0.0; 3],
        };
        let (next, out) = update(g, d, &unflatten(state), &input, Nonlinear::Off);
        (flatten(&next), out.u_v)
    };
    let mut a = Mat::zeros(n, n);
    let mut b = Mat::zeros(n, 2);
    let mut c = Mat::zeros(1, n);
    let mut dd = Mat::zeros(1, 2);
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        let (next, u) = run(&e, [0.0, 0.0]);
        a.set_column(j, &nalgebra::DVector::from_vec(next));
        c[(0, j)] = u;
    }
    for j in 0..2 {
        let mut y = [0.0; 2];
        y[j] = 1.0;
        let (next, u) = run(&vec![0.0; n], y);
        b.set_column(j, &nalgebra::DVector::from_vec(next));
        dd[(0, j)] = u;
    }
    StateSpace {
        a,
        b,
        c,
        d: dd,
        dt: Some(g.dt_s),
    }
}

/// Open loops at the plant input, `L = −K(z)·P(z)`: with the LQG compensator, and with the
/// LQR alone (every state measured), for Bode plots and margins.
pub fn loops_at_input(g: &Gains, d: &LqgDesign) -> Result<(StateSpace, StateSpace), ControlError> {
    let (ap, bp, _, cp) = &g.plant;
    let plant = StateSpace {
        a: ap.clone(),
        b: bp.clone(),
        c: cp.clone(),
        d: Mat::zeros(2, 1),
        dt: Some(g.dt_s),
    };
    // K·P, negated; the plant is strictly proper, so only C changes sign.
    let mut lqg = series(&plant, &compensator(g, d))?;
    lqg.c = -lqg.c;
    // The LQR loop: K·(zI − A)⁻¹·B, with the integrator for the integral scheme.
    let lqr = if g.scheme == Scheme::Integral {
        let mut a6 = Mat::zeros(6, 6);
        a6.view_mut((0, 0), (5, 5)).copy_from(ap);
        a6[(5, 2)] = g.dt_s;
        a6[(5, 5)] = 1.0;
        let mut b6 = Mat::zeros(6, 1);
        b6.view_mut((0, 0), (5, 1)).copy_from(bp);
        let mut k6 = Mat::zeros(1, 6);
        for i in 0..5 {
            k6[(0, i)] = g.kx[i];
        }
        k6[(0, 5)] = g.ki;
        StateSpace {
            a: a6,
            b: b6,
            c: k6,
            d: Mat::zeros(1, 1),
            dt: Some(g.dt_s),
        }
    } else {
        StateSpace {
            a: ap.clone(),
            b: bp.clone(),
            c: Mat::from_row_slice(1, 5, &g.kx),
            d: Mat::zeros(1, 1),
            dt: Some(g.dt_s),
        }
    };
    Ok((lqr, lqg))
}

/// What `hil set` may change in a running LQG controller: the weights redesign the regulator
/// and the estimator (a Riccati solution at the tick boundary), the estimates carry on.
pub const PARAMETERS: [Tunable<LqgDesign>; 5] = [
    positive("position_sd_m", "m", 1.0, |d| &mut d.position_sd_m),
    positive("control_sd_v", "V", 100.0, |d| &mut d.control_sd_v),
    within("residual_gain", "", 0.0, 2.0, |d| &mut d.residual_gain),
    positive("adapt_window_m_s", "m/s", 1.0, |d| &mut d.adapt_window_m_s),
    positive("adapt_time_constant_s", "s", 100.0, |d| {
        &mut d.adapt_time_constant_s
    }),
];

/// The controller of the loop.
pub struct Lqg {
    gains: Gains,
    design: LqgDesign,
    /// What a redesign needs besides the design.
    scheme: Scheme,
    rig: PositioningNominal,
    dt_s: f64,
    state: LqgState,
    tacho_index: usize,
    position_index: usize,
    reference_index: [usize; 3],
}

impl Lqg {
    pub fn new(
        scheme: Scheme,
        design: LqgDesign,
        rig: &PositioningNominal,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Lqg, ControllerError> {
        let gains = Gains::design(scheme, rig, &design, dt_s)?;
        let err = |e: hil_contract::layout::MissingSignal| ControllerError(e.to_string());
        Ok(Lqg {
            tacho_index: sensor.require("sensor", "tacho_v").map_err(err)?,
            position_index: sensor.require("sensor", "position_m").map_err(err)?,
            reference_index: [
                reference.require("reference", "position_m").map_err(err)?,
                reference
                    .require("reference", "velocity_m_s")
                    .map_err(err)?,
                reference
                    .require("reference", "acceleration_m_s2")
                    .map_err(err)?,
            ],
            state: initial_state(&design),
            gains,
            design,
            scheme,
            rig: rig.clone(),
            dt_s,
        })
    }

    pub fn gains(&self) -> &Gains {
        &self.gains
    }
}

impl crate::Controller for Lqg {
    fn update(&mut self, _tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]) {
        let input = LqgInputs {
            tacho_v: sensor[self.tacho_index],
            position_m: sensor[self.position_index],
            reference: self.reference_index.map(|i| reference[i]),
        };
        let (state, o) = update(
            &self.gains,
            &self.design,
            &self.state,
            &input,
            Nonlinear::On,
        );
        self.state = state;
        command[..COMMAND_SIGNALS.len()].copy_from_slice(&[
            o.u_v,
            o.position_error_m,
            o.velocity_estimate_m_s,
            o.disturbance_estimate_nm,
            o.residual_estimate_nm,
            o.friction_model_nm,
            o.friction_estimate_nm,
            o.ms_plus_nm,
            o.ms_minus_nm,
            o.integral_m_s,
        ]);
    }

    fn set_parameter(&mut self, index: usize, value: f64) -> Result<f64, ParameterError> {
        let (design, old) = parameters::changed(&PARAMETERS, &self.design, index, value)?;
        let spec = PARAMETERS[index].spec;
        let refused = |e: ControllerError| ParameterError::Refused {
            name: spec.name,
            value,
            reason: e.0,
        };
        design.validate().map_err(refused)?;
        self.gains = Gains::design(self.scheme, &self.rig, &design, self.dt_s).map_err(refused)?;
        self.design = design;
        Ok(old)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_rig::positioning::RATE_HZ;

    const DT: f64 = 1.0 / RATE_HZ;

    /// The design model in closed loop with the compensator, no friction and no noise:
    /// `w` is a load torque, `reference(k)` the carriage profile. Returns the position errors.
    fn linear_loop(
        scheme: Scheme,
        design: &LqgDesign,
        ticks: usize,
        w: f64,
        reference: impl Fn(usize) -> [f64; 3],
    ) -> Vec<f64> {
        let rig = PositioningNominal::default();
        let g = Gains::design(scheme, &rig, design, DT).unwrap();
        let (a, b, bw, c) = g.plant.clone();
        let mut x = nalgebra::DVector::zeros(5);
        let mut state = initial_state(design);
        let mut errors = Vec::new();
        for k in 0..ticks {
            let y = &c * &x;
            let input = LqgInputs {
                tacho_v: y[0],
                position_m: y[1],
                reference: reference(k),
            };
            let (next, out) = update(&g, design, &state, &input, Nonlinear::Off);
            errors.push(out.position_error_m);
            state = next;
            x = &a * &x + &b * out.u_v + &bw * w;
        }
        errors
    }

    fn parabola(k: usize) -> [f64; 3] {
        let t = k as f64 * DT;
        let a = 0.05;
        [0.5 * a * t * t, a * t, a]
    }

    #[test]
    fn reference_feedforward_tracks_a_parabola_without_steady_state_error() {
        for scheme in [Scheme::Lqg, Scheme::Integral, Scheme::DisturbanceFf] {
            let e = linear_loop(scheme, &LqgDesign::default(), 20_000, 0.0, parabola);
            let late = e[15_000..].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            // The carriage is 10 m along a parabola by then: the error is rounding.
            assert!(late < 1e-9, "{scheme:?}: {late:e}");
        }
    }

    #[test]
    fn a_constant_load_torque_is_rejected_by_the_disturbance_and_integral_schemes_only() {
        let rest = |_| [0.0; 3];
        let w = 0.03;
        let final_error = |s| {
            linear_loop(s, &LqgDesign::default(), 30_000, w, rest)
                .last()
                .copied()
                .unwrap()
        };
        let plain = final_error(Scheme::Lqg);
        assert!(plain.abs() > 1e-7, "plain LQG keeps an offset: {plain:e}");
        for scheme in [
            Scheme::Integral,
            Scheme::DisturbanceFf,
            Scheme::ResidualPlusFf,
        ] {
            let e = final_error(scheme);
            assert!(e.abs() < 1e-10, "{scheme:?}: {e:e}");
        }
    }

    #[test]
    fn the_residual_filter_recovers_a_constant_disturbance() {
        // Alone (C10) the residual filter's estimate converges to the torque itself.
        let design = LqgDesign::default();
        let rig = PositioningNominal::default();
        let g = Gains::design(Scheme::Residual, &rig, &design, DT).unwrap();
        let (a, b, bw, c) = g.plant.clone();
        let mut x = nalgebra::DVector::zeros(5);
        let mut state = initial_state(&design);
        let w = 0.02;
        let mut estimate = 0.0;
        for _ in 0..40_000 {
            let y = &c * &x;
            let input = LqgInputs {
                tacho_v: y[0],
                position_m: y[1],
                reference: [0.0; 3],
            };
            let (next, out) = update(&g, &design, &state, &input, Nonlinear::Off);
            estimate = out.residual_estimate_nm;
            state = next;
            x = &a * &x + &b * out.u_v + &bw * w;
        }
        assert!((estimate - w).abs() < 1e-6 * w, "{estimate} vs {w}");
    }

    #[test]
    fn the_compensator_matrices_reproduce_the_running_controller() {
        let design = LqgDesign::default();
        let rig = PositioningNominal::default();
        for scheme in [Scheme::Integral, Scheme::ResidualPlusFf] {
            let g = Gains::design(scheme, &rig, &design, DT).unwrap();
            let k = compensator(&g, &design);
            let mut s = nalgebra::DVector::zeros(k.states());
            let mut state = initial_state(&design);
            for i in 0..200 {
                let y = [
                    (i as f64 * 0.37).sin() * 0.1,
                    (i as f64 * 0.11).cos() * 1e-5,
                ];
                let yv = nalgebra::DVector::from_column_slice(&y);
                let u_matrix = (&k.c * &s + &k.d * &yv)[0];
                s = &k.a * &s + &k.b * &yv;
                let input = LqgInputs {
                    tacho_v: y[0],
                    position_m: y[1],
                    reference: [0.0; 3],
                };
                let (next, out) = update(&g, &design, &state, &input, Nonlinear::Off);
                state = next;
                assert!(
                    (u_matrix - out.u_v).abs() <= 1e-9 * out.u_v.abs().max(1.0),
                    "{scheme:?} tick {i}: {u_matrix} vs {}",
                    out.u_v
                );
            }
        }
    }

    #[test]
    fn the_loop_transfer_at_the_plant_input_is_recovered_near_crossover() {
        let design = LqgDesign::default();
        let g = Gains::design(
            Scheme::DisturbanceFf,
            &PositioningNominal::default(),
            &design,
            DT,
        )
        .unwrap();
        let (lqr, lqg) = loops_at_input(&g, &design).unwrap();
        let m_lqr = hil_control::margin(&lqr).unwrap();
        let m_lqg = hil_control::margin(&lqg).unwrap();
        let wc = m_lqr.gain_crossover;
        let at = |sys: &StateSpace, w: f64| sys.freqresp(w).unwrap()[(0, 0)].norm();
        let gap_db = 20.0 * (at(&lqg, wc) / at(&lqr, wc)).log10();
        assert!(gap_db.abs() < 3.0, "gap at crossover {gap_db} dB");
        assert!(m_lqg.phase_deg > 30.0, "{m_lqg:?}");
    }

    fn window_design() -> LqgDesign {
        LqgDesign {
            adapt_window_m_s: 0.02,
            adapt_time_constant_s: 0.01,
            ..LqgDesign::default()
        }
    }

    #[test]
    fn break_away_adapts_only_while_decelerating_inside_the_window_and_updates_at_standstill() {
        let d = window_design();
        let lead = PositioningNominal::default().lead_m_rad;
        let window = d.adapt_window_m_s / lead;
        let mut a = initial_state(&d).adaptation;
        let start = a.ms_plus_nm;
        // Accelerating through the window: nothing is filtered.
        for k in 1..100 {
            adapt(&mut a, &d, DT, window * k as f64 / 100.0, 0.005, lead);
        }
        assert_eq!((a.flag, a.filter_nm), (0, 0.0));
        // Decelerating inside the window: filtered, but M_s+ unchanged until standstill.
        for k in (1..100).rev() {
            adapt(&mut a, &d, DT, window * k as f64 / 100.0, 0.005, lead);
        }
        assert_eq!(a.flag, 1);
        assert!(a.filter_nm > 0.0 && a.filter_nm < 0.005);
        assert_eq!(a.ms_plus_nm, start);
        let filtered = a.filter_nm;
        adapt(&mut a, &d, DT, 0.0, 0.005, lead);
        assert_eq!(a.ms_plus_nm, start + filtered);
        assert_eq!((a.flag, a.filter_nm), (0, 0.0));
        assert_eq!(a.ms_minus_nm, d.initial_ms_minus_nm);
    }

    #[test]
    fn the_integral_does_not_wind_up_at_the_amplifier_bound() {
        let design = LqgDesign::default();
        let g = Gains::design(
            Scheme::Integral,
            &PositioningNominal::default(),
            &design,
            DT,
        )
        .unwrap();
        let state = initial_state(&design);
        // A reference 1 mm ahead saturates the amplifier: the integral holds.
        let input = LqgInputs {
            tacho_v: 0.0,
            position_m: 0.0,
            reference: [1e-3, 0.0, 0.0],
        };
        let (next, out) = update(&g, &design, &state, &input, Nonlinear::On);
        assert_eq!(out.u_v, g.servo_limit_v);
        assert_eq!(next.integral, state.integral);
        // The linear analysis has no bound, and integrates.
        let (linear, _) = update(&g, &design, &state, &input, Nonlinear::Off);
        assert!(linear.integral < state.integral);
    }

    #[test]
    fn a_deceleration_that_does_not_end_at_standstill_teaches_nothing() {
        let d = window_design();
        let lead = PositioningNominal::default().lead_m_rad;
        let window = d.adapt_window_m_s / lead;
        let mut a = initial_state(&d).adaptation;
        for k in (50..100).rev() {
            adapt(&mut a, &d, DT, window * k as f64 / 100.0, 0.005, lead);
        }
        assert_eq!(a.flag, 1);
        for k in 50..100 {
            adapt(&mut a, &d, DT, window * k as f64 / 100.0, 0.005, lead);
        }
        assert_eq!((a.flag, a.filter_nm), (0, 0.0));
        adapt(&mut a, &d, DT, 0.0, 0.005, lead);
        assert_eq!(a.ms_plus_nm, d.initial_ms_plus_nm);
    }

    #[test]
    fn friction_model_follows_the_reference_then_the_error_at_standstill() {
        let a = initial_state(&LqgDesign::default()).adaptation;
        assert_eq!(friction_model(&a, 1.0, -1.0), a.ms_plus_nm);
        assert_eq!(friction_model(&a, -1.0, 1.0), a.ms_minus_nm);
        assert_eq!(friction_model(&a, 0.0, 1e-3), a.ms_plus_nm);
        assert_eq!(friction_model(&a, 0.0, -1e-3), a.ms_minus_nm);
        assert_eq!(friction_model(&a, 0.0, 0.0), 0.0);
    }

    #[test]
    fn a_weight_changed_at_run_time_redesigns_and_keeps_the_estimates() {
        use crate::Controller;
        let layout_s = Layout::new(["tacho_v", "position_m"]);
        let layout_r = Layout::new(["position_m", "velocity_m_s", "acceleration_m_s2"]);
        let build = || {
            Lqg::new(
                Scheme::NonlinearObserver,
                LqgDesign::default(),
                &PositioningNominal::default(),
                &layout_s,
                &layout_r,
                DT,
            )
            .unwrap()
        };
        let (mut a, mut b, mut c) = (build(), build(), build());
        let (mut ua, mut ub, mut uc) = ([0.0; 16], [0.0; 16], [0.0; 16]);
        for k in 0..400u64 {
            if k == 200 {
                // The same value again: the redesign is deterministic and the state stays.
                assert_eq!(b.set_parameter(2, 1.0), Ok(1.0));
                assert_eq!(c.set_parameter(0, 4.0e-5), Ok(2.0e-5));
            }
            let t = k as f64 * DT;
            // Close to the reference, so that the command stays inside ±10 V.
            let sensor = [0.0, 1e-6 * (t * 30.0).sin()];
            let reference = [0.0, 0.0, 0.0];
            a.update(k, &sensor, &reference, &mut ua);
            b.update(k, &sensor, &reference, &mut ub);
            c.update(k, &sensor, &reference, &mut uc);
            assert_eq!(ua, ub, "tick {k}");
            if k < 200 {
                assert_eq!(ua, uc, "tick {k}: nothing changes before the change");
            }
        }
        assert!(ua[0].abs() < 10.0, "unsaturated: {}", ua[0]);
        assert_ne!(ua[0], uc[0], "another position weight commands otherwise");
        assert!(c.set_parameter(1, 0.0).is_err());
    }
}
