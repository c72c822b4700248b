//! Evidence, not fit: one candidate on top of the model, its best shape, its least squares,
//! held-out error and information criterion, whether its coefficients are those of a physical
//! axis, and the numbers the report gives for it.

use std::collections::BTreeMap;

use hil_rig::effects::{BRISTLE_TOLERANCE, EffectKind};

use crate::model::{Model, Term, fit, term_columns};
use crate::record::Record;
use crate::regression::{bic, cv_rms, lstsq, spanned};
use crate::report::Found;
use crate::search::search;
use crate::signal::Samples;
use crate::{IdentError, IdentOptions, IdentResult};

pub(crate) enum Outcome {
    /// The record cannot show the effect (its shape's range is empty).
    NotOnThisRecord,
    /// The model already spans the effect's regressors.
    Equivalent,
    Scored(Box<Candidate>),
}

/// Runs `f` on every item, on as many threads as there are cores, last item first, and
/// returns the results in the items' order.
pub(crate) fn in_parallel<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        // From the end: the costliest candidates come last in the library.
                        let taken = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(i) = items.len().checked_sub(taken + 1) else {
                            break;
                        };
                        let item = &items[i];
                        mine.push((i, f(item)));
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// One candidate on top of `model`: its best shape, and what adding it does.
pub(crate) fn evaluate(
    model: &Model,
    s: &Samples,
    effect: EffectKind,
    base_cols: &[Vec<f64>],
) -> IdentResult<Outcome> {
    let Some(shape) = search(model, s, effect)? else {
        return Ok(Outcome::NotOnThisRecord);
    };
    let Some((extra_names, extra)) = term_columns(s, Term::Effect(effect), &shape) else {
        return Ok(Outcome::NotOnThisRecord);
    };
    if spanned(base_cols, &extra) {
        return Ok(Outcome::Equivalent);
    }
    let all: Vec<usize> = (0..s.force.len()).collect();
    let unknowns = base_cols.len() + extra.len() + model.shape_count() + shape.len();
    let mut trial = model.clone();
    trial.terms.push((Term::Effect(effect), shape.clone()));
    let (names, theta, _) = fit(&trial, s)?;
    let mut cols = base_cols.to_vec();
    cols.extend(extra);
    let rss = lstsq(&cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss);
    let score = Score {
        cv: cv_rms(&cols, &s.force),
        rss,
        bic: bic(rss, all.len(), unknowns),
    };
    let mut params: BTreeMap<String, f64> = names
        .iter()
        .zip(&theta)
        .filter(|(n, _)| extra_names.contains(n))
        .map(|(n, t)| (n.clone(), *t))
        .collect();
    let ranges = effect.shape_ranges(&s.extents());
    if let Some(dims) = &ranges {
        for (d, v) in dims.iter().zip(&shape) {
            params.insert(d.name.to_string(), *v);
        }
    }
    let declared = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .map_or(0.0, |i| theta[i])
    };
    derived_params(effect, &mut params, declared("coulomb_n"));
    let at_edge = ranges.and_then(|dims| {
        dims.iter().zip(&shape).find_map(|(d, v)| {
            let width = (d.hi / d.lo).ln();
            ((v / d.lo).ln() < 0.01 * width || (d.hi / v).ln() < 0.01 * width).then(|| {
                format!(
                    "{} = {v:.4e} at the edge of its range [{:.4e}, {:.4e}]: no optimum inside",
                    d.name, d.lo, d.hi
                )
            })
        })
    });
    Ok(Outcome::Scored(Box::new(Candidate {
        unphysical: unphysical(effect, &params, declared).or(at_edge),
        effect,
        params,
        trial,
        score,
    })))
}

/// A candidate's least squares, held-out error and information criterion.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Score {
    pub(crate) cv: f64,
    pub(crate) rss: f64,
    pub(crate) bic: f64,
}

/// One round of the greedy search: the model so far, against which every candidate is judged.
pub(crate) struct Round {
    pub(crate) base: Score,
    /// Σ force², of the samples.
    pub(crate) force_norm: f64,
    pub(crate) min_force_share: f64,
}

impl Round {
    /// The share of the model's residual the candidate explains.
    pub(crate) fn share(&self, c: &Candidate) -> f64 {
        1.0 - c.score.rss / self.base.rss
    }

    /// What it explains, as a share of the drive force (rms).
    pub(crate) fn force_share(&self, c: &Candidate) -> f64 {
        ((self.base.rss - c.score.rss).max(0.0) / self.force_norm).sqrt()
    }

    /// Evidence, not fit alone: coefficients a physical axis can have, a significant share of
    /// the residual, a force that matters beside the drive's, held-out error that falls by more
    /// than noise would, and an information criterion that pays for the parameters. The first
    /// rule a candidate fails, if any.
    pub(crate) fn fails(&self, c: &Candidate) -> Option<String> {
        if let Some(why) = &c.unphysical {
            return Some(why.clone());
        }
        let held_out_gain = 1.0 - c.score.cv / self.base.cv;
        if self.share(c) < 0.05 {
            Some("explains less than 5 % of the residual".into())
        } else if self.force_share(c) < self.min_force_share {
            Some(format!(
                "explains less than {:.2} % of the drive force (--min-force-share)",
                self.min_force_share * 100.0
            ))
        } else if held_out_gain.is_nan() || held_out_gain < 0.02 {
            Some("lowers the held-out error by less than 2 %".into())
        } else if c.score.bic >= self.base.bic {
            Some("the information criterion does not fall".into())
        } else {
            None
        }
    }

