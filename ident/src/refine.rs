//! Refinement by simulation error: the model's coefficients and the shapes its search chose (a
//! Stribeck speed, a resonance, a hysteresis's βγ and βδ; not a table's knots, nor a shape the
//! record fixes) moved by Levenberg–Marquardt to minimise the open-loop simulation's position
//! error on the fit record,
//! from the recorded input, or the closed-loop simulation's drive force from the recorded
//! reference (DIDIM). Equation error weighs the force sample by sample, so on a lightly
//! damped record a resonance a fraction of a percent off, which the force hardly shows, puts
//! the simulated motion out of phase; the simulation is what a user of the model runs.

use hil_control::Mat;

use crate::evidence::in_parallel;
use crate::model::{Model, Term};
use crate::record::Record;
use crate::signal::Samples;
use crate::simulate::{closed_loop, open_loop};

/// What the refinement did.
#[derive(Debug, Clone)]
pub struct Refined {
    /// The model with its refined shapes.
    pub model: Model,
    pub theta: Vec<f64>,
    /// The criterion's rms on the fit record before and after (position [m] in open loop,
    /// force [N] in closed loop).
    pub rms_before: f64,
    pub rms_after: f64,
    pub iterations: usize,
}

/// Levenberg–Marquardt (Marquardt's scaling by the normal matrix's diagonal) on
/// `residuals(x)` from `x0`, with a forward-difference Jacobian whose columns are computed in
/// parallel, steps of `1e-6·scale[j]`. A point where `residuals` is `None` (a model that cannot
/// be simulated) or not finite costs infinitely much. Returns the best point, its cost (the
/// sum of squares) and the iterations taken.
pub(crate) fn levenberg_marquardt(
    residuals: &(dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync),
    x0: &[f64],
    scale: &[f64],
    max_iterations: usize,
) -> (Vec<f64>, f64, usize) {
    let cost_of = |r: &Option<Vec<f64>>| {
        r.as_ref().map_or(f64::INFINITY, |r| {
            let c: f64 = r.iter().map(|v| v * v).sum();
            if c.is_finite() { c } else { f64::INFINITY }
        })
    };
    let mut x = x0.to_vec();
    let Some(mut r) = residuals(&x).filter(|r| r.iter().all(|v| v.is_finite())) else {
        return (x, f64::INFINITY, 0);
    };
    let mut cost = cost_of(&Some(r.clone()));
    let p = x.len();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let columns: Vec<usize> = (0..p).collect();
        let jacobian: Vec<Option<Vec<f64>>> = in_parallel(&columns, |&j| {
            let h = 1e-6 * scale[j];
            let mut moved = x.clone();
            moved[j] += h;
            let rj = residuals(&moved)?;
            Some(rj.iter().zip(&r).map(|(a, b)| (a - b) / h).collect())
        });
        let Some(jacobian) = jacobian.into_iter().collect::<Option<Vec<Vec<f64>>>>() else {
            break;
        };
        let mut normal = Mat::zeros(p, p);
        let mut gradient = Mat::zeros(p, 1);
        for a in 0..p {
            gradient[(a, 0)] = jacobian[a].iter().zip(&r).map(|(j, r)| j * r).sum();
            for b in a..p {
                let v: f64 = jacobian[a]
                    .iter()
                    .zip(&jacobian[b])
                    .map(|(x, y)| x * y)
                    .sum();
                normal[(a, b)] = v;
                normal[(b, a)] = v;
            }
        }
        let mut improved = false;
        // Raise the damping until a step lowers the cost, or give up at a step too small.
        while lambda < 1e12 {
            let mut damped = normal.clone();
            for a in 0..p {
                damped[(a, a)] += lambda * normal[(a, a)].max(1e-300);
            }
            let Some(step) = damped.lu().solve(&(-&gradient)) else {
                lambda *= 4.0;
                continue;
            };
            let trial: Vec<f64> = x.iter().zip(step.iter()).map(|(x, s)| x + s).collect();
            let rt = residuals(&trial);
            let ct = cost_of(&rt);
            if ct < cost {
                let gain = (cost - ct) / cost;
                x = trial;
                r = rt.unwrap_or_default();
                cost = ct;
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-9;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    (x, cost, iterations)
}

/// What a refinement minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// The position of the open-loop simulation from the recorded input, after the record's
    /// initialisation window.
    OpenLoop,
    /// The drive force of the closed-loop simulation with the rig's controller from the
    /// recorded reference (the EMPS authors' DIDIM): a closed-loop record's own measure.
    ClosedLoop,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::OpenLoop => "open_loop",
            Criterion::ClosedLoop => "closed_loop",
        }
    }
}

