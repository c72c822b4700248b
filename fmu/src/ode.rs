//! The integrators a model-exchange FMU is run with: the classical fourth-order Runge–Kutta
//! method with a fixed number of steps per tick, and Dormand and Prince's embedded 5(4) pair
//! with step-size control (Hairer, Nørsett, Wanner, *Solving Ordinary Differential Equations
//! I*, §II.4–5: the `DOPRI5` coefficients, the error norm and the step-size rule).

/// A system `dx/dt = f(t, x)`; evaluating it may fail (an FMU's call does).
pub trait System {
    type Error;
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), Self::Error>;
}

/// How a model-exchange FMU is integrated over each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Classical Runge–Kutta, `steps` equal steps per tick.
    Rk4 { steps: u32 },
    /// Dormand–Prince 5(4), each step's local error within `tolerance` (relative, and absolute
    /// for states near zero).
    Adaptive { tolerance: f64 },
}

/// What integrating over an interval took.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Steps {
    pub accepted: u64,
    pub rejected: u64,
}

/// Why integrating stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum OdeError<E> {
    System(E),
    /// The adaptive step fell below what the time's precision can resolve (a stiff or
    /// discontinuous model).
    StepTooSmall {
        t: f64,
        h: f64,
    },
}

/// An integrator with its work space for `n` states; the adaptive one keeps its last step size
/// from one interval to the next.
pub struct Integrator {
    method: Method,
    k: [Vec<f64>; 7],
    stage: Vec<f64>,
    next: Vec<f64>,
    h: Option<f64>,
}

// Dormand–Prince 5(4) (DOPRI5): nodes, stages, fifth-order weights (the last stage's row, so
// the method is "first same as last"), and the weights of the error estimate b − b̂.
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

impl Integrator {
    pub fn new(method: Method, n: usize) -> Integrator {
        Integrator {
            method,
            k: std::array::from_fn(|_| vec![0.0; n]),
            stage: vec![0.0; n],
            next: vec![0.0; n],
            h: None,
        }
    }

    /// Integrates `x` from `t0` to `t1`.
    pub fn advance<S: System>(
        &mut self,
        system: &mut S,
        t0: f64,
        t1: f64,
        x: &mut [f64],
    ) -> Result<Steps, OdeError<S::Error>> {
        if x.is_empty() || t1 <= t0 {
            return Ok(Steps::default());
        }
        match self.method {
            Method::Rk4 { steps } => self.rk4(system, t0, t1, steps.max(1), x),
            Method::Adaptive { tolerance } => self.dopri5(system, t0, t1, tolerance, x),
        }
    }

