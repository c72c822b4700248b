//! Reference values from published examples: MATLAB's `care`/`dare`/`margin` documentation and
//! the SLICOT-based examples of Altair's control toolbox (a stable and an unstable plant
//! each), to the digits they print.

use super::*;

fn close(got: &Mat, want: &Mat, tol: f64) {
    assert_eq!(got.shape(), want.shape());
    for (g, w) in got.iter().zip(want.iter()) {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "got\n{got}\nwant\n{want}"
        );
    }
}

fn real_parts(v: &[Complex<f64>]) -> Vec<f64> {
    let mut r: Vec<f64> = v.iter().map(|c| c.re).collect();
    r.sort_by(f64::total_cmp);
    r
}

fn care_residual(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x: &Mat) -> f64 {
    let res = a.transpose() * x + x * a
        - x * b * r.clone().try_inverse().unwrap() * b.transpose() * x
        + q;
    res.norm() / x.norm().max(1.0)
}

fn dare_residual(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x: &Mat) -> f64 {
    let k = (r + b.transpose() * x * b).try_inverse().unwrap() * b.transpose() * x * a;
    let res = a.transpose() * x * a - x - a.transpose() * x * b * k + q;
    res.norm() / x.norm().max(1.0)
}

#[test]
fn care_matches_matlab() {
    // MATLAB `care` documentation: a = [-3 2;1 1], b = [0;1], c = [1 -1], r = 3.
    let a = mat(&[[-3.0, 2.0], [1.0, 1.0]]);
    let b = col(&[0.0, 1.0]);
    let c = mat(&[[1.0, -1.0]]);
    let q = c.transpose() * &c;
    let r = mat(&[[3.0]]);
    let lq = lqr(&a, &b, &q, &r).unwrap();
    close(
        &lq.s,
        &mat(&[[0.5895174, 1.8215747], [1.8215747, 8.818840]]),
        1e-6,
    );
    close(&lq.k, &mat(&[[0.6071916, 2.939613]]), 1e-6);
    let poles = real_parts(&lq.poles);
    assert!((poles[0] + 3.502629).abs() < 1e-5 && (poles[1] + 1.436984).abs() < 1e-5);
    assert!(care_residual(&a, &b, &q, &r, &lq.s) < 1e-12);
}

#[test]
fn care_matches_slicot_on_an_unstable_plant() {
    // Altair care example (SLICOT SB02OD): A = [-15 1; 0.5 5], B = [0; 5], Q = q'q, r = 1.5.
    let a = mat(&[[-15.0, 1.0], [0.5, 5.0]]);
    let b = col(&[0.0, 5.0]);
    let qv = mat(&[[5.0, -0.5]]);
    let q = qv.transpose() * &qv;
    let r = mat(&[[1.5]]);
    let lq = lqr(&a, &b, &q, &r).unwrap();
    close(
        &lq.s,
        &mat(&[[0.82854, -0.06766], [-0.06766, 0.61126]]),
        2e-5,
    );
    close(&lq.k, &mat(&[[-0.22552, 2.03752]]), 2e-5);
    let poles = real_parts(&lq.poles);
    assert!((poles[0] + 15.16316).abs() < 1e-4 && (poles[1] + 5.02446).abs() < 1e-4);
    assert!(care_residual(&a, &b, &q, &r, &lq.s) < 1e-12);
}

#[test]
fn dare_matches_matlab() {
    // MATLAB `dare` documentation.
    let a = mat(&[[-0.9, -0.3], [0.7, 0.1]]);
    let b = col(&[1.0, 1.0]);
    let q = mat(&[[1.0, 0.0], [0.0, 3.0]]);
    let r = mat(&[[0.1]]);
    let lq = dlqr(&a, &b, &q, &r).unwrap();
    close(&lq.s, &mat(&[[4.7687, 0.9438], [0.9438, 3.2369]]), 1e-4);
    close(&lq.k, &mat(&[[-0.2216, -0.1297]]), 5e-4);
    let poles = real_parts(&lq.poles);
    assert!((poles[0] + 0.4460).abs() < 1e-4 && (poles[1] + 0.0027).abs() < 1e-4);
    assert!(dare_residual(&a, &b, &q, &r, &lq.s) < 1e-12);
}

#[test]
fn dare_matches_slicot_on_a_strongly_unstable_plant() {
    // Altair dare example (SLICOT SB02OD): an eigenvalue at 38.
    let a = mat(&[[4.0, 1.7], [0.9, 38.0]]);
    let b = col(&[8.0, 21.0]);
    let qv = mat(&[[10.0, -1.0]]);
    let q = qv.transpose() * &qv;
    let r = mat(&[[3.0]]);
    let lq = dlqr(&a, &b, &q, &r).unwrap();
    close(
        &lq.s,
        &mat(&[[1704.70115, -5616.08147], [-5616.08147, 19597.56409]]),
        1e-8,
    );
    close(&lq.k, &mat(&[[-0.01271, 2.00364]]), 5e-4);
    let poles = real_parts(&lq.poles);
    assert!((poles[0] - 0.00296).abs() < 1e-5 && (poles[1] - 0.02222).abs() < 1e-5);
    assert!(dare_residual(&a, &b, &q, &r, &lq.s) < 1e-10);
}