/// The searched shapes of `model`: (term, index in its shape), in the model's order.
fn searched_shapes(model: &Model, s: &Samples) -> Vec<(usize, usize)> {
    let extents = s.extents();
    model
        .terms
        .iter()
        .enumerate()
        .filter_map(|(t, (term, shape))| match term {
            Term::Effect(kind) if kind.fixed_shape(&extents).is_none() => {
                Some((0..shape.len()).map(move |i| (t, i)))
            }
            _ => None,
        })
        .flatten()
        .collect()
}

/// The coefficients `theta` of `model` and its searched shapes refined by its simulation of
/// record `r` (samples `s`, for the delay) by `criterion`, at most `max_iterations` steps.
/// `None` when the model cannot be simulated from where it starts, or the closed loop is asked
/// of a record without its reference.
pub fn refine(
    model: &Model,
    theta: &[f64],
    s: &Samples,
    r: &Record,
    criterion: Criterion,
    max_iterations: usize,
) -> Option<Refined> {
    let skip = match criterion {
        Criterion::OpenLoop => r.init_window.min(r.position.len()),
        Criterion::ClosedLoop => 0,
    };
    let reference = match criterion {
        Criterion::OpenLoop => None,
        Criterion::ClosedLoop => Some(r.reference.as_ref()?),
    };
    let shapes = searched_shapes(model, s);
    let shaped = |x: &[f64]| -> Model {
        let mut m = model.clone();
        for (&(t, i), v) in shapes.iter().zip(&x[theta.len()..]) {
            m.terms[t].1[i] = *v;
        }
        m
    };
    let residuals = |x: &[f64]| -> Option<Vec<f64>> {
        let axis = shaped(x).axis(&x[..theta.len()], s)?;
        let (simulated, measured) = match reference {
            None => (open_loop(&axis, r, s.delay), &r.position),
            Some(reference) => (closed_loop(&axis, r, reference, s.delay).1, &r.force),
        };
        let e: Vec<f64> = simulated[skip..]
            .iter()
            .zip(&measured[skip..])
            .map(|(a, b)| a - b)
            .collect();
        e.iter().all(|v| v.is_finite()).then_some(e)
    };
    let n = (r.position.len() - skip).max(1) as f64;
    let x0: Vec<f64> = theta
        .iter()
        .copied()
        .chain(shapes.iter().map(|&(t, i)| model.terms[t].1[i]))
        .collect();
    let start = residuals(&x0)?;
    let rms_before = (start.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    // Each coefficient's step in proportion to its size; one at zero in proportion to the
    // largest of the model (a table's value at a knot that carries nothing yet).
    let largest = theta.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    let mut scale: Vec<f64> = theta
        .iter()
        .map(|t| t.abs().max(1e-6 * largest).max(f64::MIN_POSITIVE))
        .collect();
    // A shape's step in proportion to its size (a shape of either sign may sit near zero: then
    // in proportion to its range's scale).
    let ranges: Vec<f64> = shapes
        .iter()
        .map(|&(t, i)| match model.terms[t].0 {
            Term::Effect(kind) => kind
                .shape_ranges(&s.extents())
                .and_then(|d| d.get(i).map(|d| d.signed_scale))
                .unwrap_or(0.0),
            _ => 0.0,
        })
        .collect();
    scale.extend(
        shapes
            .iter()
            .zip(&ranges)
            .map(|(&(t, i), r)| model.terms[t].1[i].abs().max(*r).max(f64::MIN_POSITIVE)),
    );
    let (refined, cost, iterations) = levenberg_marquardt(&residuals, &x0, &scale, max_iterations);
    Some(Refined {
        model: shaped(&refined),
        theta: refined[..theta.len()].to_vec(),
        rms_before,
        rms_after: (cost / n).sqrt(),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = a·e^(−b·t) + c from a start far off: a = 2, b = 1.3, c = 0.5 found to 1e-8.
    #[test]
    fn levenberg_marquardt_fits_an_exponential_exactly() {
        let t: Vec<f64> = (0..50).map(|i| f64::from(i) * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-1.3 * t).exp() + 0.5).collect();
        let residuals = |x: &[f64]| -> Option<Vec<f64>> {
            Some(
                t.iter()
                    .zip(&y)
                    .map(|(t, y)| x[0] * (-x[1] * t).exp() + x[2] - y)
                    .collect(),
            )
        };
        let (x, cost, _) = levenberg_marquardt(&residuals, &[1.0, 0.5, 0.0], &[1.0; 3], 100);
        for (got, want) in x.iter().zip([2.0, 1.3, 0.5]) {
            assert!((got - want).abs() < 1e-8, "{x:?}");
        }
        assert!(cost < 1e-16, "{cost}");
    }

    /// A record of a mass on a spring simulated by the rig's own axis under a multisine: from
    /// coefficients a few percent off, the open-loop refinement finds the mass, damping and
    /// spring the record was made with, and its simulation error falls to nothing.
    #[test]
    fn the_refinement_finds_the_oscillator_a_record_was_simulated_with() {
        use hil_rig::effects::{DeclaredTerm, Effect};
        use hil_sim::axis::{Axis, AxisState};

        let truth = Axis {
            mass_kg: 2.0,
            viscous_n_s_m: 6.0,
            coulomb_n: 0.0,
            offset_n: 0.0,
            effects: vec![Effect::PositionSpring {
                stiffness_n_m: 800.0,
            }],
        };
        let dt = 1e-3;
        let force: Vec<f64> = (0..4000)
            .map(|k| {
                let t = f64::from(k) * dt;
                [1.3, 3.1, 7.7, 12.9]
                    .iter()
                    .map(|f| (std::f64::consts::TAU * f * t + f).sin())
                    .sum::<f64>()
            })
            .collect();
        let mut x = AxisState::at_rest(0.0);
        let position: Vec<f64> = force
            .iter()
            .map(|f| {
                let q = x.position_m;
                truth.step(&mut x, *f, 0.0, dt);
                q
            })
            .collect();
        let record = Record {
            name: "oscillator".into(),
            dt_s: dt,
            position,
            force,
            load: None,
            reference: None,
            input_disturbance: None,
            input_gain: 1.0,
            init_window: 20,
            input_hold: crate::record::InputHold::Zoh,
        };
        let mut args = crate::IdentOptions::of("oscillator.csv".into());
        args.decimate = 1;
        let s = crate::signal::samples(&record, &args, 0);
        let model = Model {
            terms: [
                DeclaredTerm::Inertia,
                DeclaredTerm::Viscous,
                DeclaredTerm::Stiffness,
            ]
            .into_iter()
            .map(|d| (Term::Declared(d), Vec::new()))
            .collect(),
        };
        let refined = refine(
            &model,
            &[2.06, 5.5, 820.0],
            &s,
            &record,
            Criterion::OpenLoop,
            50,
        )
        .unwrap();
        for (got, want) in refined.theta.iter().zip([2.0, 6.0, 800.0]) {
            assert!((got / want - 1.0).abs() < 1e-6, "{refined:?}");
        }
        assert!(refined.rms_before > 1e3 * refined.rms_after, "{refined:?}");
    }

    /// A point that cannot be evaluated is never taken: from the start, the fit stays on the
    /// side where the model exists (x > 0 here).
    #[test]
    fn levenberg_marquardt_steps_around_points_that_cannot_be_evaluated() {
        let residuals =
            |x: &[f64]| -> Option<Vec<f64>> { (x[0] > 0.0).then(|| vec![x[0].ln() - 0.2]) };
        let (x, _, _) = levenberg_marquardt(&residuals, &[5.0], &[1.0], 100);
        assert!((x[0] - 0.2_f64.exp()).abs() < 1e-8, "{x:?}");
    }
}
