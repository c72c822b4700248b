//! Control design in the vocabulary of python-control: state-space systems, zero-order-hold
//! discretisation, LQR and LQE in continuous and discrete time, controllability and
//! observability, frequency response and stability margins.
//!
//! The Riccati equations, for which no maintained crate exists on nalgebra 0.35, are solved by
//! methods that need no ordered Schur form: the discrete one by the structured doubling
//! algorithm (Chu, Fan, Lin 2005), the continuous one by the matrix sign function of the
//! Hamiltonian with determinant scaling (Roberts 1971; Byers 1987). Both converge
//! quadratically when the stabilising solution exists, and fail with an error (never a wrong
//! answer) when it does not.

pub use nalgebra::Complex;
use nalgebra::{DMatrix, DVector};

pub type Mat = DMatrix<f64>;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ControlError {
    #[error("{what}: expected {expected}, got {got}")]
    Dimensions {
        what: &'static str,
        expected: String,
        got: String,
    },
    #[error("{0} is singular")]
    Singular(&'static str),
    #[error("{0} did not converge: the stabilising solution does not exist or is ill-conditioned")]
    NoConvergence(&'static str),
    #[error("{0}")]
    Invalid(String),
}

fn dims(m: &Mat) -> String {
    format!("{}x{}", m.nrows(), m.ncols())
}

fn expect(what: &'static str, m: &Mat, rows: usize, cols: usize) -> Result<(), ControlError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(ControlError::Dimensions {
            what,
            expected: format!("{rows}x{cols}"),
            got: dims(m),
        })
    }
}

/// `x' = A x + B u, y = C x + D u` (continuous), or `x[k+1] = A x[k] + B u[k]` with sample
/// time `dt` (discrete).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: Mat,
    pub b: Mat,
    pub c: Mat,
    pub d: Mat,
    /// `None`: continuous time.
    pub dt: Option<f64>,
}

/// A continuous-time system, its matrices checked for consistent sizes.
pub fn ss(a: Mat, b: Mat, c: Mat, d: Mat) -> Result<StateSpace, ControlError> {
    let n = a.nrows();
    expect("A", &a, n, n)?;
    expect("B", &b, n, b.ncols())?;
    expect("C", &c, c.nrows(), n)?;
    expect("D", &d, c.nrows(), b.ncols())?;
    Ok(StateSpace {
        a,
        b,
        c,
        d,
        dt: None,
    })
}

impl StateSpace {
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    pub fn inputs(&self) -> usize {
        self.b.ncols()
    }

    pub fn outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Eigenvalues of A.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        eigenvalues(&self.a)
    }

    /// Frequency response at `omega` rad/s: `C (sI - A)^-1 B + D` with `s = jω`, or
    /// `z = e^{jωdt}` for a discrete system.
    pub fn freqresp(&self, omega: f64) -> Result<DMatrix<Complex<f64>>, ControlError> {
        let s = match self.dt {
            None => Complex::new(0.0, omega),
            Some(dt) => Complex::from_polar(1.0, omega * dt),
        };
        let n = self.states();
        let to_c = |m: &Mat| m.map(|x| Complex::new(x, 0.0));
        let si_a = DMatrix::<Complex<f64>>::identity(n, n) * s - to_c(&self.a);
        let x = si_a
            .lu()
            .solve(&to_c(&self.b))
            .ok_or(ControlError::Singular("sI - A at a pole"))?;
        Ok(to_c(&self.c) * x + to_c(&self.d))
    }
}

/// Zero-order-hold discretisation with sample time `dt`: `[Ad Bd; 0 I] = exp([A B; 0 0] dt)`.
pub fn c2d(sys: &StateSpace, dt: f64) -> Result<StateSpace, ControlError> {
    if sys.dt.is_some() {
        return Err(ControlError::Invalid("c2d of a discrete system".into()));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(ControlError::Invalid(format!(
            "sample time {dt}: must be positive"
        )));
    }
    let (n, m) = (sys.states(), sys.inputs());
    let mut big = Mat::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(&sys.a * dt));
    big.view_mut((0, n), (n, m)).copy_from(&(&sys.b * dt));
    let e = big.exp();
    Ok(StateSpace {
        a: e.view((0, 0), (n, n)).into_owned(),
        b: e.view((0, n), (n, m)).into_owned(),
        c: sys.c.clone(),
        d: sys.d.clone(),
        dt: Some(dt),
    })
}