    /// The numbers that decided, and the verdict when it was turned down.
    pub(crate) fn evidence(&self, c: &Candidate, verdict: Option<&str>) -> String {
        format!(
            "explains {:.1} % of the remaining equation-error residual ({:.2} % of the drive \
             force, rms); 5-fold held-out rms {:.3} → {:.3} N ({:.1} % lower); BIC {:+.1}{}",
            self.share(c) * 100.0,
            self.force_share(c) * 100.0,
            self.base.cv,
            c.score.cv,
            (1.0 - c.score.cv / self.base.cv) * 100.0,
            c.score.bic - self.base.bic,
            verdict.map_or(String::new(), |why| format!("; turned down: {why}"))
        )
    }
}

pub(crate) struct Candidate {
    pub(crate) effect: EffectKind,
    pub(crate) params: BTreeMap<String, f64>,
    pub(crate) trial: Model,
    pub(crate) score: Score,
    /// Why the fit cannot be the effect: coefficients no physical axis has, or a shape at
    /// the edge of its searched range.
    pub(crate) unphysical: Option<String>,
}

pub(crate) fn found_entry(
    c: &Candidate,
    share: f64,
    evidence: String,
    alternatives: Vec<String>,
) -> Found {
    Found {
        effect: c.effect.name().to_string(),
        params: c.params.clone(),
        share_of_residual: share,
        alternatives,
        evidence,
    }
}

/// Coefficients no axis can have: a load mass that is negative or more than the whole, bristles
/// that carry more Coulomb friction than there is, negative bristle damping, a viscous
/// coefficient negative in one direction, friction below zero at low speed. Such a fit describes
/// something else the record holds (a delay, the processing), not this effect.
fn unphysical(
    effect: EffectKind,
    params: &BTreeMap<String, f64>,
    declared: impl Fn(&str) -> f64,
) -> Option<String> {
    let p = |k: &str| params.get(k).copied().unwrap_or(0.0);
    let (mass, coulomb, viscous) = (
        declared("mass_kg"),
        declared("coulomb_n"),
        declared("viscous_n_s_m"),
    );
    match effect {
        EffectKind::Compliance | EffectKind::Backlash
            if !(p("load_mass_kg") > 0.0 && p("load_mass_kg") < mass) =>
        {
            Some(format!(
                "load mass {:.3} kg outside (0, {mass:.3})",
                p("load_mass_kg")
            ))
        }
        EffectKind::Lugre
            if !(p("bristle_coulomb_n") > 0.0
                && p("bristle_coulomb_n") <= BRISTLE_TOLERANCE * coulomb) =>
        {
            Some(format!(
                "bristles carry {:.3} N of a {coulomb:.3} N Coulomb level",
                p("bristle_coulomb_n")
            ))
        }
        EffectKind::Lugre if p("bristle_damping_n_s_m") < 0.0 => Some(format!(
            "bristle damping {:.3} N·s/m is negative",
            p("bristle_damping_n_s_m")
        )),
        EffectKind::AsymmetricViscous if p("viscous_difference_n_s_m").abs() >= viscous => {
            Some(format!(
                "a viscous difference of {:.3} makes the {viscous:.3} N·s/m viscous friction \
                 negative in one direction",
                p("viscous_difference_n_s_m")
            ))
        }
        EffectKind::Stribeck if p("peak_minus_coulomb_n") <= -coulomb => Some(format!(
            "{:.3} N below a {coulomb:.3} N Coulomb level: friction below zero at low speed",
            p("peak_minus_coulomb_n")
        )),
        _ => None,
    }
}

/// Inverse dynamics needs motion: a hundred kept samples at least.
pub(crate) fn enough_motion(s: &Samples, r: &Record) -> IdentResult<()> {
    if s.force.len() < 100 {
        return Err(IdentError::Input(format!(
            "{}: {} of {} samples move faster than {:.3e} m/s outside the standstill guard: \
             need 100",
            r.name,
            s.force.len(),
            r.position.len(),
            s.min_speed
        )));
    }
    Ok(())
}

/// The position filter must pass below the record's Nyquist frequency.
pub(crate) fn check_rate(r: &Record, args: &IdentOptions) -> IdentResult<()> {
    if args.cutoff_hz >= 0.5 / r.dt_s {
        return Err(IdentError::Input(format!(
            "{}: --cutoff-hz {} must be below the record's Nyquist frequency {:.1} Hz",
            r.name,
            args.cutoff_hz,
            0.5 / r.dt_s
        )));
    }
    Ok(())
}

/// Parameters a user reads more easily than the regressors' coefficients; `coulomb`: the
/// symmetric Coulomb coefficient of the same fit.
fn derived_params(effect: EffectKind, params: &mut BTreeMap<String, f64>, coulomb: f64) {
    let p = |params: &BTreeMap<String, f64>, k: &str| params.get(k).copied().unwrap_or(f64::NAN);
    match effect {
        // With a symmetric Coulomb term beside them the three columns span two directions, and
        // least squares splits the level between them: only the sums are the data's.
        EffectKind::AsymmetricCoulomb => {
            let positive = coulomb + p(params, "coulomb_positive_n");
            let negative = coulomb + p(params, "coulomb_negative_n");
            params.insert("level_positive_n".into(), positive);
            params.insert("level_negative_n".into(), negative);
        }
        EffectKind::PositionRipple => {
            let (a, b) = (p(params, "sin_n"), p(params, "cos_n"));
            params.insert("amplitude_n".into(), a.hypot(b));
        }
        EffectKind::Lugre => {
            let sigma0 = p(params, "bristle_coulomb_n") / p(params, "presliding_m");
            params.insert("sigma0_n_m".into(), sigma0);
        }
        EffectKind::Compliance => {
            let w = std::f64::consts::TAU * p(params, "frequency_hz");
            params.insert("stiffness_n_m".into(), p(params, "load_mass_kg") * w * w);
        }
        _ => {}
    }
}