    fn rk4<S: System>(
        &mut self,
        system: &mut S,
        t0: f64,
        t1: f64,
        steps: u32,
        x: &mut [f64],
    ) -> Result<Steps, OdeError<S::Error>> {
        let h = (t1 - t0) / f64::from(steps);
        let [k1, k2, k3, k4, ..] = &mut self.k;
        let stage = &mut self.stage;
        let f = |s: &mut S, t, x: &[f64], dx: &mut [f64]| {
            s.derivatives(t, x, dx).map_err(OdeError::System)
        };
        for i in 0..steps {
            // The step's start from its index, not a running sum.
            let t = t0 + f64::from(i) * h;
            f(system, t, x, k1)?;
            for j in 0..x.len() {
                stage[j] = x[j] + 0.5 * h * k1[j];
            }
            f(system, t + 0.5 * h, stage, k2)?;
            for j in 0..x.len() {
                stage[j] = x[j] + 0.5 * h * k2[j];
            }
            f(system, t + 0.5 * h, stage, k3)?;
            for j in 0..x.len() {
                stage[j] = x[j] + h * k3[j];
            }
            f(system, t + h, stage, k4)?;
            for j in 0..x.len() {
                x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
        Ok(Steps {
            accepted: u64::from(steps),
            rejected: 0,
        })
    }

    fn dopri5<S: System>(
        &mut self,
        system: &mut S,
        t0: f64,
        t1: f64,
        tolerance: f64,
        x: &mut [f64],
    ) -> Result<Steps, OdeError<S::Error>> {
        let n = x.len();
        let mut steps = Steps::default();
        let mut t = t0;
        let mut h = self.h.unwrap_or(t1 - t0).min(t1 - t0);
        system
            .derivatives(t, x, &mut self.k[0])
            .map_err(OdeError::System)?;
        while t < t1 {
            let last = t + h >= t1 || (t1 - (t + h)) < 1e-12 * h;
            let h_step = if last { t1 - t } else { h };
            // Also catches a NaN step (a model whose derivatives are not numbers).
            if h_step.is_nan() || h_step <= f64::EPSILON * t.abs().max(1.0) * 4.0 {
                return Err(OdeError::StepTooSmall { t, h: h_step });
            }
            for s in 1..7 {
                for j in 0..n {
                    let mut sum = 0.0;
                    for (a, k) in A[s].iter().zip(&self.k).take(s) {
                        sum += a * k[j];
                    }
                    self.stage[j] = x[j] + h_step * sum;
                }
                // The last stage's point is the fifth-order solution.
                if s == 6 {
                    self.next.copy_from_slice(&self.stage);
                }
                let (_, after) = self.k.split_at_mut(s);
                system
                    .derivatives(t + C[s] * h_step, &self.stage, &mut after[0])
                    .map_err(OdeError::System)?;
            }
            // The error norm of HNW (II.4.11): root mean square of the scaled estimates.
            let mut sum = 0.0;
            for j in 0..n {
                let mut e = 0.0;
                for (w, k) in E.iter().zip(&self.k) {
                    e += w * k[j];
                }
                let scale = tolerance * (1.0 + x[j].abs().max(self.next[j].abs()));
                sum += (h_step * e / scale).powi(2);
            }
            let error = (sum / n as f64).sqrt();
            // HNW (II.4.13) with their safety factor and bounds.
            let factor = if error == 0.0 {
                5.0
            } else {
                (0.9 * error.powf(-0.2)).clamp(0.2, 5.0)
            };
            if error <= 1.0 {
                x.copy_from_slice(&self.next);
                t = if last { t1 } else { t + h_step };
                // First same as last: the last stage's derivative starts the next step.
                let (first, rest) = self.k.split_at_mut(1);
                first[0].copy_from_slice(&rest[5]);
                steps.accepted += 1;
                if !last {
                    h = h_step * factor;
                }
            } else {
                steps.rejected += 1;
                h = h_step * factor.min(1.0);
            }
        }
        self.h = Some(h);
        Ok(steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// x'' = −ω² x as a first-order system.
    struct Oscillator {
        omega: f64,
        calls: u64,
    }

    impl System for Oscillator {
        type Error = ();
        fn derivatives(&mut self, _t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), ()> {
            self.calls += 1;
            dx[0] = x[1];
            dx[1] = -self.omega * self.omega * x[0];
            Ok(())
        }
    }

    struct Decay;

    impl System for Decay {
        type Error = ();
        fn derivatives(&mut self, _t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), ()> {
            dx[0] = -x[0];
            Ok(())
        }
    }

    /// One RK4 step of x' = −x is the fourth-order Taylor polynomial of e^(−h).
    #[test]
    fn one_rk4_step_of_a_decay_is_its_taylor_polynomial() {
        let mut x = [1.0];
        let mut rk4 = Integrator::new(Method::Rk4 { steps: 1 }, 1);
        rk4.advance(&mut Decay, 0.0, 0.1, &mut x).unwrap();
        let h: f64 = 0.1;
        let taylor = 1.0 - h + h * h / 2.0 - h.powi(3) / 6.0 + h.powi(4) / 24.0;
        assert!((x[0] - taylor).abs() < 4e-16, "{} vs {taylor}", x[0]);
        assert!((taylor - 0.9048375).abs() < 1e-15, "{taylor}");
    }

    /// RK4's global error falls as h⁴: halving the step divides it by about 16.
    #[test]
    fn rk4_converges_at_fourth_order() {
        let error = |steps| {
            let mut x = [1.0, 0.0];
            let mut s = Oscillator {
                omega: 2.0,
                calls: 0,
            };
            Integrator::new(Method::Rk4 { steps }, 2)
                .advance(&mut s, 0.0, 1.0, &mut x)
                .unwrap();
            (x[0] - (2.0f64).cos()).abs()
        };
        let ratio = error(20) / error(40);
        assert!((14.0..18.0).contains(&ratio), "{ratio}");
    }

    /// The adaptive pair meets its tolerance on an oscillator over several periods, and a
    /// tighter tolerance takes more steps for a smaller error.
    #[test]
    fn dopri5_meets_its_tolerance_on_an_oscillator() {
        let run = |tolerance| {
            let mut x = [1.0, 0.0];
            let mut s = Oscillator {
                omega: 2.0 * std::f64::consts::PI,
                calls: 0,
            };
            let mut i = Integrator::new(Method::Adaptive { tolerance }, 2);
            let mut steps = Steps::default();
            // Ten periods in 0.1 s ticks, the step size carried across them.
            for k in 0..100 {
                let s_k = i
                    .advance(&mut s, k as f64 * 0.1, (k + 1) as f64 * 0.1, &mut x)
                    .unwrap();
                steps.accepted += s_k.accepted;
                steps.rejected += s_k.rejected;
            }
            ((x[0] - 1.0).abs().max(x[1].abs()), steps)
        };
        let (loose, loose_steps) = run(1e-6);
        let (tight, tight_steps) = run(1e-10);
        assert!(loose < 1e-4, "{loose}");
        assert!(tight < 1e-8, "{tight}");
        assert!(tight < loose / 100.0);
        assert!(tight_steps.accepted > loose_steps.accepted);
    }

    #[test]
    fn a_failing_system_stops_the_integration_with_its_error() {
        struct Fails;
        impl System for Fails {
            type Error = &'static str;
            fn derivatives(
                &mut self,
                t: f64,
                _: &[f64],
                dx: &mut [f64],
            ) -> Result<(), Self::Error> {
                if t > 0.5 {
                    return Err("beyond 0.5 s");
                }
                dx[0] = 1.0;
                Ok(())
            }
        }
        for method in [
            Method::Rk4 { steps: 4 },
            Method::Adaptive { tolerance: 1e-6 },
        ] {
            let mut x = [0.0];
            let e = Integrator::new(method, 1)
                .advance(&mut Fails, 0.0, 1.0, &mut x)
                .unwrap_err();
            assert_eq!(e, OdeError::System("beyond 0.5 s"));
        }
    }
}