#[test]
fn riccati_without_a_stabilising_solution_is_an_error() {
    // An unstable mode that the input cannot reach.
    let a = mat(&[[2.0, 0.0], [0.0, -1.0]]);
    let b = col(&[0.0, 1.0]);
    let q = Mat::identity(2, 2);
    let r = mat(&[[1.0]]);
    assert!(lqr(&a, &b, &q, &r).is_err());
    assert!(dlqr(&(a * 2.0), &b, &q, &r).is_err());
}

#[test]
fn estimators_are_the_dual_regulators() {
    let a = mat(&[[0.0, 1.0], [-2.0, -0.3]]);
    let g = col(&[0.0, 1.0]);
    let c = mat(&[[1.0, 0.0]]);
    let (qn, rn) = (mat(&[[4.0]]), mat(&[[0.01]]));
    let est = lqe(&a, &g, &c, &qn, &rn).unwrap();
    let dual = lqr(
        &a.transpose(),
        &c.transpose(),
        &(&g * &qn * g.transpose()),
        &rn,
    )
    .unwrap();
    close(&est.l, &dual.k.transpose(), 1e-10);
    assert!(est.poles.iter().all(|p| p.re < 0.0));

    let sys = c2d(&ss(a, g.clone(), c.clone(), mat(&[[0.0]])).unwrap(), 0.01).unwrap();
    let d = dlqe(&sys.a, &sys.b, &c, &qn, &rn).unwrap();
    // M = P C'(C P C' + R)^-1 with P the a-priori covariance solving the filter DARE.
    let p = &d.p;
    let apost =
        p - p * c.transpose() * (&c * p * c.transpose() + &rn).try_inverse().unwrap() * &c * p;
    let next = &sys.a * apost * sys.a.transpose() + &sys.b * &qn * sys.b.transpose();
    close(&next, p, 1e-9);
    assert!(d.poles.iter().all(|p| p.norm() < 1.0));
}

#[test]
fn zero_order_hold_of_a_double_integrator_is_exact() {
    let sys = ss(
        mat(&[[0.0, 1.0], [0.0, 0.0]]),
        col(&[0.0, 1.0]),
        mat(&[[1.0, 0.0]]),
        mat(&[[0.0]]),
    )
    .unwrap();
    let t = 0.3;
    let d = c2d(&sys, t).unwrap();
    close(&d.a, &mat(&[[1.0, t], [0.0, 1.0]]), 1e-14);
    close(&d.b, &col(&[t * t / 2.0, t]), 1e-14);
    assert_eq!(d.dt, Some(t));
}

#[test]
fn controllability_and_observability_ranks() {
    let a = mat(&[[1.0, 1.0], [0.0, 1.0]]);
    assert_eq!(rank(&ctrb(&a, &col(&[0.0, 1.0]))), 2);
    assert_eq!(rank(&ctrb(&a, &col(&[1.0, 0.0]))), 1);
    assert_eq!(rank(&obsv(&a, &mat(&[[1.0, 0.0]]))), 2);
    assert_eq!(rank(&obsv(&a, &mat(&[[0.0, 1.0]]))), 1);
}

#[test]
fn margins_match_matlab() {
    // MATLAB `margin` documentation: 1/(s^3 + 2s^2 + s): Gm = 2 at 1 rad/s, Pm = 21.3864° at
    // 0.6823 rad/s.
    let sys = ss(
        mat(&[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, -2.0]]),
        col(&[0.0, 0.0, 1.0]),
        mat(&[[1.0, 0.0, 0.0]]),
        mat(&[[0.0]]),
    )
    .unwrap();
    let m = margin(&sys).unwrap();
    assert!((m.gain - 2.0).abs() < 1e-6, "{m:?}");
    assert!((m.phase_crossover - 1.0).abs() < 1e-6, "{m:?}");
    assert!((m.phase_deg - 21.3864).abs() < 1e-3, "{m:?}");
    assert!((m.gain_crossover - 0.6823).abs() < 1e-4, "{m:?}");
    // Unwrapped from low frequency, where the integrator gives -90°.
    let b = bode(&sys, &[0.001, 0.1, 0.5, 1.0]).unwrap();
    assert!((b[0].1 + 90.0).abs() < 0.2, "{b:?}");
    assert!(
        (b[3].0 - 0.5).abs() < 1e-12 && (b[3].1 + 180.0).abs() < 1e-9,
        "{b:?}"
    );
}

#[test]
fn wrong_sizes_are_named() {
    let e = ss(
        Mat::identity(2, 2),
        col(&[1.0, 0.0, 0.0]),
        mat(&[[1.0, 0.0]]),
        mat(&[[0.0]]),
    )
    .unwrap_err();
    assert_eq!(e.to_string(), "B: expected 2x1, got 3x1");
}