fn same_timebase(sys1: &StateSpace, sys2: &StateSpace) -> Result<Option<f64>, ControlError> {
    if sys1.dt != sys2.dt {
        return Err(ControlError::Invalid(format!(
            "systems of different timebases: {:?} and {:?}",
            sys1.dt, sys2.dt
        )));
    }
    Ok(sys1.dt)
}

/// `sys2 · sys1`: the output of `sys1` drives `sys2` (python-control's `series(sys1, sys2)`),
/// states `[x1; x2]`: `A = [A1 0; B2·C1 A2]`, `B = [B1; B2·D1]`, `C = [D2·C1 C2]`,
/// `D = D2·D1`.
pub fn series(sys1: &StateSpace, sys2: &StateSpace) -> Result<StateSpace, ControlError> {
    let dt = same_timebase(sys1, sys2)?;
    expect("series: sys2's B", &sys2.b, sys2.states(), sys1.outputs())?;
    let (n1, n2) = (sys1.states(), sys2.states());
    let mut a = Mat::zeros(n1 + n2, n1 + n2);
    a.view_mut((0, 0), (n1, n1)).copy_from(&sys1.a);
    a.view_mut((n1, 0), (n2, n1))
        .copy_from(&(&sys2.b * &sys1.c));
    a.view_mut((n1, n1), (n2, n2)).copy_from(&sys2.a);
    let mut b = Mat::zeros(n1 + n2, sys1.inputs());
    b.view_mut((0, 0), (n1, sys1.inputs())).copy_from(&sys1.b);
    b.view_mut((n1, 0), (n2, sys1.inputs()))
        .copy_from(&(&sys2.b * &sys1.d));
    let mut c = Mat::zeros(sys2.outputs(), n1 + n2);
    c.view_mut((0, 0), (sys2.outputs(), n1))
        .copy_from(&(&sys2.d * &sys1.c));
    c.view_mut((0, n1), (sys2.outputs(), n2)).copy_from(&sys2.c);
    Ok(StateSpace {
        a,
        b,
        c,
        d: &sys2.d * &sys1.d,
        dt,
    })
}

/// `sys1` with `sys2` in its feedback path, `u1 = u + sign·y2`, `u2 = y1` (python-control's
/// `feedback(sys1, sys2, sign)`; `sign = −1` is negative feedback), states `[x1; x2]`.
pub fn feedback(
    sys1: &StateSpace,
    sys2: &StateSpace,
    sign: f64,
) -> Result<StateSpace, ControlError> {
    let dt = same_timebase(sys1, sys2)?;
    expect("feedback: sys2's B", &sys2.b, sys2.states(), sys1.outputs())?;
    expect("feedback: sys2's C", &sys2.c, sys1.inputs(), sys2.states())?;
    let (a1, b1, c1, d1) = (&sys1.a, &sys1.b, &sys1.c, &sys1.d);
    let (a2, b2, c2, d2) = (&sys2.a, &sys2.b, &sys2.c, &sys2.d);
    let (m, p) = (sys1.inputs(), sys1.outputs());
    let f = Mat::identity(m, m) - d2 * d1 * sign;
    let e = f.try_inverse().ok_or(ControlError::Singular(
        "I − sign·D2·D1 of the feedback loop",
    ))?;
    let t1 = Mat::identity(p, p) + d1 * &e * d2 * sign;
    let t2 = Mat::identity(m, m) + &e * d2 * d1 * sign;
    let (n1, n2) = (sys1.states(), sys2.states());
    let mut a = Mat::zeros(n1 + n2, n1 + n2);
    a.view_mut((0, 0), (n1, n1))
        .copy_from(&(a1 + b1 * &e * d2 * c1 * sign));
    a.view_mut((0, n1), (n1, n2))
        .copy_from(&(b1 * &e * c2 * sign));
    a.view_mut((n1, 0), (n2, n1)).copy_from(&(b2 * &t1 * c1));
    a.view_mut((n1, n1), (n2, n2))
        .copy_from(&(a2 + b2 * d1 * &e * c2 * sign));
    let mut b = Mat::zeros(n1 + n2, m);
    b.view_mut((0, 0), (n1, m)).copy_from(&(b1 * &t2));
    b.view_mut((n1, 0), (n2, m)).copy_from(&(b2 * d1 * &t2));
    let mut c = Mat::zeros(p, n1 + n2);
    c.view_mut((0, 0), (p, n1)).copy_from(&(&t1 * c1));
    c.view_mut((0, n1), (p, n2))
        .copy_from(&(d1 * &e * c2 * sign));
    Ok(StateSpace {
        a,
        b,
        c,
        d: d1 * &t2,
        dt,
    })
}

