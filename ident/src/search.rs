//! The best shape of a candidate effect (a Stribeck speed, a ripple period, a resonance, a gap,
//! a pre-sliding distance): coarse starts over the range its kind gives for the record, then
//! differential evolution around each, by the residual least squares leaves.

use hil_rig::effects::{EffectKind, ShapeRange};
use metaheuristics_nature as mh;

use crate::IdentResult;
use crate::model::{Model, Term, term_columns};
use crate::regression::Projector;
use crate::signal::{Samples, amplitude_spectrum, range};

/// Differential evolution over a box of shape parameters.
struct ShapeCost<'a> {
    bounds: Vec<[f64; 2]>,
    cost: &'a (dyn Fn(&[f64]) -> f64 + Sync + Send),
}

impl mh::Bounded for ShapeCost<'_> {
    fn bound(&self) -> &[[f64; 2]] {
        &self.bounds
    }
}

impl mh::ObjFunc for ShapeCost<'_> {
    type Ys = f64;
    fn fitness(&self, xs: &[f64]) -> f64 {
        (self.cost)(xs)
    }
}

/// The best shape of a candidate, by the residual of its least squares. Coarse starts over
/// the whole range find the basins — the best point of a grid, or, for a ripple (a periodic
/// disturbance), the highest lines of the residual's spectrum in position (in time): such a
/// basin is one line wide, 1/range in frequency, which a log grid over decades steps over —
/// then differential evolution refines around each start, on each parameter's axis (its
/// logarithm, or asinh for one of either sign).
pub fn search(model: &Model, s: &Samples, effect: EffectKind) -> IdentResult<Option<Vec<f64>>> {
    if let Some(fixed) = effect.fixed_shape(&s.extents()) {
        return Ok(Some(fixed));
    }
    let Some(dims) = effect.shape_ranges(&s.extents()) else {
        return Ok(None);
    };
    if dims.is_empty() {
        return Ok(Some(Vec::new()));
    }
    let (_, base) = model.columns(s)?;
    let projector = Projector::new(&base, &s.force);
    let rss = |shape: &[f64]| -> f64 {
        term_columns(s, Term::Effect(effect), shape)
            .map_or(f64::INFINITY, |(_, extra)| projector.rss(&extra))
    };
    // Each start: a shape and the box (in logarithms) to refine it in.
    let starts: Vec<Vec<[f64; 2]>> = if effect == EffectKind::PositionRipple {
        ripple_starts(&dims[0], s, &projector)
    } else if effect == EffectKind::PeriodicDisturbance {
        periodic_starts(&dims[0], s, &projector)
    } else {
        let at = |d: &ShapeRange, i: usize| d.grid(i);
        let mut best: Option<(f64, Vec<usize>)> = None;
        let total: usize = dims.iter().map(|d| d.points).product();
        for flat in 0..total {
            let mut rest = flat;
            let index: Vec<usize> = dims
                .iter()
                .map(|d| {
                    let i = rest % d.points;
                    rest /= d.points;
                    i
                })
                .collect();
            let shape: Vec<f64> = dims.iter().zip(&index).map(|(d, &i)| at(d, i)).collect();
            let r = rss(&shape);
            if best.as_ref().is_none_or(|b| r < b.0) {
                best = Some((r, index));
            }
        }
        best.into_iter()
            .map(|(_, index)| {
                dims.iter()
                    .zip(&index)
                    .map(|(d, &i)| {
                        [
                            d.to_axis(at(d, i.saturating_sub(1))),
                            d.to_axis(at(d, (i + 1).min(d.points - 1))),
                        ]
                    })
                    .collect()
            })
            .collect()
    };
    let from_axes =
        |xs: &[f64]| -> Vec<f64> { dims.iter().zip(xs).map(|(d, x)| d.from_axis(*x)).collect() };
    let on_axes = |xs: &[f64]| -> f64 { rss(&from_axes(xs)) };
    let mut best: Option<(f64, Vec<f64>)> = None;
    for bounds in starts {
        let centre = from_axes(
            &bounds
                .iter()
                .map(|b| 0.5 * (b[0] + b[1]))
                .collect::<Vec<_>>(),
        );
        let solver = mh::Solver::build(
            mh::De::default(),
            ShapeCost {
                bounds,
                cost: &on_axes,
            },
        )
        .seed(1)
        .pop_num(8)
        .task(|ctx| ctx.r#gen >= 12)
        .solve();
        let refined = from_axes(solver.as_best_xs());
        for shape in [centre, refined] {
            let r = rss(&shape);
            if best.as_ref().is_none_or(|b| r < b.0) {
                best = Some((r, shape));
            }
        }
    }
    Ok(best.map(|(_, shape)| shape))
}

/// The frequencies worth refining: the five highest lines of the spectrum of what the model
/// leaves against `x` (position or time), within `[lo, hi]`, at least two line widths apart. A
/// function of `x` alone is resolved by the range of `x`, not by how often it is crossed: a
/// line is 1/range wide.
fn lines(x: &[f64], projector: &Projector, (lo, hi): (f64, f64)) -> Vec<(f64, f64)> {
    let span = range(x);
    if span <= 0.0 || lo >= hi {
        return Vec::new();
    }
    let width = 1.0 / span;
    let n = (((hi - lo) / (0.25 * width)).ceil() as usize).clamp(2, 200_000);
    let step = (hi - lo) / (n - 1) as f64;
    let residual: Vec<f64> = projector.residual.iter().copied().collect();
    let amplitude = amplitude_spectrum(x, &residual, lo, step, n);
    // Local maxima, highest first.
    let mut peaks: Vec<usize> = (1..n - 1)
        .filter(|&i| amplitude[i] >= amplitude[i - 1] && amplitude[i] >= amplitude[i + 1])
        .collect();
    peaks.sort_by(|a, b| amplitude[*b].total_cmp(&amplitude[*a]));
    let mut chosen: Vec<f64> = Vec::new();
    for i in peaks {
        let f = lo + step * i as f64;
        if chosen.iter().all(|c| (c - f).abs() > 2.0 * width) {
            chosen.push(f);
        }
        if chosen.len() == 5 {
            break;
        }
    }
    chosen
        .into_iter()
        .map(|f| ((f - width).max(lo), (f + width).min(hi)))
        .collect()
}

/// The ripple periods worth refining, each with a box of one line width around it.
fn ripple_starts(dim: &ShapeRange, s: &Samples, projector: &Projector) -> Vec<Vec<[f64; 2]>> {
    lines(&s.q, projector, (1.0 / dim.hi, 1.0 / dim.lo))
        .into_iter()
        .map(|(f_lo, f_hi)| vec![[(1.0 / f_hi).ln(), (1.0 / f_lo).ln()]])
        .collect()
}

/// The frequencies of a disturbance periodic in time worth refining, the same way in time.
fn periodic_starts(dim: &ShapeRange, s: &Samples, projector: &Projector) -> Vec<Vec<[f64; 2]>> {
    lines(&s.t, projector, (dim.lo, dim.hi))
        .into_iter()
        .map(|(f_lo, f_hi)| vec![[f_lo.ln(), f_hi.ln()]])
        .collect()
}