/// python-control 0.10 `series(s1, s2)`, `feedback(s1, s2)` and `feedback(s1, s2, sign=1)` of
/// s1 = ss([[-1, 2], [0, -3]], [[1], [1]], [[1, 0.5]], [[0.2]]), s2 = ss(-2, 1, 3, 0.5).
#[test]
fn series_and_feedback_match_python_control() {
    let s1 = ss(
        mat(&[[-1.0, 2.0], [0.0, -3.0]]),
        col(&[1.0, 1.0]),
        mat(&[[1.0, 0.5]]),
        mat(&[[0.2]]),
    )
    .unwrap();
    let s2 = ss(mat(&[[-2.0]]), mat(&[[1.0]]), mat(&[[3.0]]), mat(&[[0.5]])).unwrap();
    let s = series(&s1, &s2).unwrap();
    close(
        &s.a,
        &mat(&[[-1.0, 2.0, 0.0], [0.0, -3.0, 0.0], [1.0, 0.5, -2.0]]),
        1e-15,
    );
    close(&s.b, &col(&[1.0, 1.0, 0.2]), 1e-15);
    close(&s.c, &mat(&[[0.5, 0.25, 3.0]]), 1e-15);
    close(&s.d, &mat(&[[0.1]]), 1e-15);

    let f = feedback(&s1, &s2, -1.0).unwrap();
    close(
        &f.a,
        &mat(&[
            [-1.4545454545454546, 1.7727272727272727, -2.727272727272727],
            [-0.45454545454545453, -3.227272727272727, -2.727272727272727],
            [0.9090909090909091, 0.45454545454545453, -2.5454545454545454],
        ]),
        1e-14,
    );
    close(
        &f.b,
        &col(&[0.9090909090909091, 0.9090909090909091, 0.18181818181818182]),
        1e-14,
    );
    close(
        &f.c,
        &mat(&[[0.9090909090909091, 0.45454545454545453, -0.5454545454545454]]),
        1e-14,
    );
    close(&f.d, &mat(&[[0.18181818181818182]]), 1e-14);
    // Its DC gain and its response at 3 rad/s, as python-control computes them.
    let dc = f.freqresp(0.0).unwrap()[(0, 0)];
    assert!((dc.re - 0.4013157894736842).abs() < 1e-14 && dc.im.abs() < 1e-14);
    let at3 = f.freqresp(3.0).unwrap()[(0, 0)];
    assert!((at3.re - 0.47530953121090586).abs() < 1e-14, "{at3}");
    assert!((at3.im + 0.18624187788586205).abs() < 1e-14, "{at3}");

    let p = feedback(&s1, &s2, 1.0).unwrap();
    close(
        &p.a,
        &mat(&[
            [-0.4444444444444444, 2.2777777777777777, 3.3333333333333335],
            [0.5555555555555556, -2.7222222222222223, 3.3333333333333335],
            [1.1111111111111112, 0.5555555555555556, -1.3333333333333333],
        ]),
        1e-14,
    );
    close(&p.d, &mat(&[[0.22222222222222224]]), 1e-14);

    let discrete = StateSpace {
        dt: Some(0.01),
        ..s2.clone()
    };
    assert!(series(&s1, &discrete).is_err(), "timebases must agree");
}

/// The regulator equations on systems whose answer is known in closed form: a double
/// integrator following a ramp needs Π = I and no input (the ramp is its own motion), and a
/// first-order plant rejecting a constant disturbance at zero output needs Γ = −W/B.
#[test]
fn the_regulator_equations_give_the_known_solutions() {
    let a = mat(&[[0.0, 1.0], [0.0, 0.0]]);
    let b = col(&[0.0, 1.0]);
    let ramp = mat(&[[0.0, 1.0], [0.0, 0.0]]);
    let r = regulator(
        &a,
        &b,
        &Mat::zeros(2, 2),
        &ramp,
        &mat(&[[1.0, 0.0]]),
        &mat(&[[1.0, 0.0]]),
    )
    .unwrap();
    close(&r.pi, &Mat::identity(2, 2), 1e-15);
    close(&r.gamma, &Mat::zeros(1, 2), 1e-15);

    let r = regulator(
        &mat(&[[-1.0]]),
        &mat(&[[2.0]]),
        &mat(&[[3.0]]),
        &mat(&[[0.0]]),
        &mat(&[[1.0]]),
        &mat(&[[0.0]]),
    )
    .unwrap();
    close(&r.pi, &mat(&[[0.0]]), 1e-15);
    close(&r.gamma, &mat(&[[-1.5]]), 1e-15);
    // A plant without an input cannot be made to follow anything: the equations are
    // singular, and say so.
    let dt = 0.1;
    let s = mat(&[[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]);
    let ad = s.clone();
    let bd = col(&[0.0, 0.0, 0.0]);
    assert!(
        regulator(
            &ad,
            &bd,
            &Mat::zeros(3, 3),
            &s,
            &mat(&[[1.0, 0.0, 0.0]]),
            &mat(&[[1.0, 0.0, 0.0]])
        )
        .is_err(),
        "without an input there is no unique Γ"
    );
}