/// The solution of the regulator equations.
#[derive(Debug, Clone, PartialEq)]
pub struct Regulator {
    /// Π: the state that keeps the tracked output on the exosystem's, per exosystem state.
    pub pi: Mat,
    /// Γ: the input that holds it there.
    pub gamma: Mat,
}

/// The regulator equations of output regulation (Francis 1977), single input:
/// `A·Π + B·Γ + W = Π·S` with `T·Π = Y`, for an exosystem `ẇ = S·w` (or `w[k+1] = S·w[k]` with
/// discrete `A`, `B`) that acts on the plant through `W`, and a tracked output `T·x` that must
/// follow `Y·w`. With any stabilising `K`, `u = −K·x + (K·Π + Γ)·w` then tracks (or rejects)
/// the exosystem's signals without steady-state error.
pub fn regulator(
    a: &Mat,
    b: &Mat,
    w: &Mat,
    s: &Mat,
    t: &Mat,
    y: &Mat,
) -> Result<Regulator, ControlError> {
    let (n, q) = (a.nrows(), s.nrows());
    expect("regulator: A", a, n, n)?;
    expect("regulator: B", b, n, 1)?;
    expect("regulator: W", w, n, q)?;
    expect("regulator: S", s, q, q)?;
    expect("regulator: T", t, 1, n)?;
    expect("regulator: Y", y, 1, q)?;
    let unknowns = n * q + q;
    let mut lhs = Mat::zeros(unknowns, unknowns);
    let mut rhs = DMatrix::zeros(unknowns, 1);
    // Row blocks: (A Π − Π S + B Γ)[:, j] = −W[:, j]; then T Π[:, j] = Y[j].
    for j in 0..q {
        for i in 0..n {
            let row = j * n + i;
            for k in 0..n {
                lhs[(row, j * n + k)] += a[(i, k)];
            }
            for l in 0..q {
                lhs[(row, l * n + i)] -= s[(l, j)];
            }
            lhs[(row, n * q + j)] += b[(i, 0)];
            rhs[(row, 0)] = -w[(i, j)];
        }
        let row = n * q + j;
        for k in 0..n {
            lhs[(row, j * n + k)] = t[(0, k)];
        }
        rhs[(row, 0)] = y[(0, j)];
    }
    let x = lhs
        .lu()
        .solve(&rhs)
        .ok_or(ControlError::Singular("the regulator equations' matrix"))?;
    Ok(Regulator {
        pi: Mat::from_fn(n, q, |i, j| x[(j * n + i, 0)]),
        gamma: Mat::from_fn(1, q, |_, j| x[(n * q + j, 0)]),
    })
}

/// `[B, AB, …, A^{n-1}B]`.
pub fn ctrb(a: &Mat, b: &Mat) -> Mat {
    let n = a.nrows();
    let mut blocks = Vec::with_capacity(n);
    let mut block = b.clone();
    for _ in 0..n {
        blocks.push(block.clone());
        block = a * block;
    }
    Mat::from_columns(
        &blocks
            .iter()
            .flat_map(|m| m.column_iter().map(|c| c.into_owned()))
            .collect::<Vec<_>>(),
    )
}

/// `[C; CA; …; CA^{n-1}]`.
pub fn obsv(a: &Mat, c: &Mat) -> Mat {
    ctrb(&a.transpose(), &c.transpose()).transpose()
}

/// Numerical rank (singular values above `max(rows, cols) · σ_max · ε`).
pub fn rank(m: &Mat) -> usize {
    let sv = m.clone().svd(false, false).singular_values;
    let max = sv.iter().cloned().fold(0.0, f64::max);
    let tol = m.nrows().max(m.ncols()) as f64 * max * f64::EPSILON;
    sv.iter().filter(|&&s| s > tol).count()
}

pub fn eigenvalues(a: &Mat) -> Vec<Complex<f64>> {
    let ev = a.clone().complex_eigenvalues();
    let mut v: Vec<Complex<f64>> = ev.iter().cloned().collect();
    v.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    v
}

fn inverse(m: Mat, what: &'static str) -> Result<Mat, ControlError> {
    m.try_inverse().ok_or(ControlError::Singular(what))
}

fn riccati_inputs(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<(usize, usize), ControlError> {
    let n = a.nrows();
    let m = b.ncols();
    expect("A", a, n, n)?;
    expect("B", b, n, m)?;
    expect("Q", q, n, n)?;
    expect("R", r, m, m)?;
    Ok((n, m))
}

fn symmetric(x: Mat) -> Mat {
    (&x + x.transpose()) * 0.5
}

/// The stabilising solution X of `A'XA - X - A'XB (B'XB + R)^-1 B'XA + Q = 0`.
pub fn dare(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Mat, ControlError> {
    let (n, _) = riccati_inputs(a, b, q, r)?;
    let r_inv = inverse(r.clone(), "R")?;
    let mut ak = a.clone();
    let mut gk = b * r_inv * b.transpose();
    let mut hk = q.clone();
    let eye = Mat::identity(n, n);
    for _ in 0..100 {
        let w = inverse(&eye + &gk * &hk, "I + G H (doubling step)")?;
        let a_w = &ak * &w;
        let a_next = &a_w * &ak;
        let g_next = &gk + &a_w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        let change = (&h_next - &hk).norm();
        let scale = h_next.norm().max(1.0);
        ak = a_next;
        gk = symmetric(g_next);
        hk = symmetric(h_next);
        if !hk.iter().all(|x| x.is_finite()) {
            break;
        }
        if change <= 1e-13 * scale {
            return stabilising(hk, |x| {
                let k = (r + b.transpose() * x * b).try_inverse()? * b.transpose() * x * a;
                Some(eigenvalues(&(a - b * k)).iter().all(|p| p.norm() < 1.0))
            });
        }
    }
    Err(ControlError::NoConvergence("DARE (structured doubling)"))
}

/// The solution if it stabilises the closed loop; the iterations also converge to other
/// solutions when a mode cannot be stabilised, and those must not be returned.
fn stabilising(x: Mat, stable: impl Fn(&Mat) -> Option<bool>) -> Result<Mat, ControlError> {
    if x.iter().all(|v| v.is_finite()) && stable(&x) == Some(true) {
        Ok(x)
    } else {
        Err(ControlError::Invalid(
            "no stabilising solution: a mode outside the stable region cannot be reached or \
             seen"
                .into(),
        ))
    }
}

/// The stabilising solution X of `A'X + XA - XB R^-1 B'X + Q = 0`.
pub fn care(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Mat, ControlError> {
    let (n, _) = riccati_inputs(a, b, q, r)?;
    let r_inv = inverse(r.clone(), "R")?;
    let g = b * r_inv * b.transpose();
    let mut h = Mat::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    // Newton's iteration for sign(H), scaled by |det|^(1/2n) so that it converges in a few
    // steps whatever the spread of the eigenvalues.
    let mut z = h;
    let mut converged = false;
    for _ in 0..100 {
        let z_inv = inverse(
            z.clone(),
            "the Hamiltonian (eigenvalue on the imaginary axis)",
        )?;
        let det = z.determinant().abs();
        let c = if det.is_finite() && det > 0.0 {
            det.powf(1.0 / (2 * n) as f64)
        } else {
            1.0
        };
        let next = (&z / c + &z_inv * c) * 0.5;
        let change = (&next - &z).norm();
        let scale = next.norm();
        z = next;
        if change <= 1e-12 * scale {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(ControlError::NoConvergence("CARE (matrix sign function)"));
    }
    // [W12; W22 + I] X = -[W11 + I; W21], solved in the least-squares sense.
    let eye = Mat::identity(n, n);
    let mut lhs = Mat::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = Mat::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let x = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|_| ControlError::NoConvergence("CARE (invariant subspace)"))?;
    stabilising(symmetric(x), |x| {
        Some(eigenvalues(&(a - &g * x)).iter().all(|p| p.re < 0.0))
    })
}

/// A linear-quadratic regulator: `u = -K x`, the Riccati solution and the closed loop's poles.
#[derive(Debug, Clone)]
pub struct Lqr {
    pub k: Mat,
    pub s: Mat,
    pub poles: Vec<Complex<f64>>,
}

/// Continuous LQR: minimises `∫ x'Qx + u'Ru`.
pub fn lqr(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Lqr, ControlError> {
    let s = care(a, b, q, r)?;
    let k = inverse(r.clone(), "R")? * b.transpose() * &s;
    let poles = eigenvalues(&(a - b * &k));
    Ok(Lqr { k, s, poles })
}

/// Discrete LQR: minimises `Σ x'Qx + u'Ru`.
pub fn dlqr(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Lqr, ControlError> {
    let s = dare(a, b, q, r)?;
    let k = inverse(r + b.transpose() * &s * b, "R + B'SB")? * b.transpose() * &s * a;
    let poles = eigenvalues(&(a - b * &k));
    Ok(Lqr { k, s, poles })
}

/// A steady-state Kalman filter for `x' = Ax + Bu + Gw, y = Cx + v`, with `E[ww'] = Qn`,
/// `E[vv'] = Rn`.
#[derive(Debug, Clone)]
pub struct Lqe {
    /// Continuous: the observer gain `L`. Discrete: the innovation gain `M` of MATLAB's
    /// `dlqe`, `x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1])`.
    pub l: Mat,
    /// Error covariance (discrete: before the measurement update).
    pub p: Mat,
    /// Estimator poles: `eig(A - LC)`, discrete `eig(A - AMC)`.
    pub poles: Vec<Complex<f64>>,
}

fn lqe_inputs(a: &Mat, g: &Mat, c: &Mat, qn: &Mat, rn: &Mat) -> Result<(Mat, Mat), ControlError> {
    let n = a.nrows();
    expect("G", g, n, g.ncols())?;
    expect("C", c, c.nrows(), n)?;
    expect("Qn", qn, g.ncols(), g.ncols())?;
    expect("Rn", rn, c.nrows(), c.nrows())?;
    Ok((a.transpose(), g * qn * g.transpose()))
}

pub fn lqe(a: &Mat, g: &Mat, c: &Mat, qn: &Mat, rn: &Mat) -> Result<Lqe, ControlError> {
    let (at, gqg) = lqe_inputs(a, g, c, qn, rn)?;
    let p = care(&at, &c.transpose(), &gqg, rn)?;
    let l = &p * c.transpose() * inverse(rn.clone(), "Rn")?;
    let poles = eigenvalues(&(a - &l * c));
    Ok(Lqe { l, p, poles })
}

pub fn dlqe(a: &Mat, g: &Mat, c: &Mat, qn: &Mat, rn: &Mat) -> Result<Lqe, ControlError> {
    let (at, gqg) = lqe_inputs(a, g, c, qn, rn)?;
    let p = dare(&at, &c.transpose(), &gqg, rn)?;
    let l = &p * c.transpose() * inverse(c * &p * c.transpose() + rn, "C P C' + Rn")?;
    let poles = eigenvalues(&(a - a * &l * c));
    Ok(Lqe { l, p, poles })
}

/// Magnitude (absolute) and phase (degrees, unwrapped from the first frequency) of a SISO
/// system at each frequency.
pub fn bode(sys: &StateSpace, omegas: &[f64]) -> Result<Vec<(f64, f64)>, ControlError> {
    if sys.inputs() != 1 || sys.outputs() != 1 {
        return Err(ControlError::Invalid(format!(
            "bode of a {}x{} system: needs one input and one output",
            sys.outputs(),
            sys.inputs()
        )));
    }
    let mut out = Vec::with_capacity(omegas.len());
    let mut last: Option<f64> = None;
    for &w in omegas {
        let h = sys.freqresp(w)?[(0, 0)];
        let mut phase = h.arg().to_degrees();
        if let Some(prev) = last {
            phase += 360.0 * ((prev - phase) / 360.0).round();
        }
        last = Some(phase);
        out.push((h.norm(), phase));
    }
    Ok(out)
}

/// Gain margin (absolute), phase margin (degrees) and their crossover frequencies (rad/s) of
/// a SISO open loop, as MATLAB's `margin`: the smallest margins over all crossovers; `inf`
/// when a crossover does not exist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    pub gain: f64,
    pub phase_deg: f64,
    pub phase_crossover: f64,
    pub gain_crossover: f64,
}

pub fn margin(sys: &StateSpace) -> Result<Margins, ControlError> {
    let top = match sys.dt {
        Some(dt) => std::f64::consts::PI / dt,
        None => 1e6,
    };
    let omegas: Vec<f64> = (0..=6000)
        .map(|i| 1e-4 * (top / 1e-4).powf(i as f64 / 6000.0))
        .collect();
    let resp = bode(sys, &omegas)?;
    let at = |w: f64, last: f64| -> Result<(f64, f64), ControlError> {
        let h = sys.freqresp(w)?[(0, 0)];
        let mut p = h.arg().to_degrees();
        p += 360.0 * ((last - p) / 360.0).round();
        Ok((h.norm(), p))
    };
    let mut result = Margins {
        gain: f64::INFINITY,
        phase_deg: f64::INFINITY,
        phase_crossover: f64::NAN,
        gain_crossover: f64::NAN,
    };
    for i in 1..omegas.len() {
        let (m0, p0) = resp[i - 1];
        let (m1, p1) = resp[i];
        // Phase crossover: the phase passes an odd multiple of -180°.
        let k = ((p0 + 180.0) / 360.0).floor();
        let target = -180.0 + 360.0 * k;
        if (p0 - target) * (p1 - target) <= 0.0 && p0 != p1 {
            let w = bisect(omegas[i - 1], omegas[i], |w| Ok(at(w, p0)?.1 - target))?;
            let gm = 1.0 / at(w, p0)?.0;
            if gm < result.gain {
                result.gain = gm;
                result.phase_crossover = w;
            }
        }
        if (m0 - 1.0) * (m1 - 1.0) <= 0.0 && m0 != m1 {
            let w = bisect(omegas[i - 1], omegas[i], |w| Ok(at(w, p0)?.0 - 1.0))?;
            let phase = at(w, p0)?.1;
            // The distance from -180° wrapped into (-180°, 180°]: negative means unstable.
            let mut pm = (phase + 180.0) % 360.0;
            if pm > 180.0 {
                pm -= 360.0;
            } else if pm <= -180.0 {
                pm += 360.0;
            }
            if pm < result.phase_deg {
                result.phase_deg = pm;
                result.gain_crossover = w;
            }
        }
    }
    Ok(result)
}

fn bisect(
    mut lo: f64,
    mut hi: f64,
    f: impl Fn(f64) -> Result<f64, ControlError>,
) -> Result<f64, ControlError> {
    let mut f_lo = f(lo)?;
    for _ in 0..80 {
        let mid = (lo * hi).sqrt();
        let f_mid = f(mid)?;
        if f_lo * f_mid <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
            f_lo = f_mid;
        }
    }
    Ok((lo * hi).sqrt())
}

/// A column vector from a slice.
pub fn col(values: &[f64]) -> Mat {
    Mat::from_column_slice(values.len(), 1, values)
}

/// A matrix from rows.
pub fn mat<const C: usize>(rows: &[[f64; C]]) -> Mat {
    Mat::from_fn(rows.len(), C, |i, j| rows[i][j])
}

pub fn vector(values: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(values)
}

#[cfg(test)]
mod tests;
