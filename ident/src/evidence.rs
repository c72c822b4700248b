//! Evidence, not fit: one candidate on top of the model, its best shape, its least squares,
//! held-out error and information criterion, whether its coefficients are those of a physical
//! axis, and the numbers the report gives for it.

use std::collections::BTreeMap;

use hil_rig::effects::{BRISTLE_TOLERANCE, DeclaredTerm, EffectKind, MAX_HARMONICS, legendre};
use hil_rig::learned::{Multiplier, Variable};

use crate::diagnostics::{share_by, share_by_state};
use crate::learned::{Learned, LearnedTable};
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
    let Some((_, extra)) = term_columns(s, Term::Effect(effect), &shape) else {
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
    let mine = trial.coefficients_of(trial.terms.len() - 1);
    let mut params: BTreeMap<String, f64> = names[mine.clone()]
        .iter()
        .zip(&theta[mine])
        .map(|(n, t)| (n.clone(), *t))
        .collect();
    for (name, v) in effect.shape().iter().zip(&shape) {
        params.insert(name.to_string(), *v);
    }
    let ranges = effect.shape_ranges(&s.extents());
    let declared = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .map_or(0.0, |i| theta[i])
    };
    let declared_at = Declared {
        coulomb_n: declared("coulomb_n"),
        viscous_n_s_m: declared("viscous_n_s_m"),
        span_s: (
            s.t.first().copied().unwrap_or(0.0),
            s.t.last().copied().unwrap_or(0.0),
        ),
    };
    derived_params(effect, &mut params, &declared_at);
    let at_edge = ranges.and_then(|dims| {
        dims.iter().zip(&shape).find_map(|(d, v)| {
            d.at_edge(*v).then(|| {
                format!(
                    "{} = {v:.4e} at the edge of its range [{:.4e}, {:.4e}]: no optimum inside",
                    d.name, d.lo, d.hi
                )
            })
        })
    });
    let no_loop = (effect == EffectKind::BoucWen)
        .then(|| {
            let mine = trial.coefficients_of(trial.terms.len() - 1);
            no_loop(s, &theta[mine.clone()], &cols[mine])
        })
        .flatten();
    let not_a_disturbance = (effect == EffectKind::PeriodicDisturbance)
        .then(|| {
            let mine = trial.coefficients_of(trial.terms.len() - 1);
            motion_dependent(s, &theta[mine.clone()], &cols[mine])
                .or_else(|| not_stationary(s, base_cols, &cols[base_cols.len()..]))
        })
        .flatten();
    Ok(Outcome::Scored(Box::new(Candidate {
        unphysical: unphysical(effect, &params, declared, largest_load(s))
            .or(at_edge)
            .or(no_loop)
            .or(not_a_disturbance),
        term: Term::Effect(effect),
        params,
        trial,
        score,
        harmonic: None,
        table: None,
    })))
}

/// A free-form term on top of `model`: its knot count chosen by held-out error among the
/// counts its variable allows. `None` when the record cannot place its knots (no load, a
/// direction never moved) or the model already spans it.
pub(crate) fn evaluate_learned(
    model: &Model,
    s: &Samples,
    learned: Learned,
    base_cols: &[Vec<f64>],
) -> IdentResult<Option<Candidate>> {
    if learned.needs_load() && !s.has_load {
        return Ok(None);
    }
    let all: Vec<usize> = (0..s.force.len()).collect();
    let mut best: Option<(f64, Vec<f64>, Vec<Vec<f64>>)> = None;
    for &count in learned.knot_counts() {
        let Some(knots) = learned.knots(s, count) else {
            continue;
        };
        let Some((_, extra)) = term_columns(s, Term::Learned(learned), &knots) else {
            continue;
        };
        if extra.is_empty() || spanned(base_cols, &extra) {
            continue;
        }
        let mut cols = base_cols.to_vec();
        cols.extend(extra);
        let cv = cv_rms(&cols, &s.force);
        if best.as_ref().is_none_or(|b| cv < b.0) {
            best = Some((cv, knots, cols));
        }
    }
    let Some((cv, knots, cols)) = best else {
        return Ok(None);
    };
    let Some(f) = lstsq(&cols, &s.force, &all) else {
        return Ok(None);
    };
    let mut trial = model.clone();
    trial.terms.push((Term::Learned(learned), knots.clone()));
    let mine = trial.coefficients_of(trial.terms.len() - 1);
    // A force of time alone that is a function of the motion or follows the measured load is
    // the trace of something else, as for a periodic disturbance.
    let unphysical = if learned.variable == Variable::Time && learned.times == Multiplier::One {
        motion_dependent(s, &f.theta[mine.clone()], &cols[mine.clone()])
    } else {
        let force: Vec<f64> = (0..s.force.len())
            .map(|i| mine.clone().map(|j| f.theta[j] * cols[j][i]).sum())
            .collect();
        // What the model leaves, when it is mostly a line in the load, is the load's gain
        // taken wrong: no table is the answer to that.
        let left: Vec<f64> = lstsq(base_cols, &s.force, &all).map_or_else(Vec::new, |b| {
            (0..s.force.len())
                .map(|i| {
                    s.force[i]
                        - base_cols
                            .iter()
                            .zip(&b.theta)
                            .map(|(c, t)| c[i] * t)
                            .sum::<f64>()
                })
                .collect()
        });
        load_gain_wrong(s, &left)
            .or_else(|| {
                if learned.variable == Variable::Load {
                    None
                } else {
                    follows_the_load(s, &force)
                }
            })
            .or_else(|| {
                (learned.variable == Variable::Input)
                    .then(|| stands_in_for_the_motion(s, base_cols, &cols[base_cols.len()..]))
                    .flatten()
            })
    };
    let values = learned.values(&knots, &f.theta[mine]);
    // A declared stiffness and a position spring share the coefficient's name.
    let spring_n_m: f64 = model
        .terms
        .iter()
        .filter(|(term, _)| !term.needs_load() || s.has_load)
        .flat_map(|(term, shape)| term.coefficient_names(shape))
        .zip(&f.theta)
        .filter(|(name, _)| name == "stiffness_n_m")
        .map(|(_, k)| k)
        .sum();
    let table = LearnedTable::new(learned, &knots, &values, spring_n_m);
    // Its unknowns: the table's free values, and its knot count, chosen.
    let unknowns = cols.len() + model.shape_count() + 1;
    let mut params = table.shape_params.clone();
    params.insert("knots".into(), knots.len() as f64);
    Ok(Some(Candidate {
        term: Term::Learned(learned),
        params,
        trial,
        score: Score {
            cv,
            rss: f.rss,
            bic: bic(f.rss, all.len(), unknowns),
        },
        unphysical,
        harmonic: None,
        table: Some(table),
    }))
}

/// A force periodic in time that is, on this record, a function of where and how fast the axis
/// moves is an effect of the motion at a frequency the motion has (a friction curve under a
/// periodic reference puts lines at the motion's harmonics and their sums), not a disturbance
/// of its own: half its variance in the means of 8 × 8 cells of position and velocity. A real
/// disturbance, incommensurate with the motion, averages out in every cell.
fn motion_dependent(s: &Samples, theta: &[f64], cols: &[Vec<f64>]) -> Option<String> {
    let force: Vec<f64> = (0..s.force.len())
        .map(|i| theta.iter().zip(cols).map(|(t, c)| t * c[i]).sum())
        .collect();
    let share = share_by_state(&s.q, &s.qd, &force);
    if share > 0.5 {
        return Some(format!(
            "{:.0} % of its force is a function of position and velocity on this record: an \
             effect of the motion at a frequency the motion has, not a disturbance of its own",
            share * 100.0
        ));
    }
    follows_the_load(s, &force)
}

/// The drive's command is, by the axis's own equation, a function of its motion
/// (`u ≈ M·q̈ + Fv·q̇ + k·q` and whatever the motion adds), so a table of the command can take
/// up a term of the motion that the declared model lacks — an oscillator's spring, learned as a
/// gain that sags to nothing; a hysteresis that stiffens with its amplitude, learned as a gain
/// that sags at large commands. Such a table is not the drive's static map: with the motion's
/// terms beside it — its linear terms (mass, damping, spring) and free-form terms of its
/// position, the position's history, its velocity and its acceleration — it must still explain
/// 5 % of what they leave.
fn stands_in_for_the_motion(
    s: &Samples,
    base_cols: &[Vec<f64>],
    table: &[Vec<f64>],
) -> Option<String> {
    let mut with_motion = base_cols.to_vec();
    let mut added = Vec::new();
    for term in DeclaredTerm::LINEAR_IN_THE_MOTION {
        let (_, columns) = term_columns(s, Term::Declared(term), &[])?;
        if !spanned(&with_motion, &columns) {
            with_motion.extend(columns);
            added.push(term.name().to_string());
        }
    }
    for (variable, count) in MOTION_TABLES {
        let motion = Learned {
            variable,
            times: Multiplier::One,
        };
        let Some(knots) = motion.knots(s, count) else {
            continue;
        };
        let Some((_, columns)) = term_columns(s, Term::Learned(motion), &knots) else {
            continue;
        };
        if !columns.is_empty() && !spanned(&with_motion, &columns) {
            with_motion.extend(columns);
            added.push(format!("a table of {}", variable.name()));
        }
    }
    if added.is_empty() {
        return None;
    }
    let all: Vec<usize> = (0..s.force.len()).collect();
    let motion = lstsq(&with_motion, &s.force, &all)?;
    let mut both = with_motion;
    both.extend(table.iter().cloned());
    let with_table = lstsq(&both, &s.force, &all)?;
    let share = 1.0 - with_table.rss / motion.rss.max(f64::MIN_POSITIVE);
    (share < 0.05).then(|| {
        format!(
            "with the motion's terms beside it ({}) it explains {:.1} % of what they leave: it \
             stands in for a term of the motion the declared model lacks, not the drive's \
             static map",
            added.join(", "),
            share * 100.0
        )
    })
}

/// A hysteresis has a loop: the part of its force that no function of the position alone
/// carries (a table of position, 12 knots, its line and constant with it) must be a tenth of
/// its force (rms) or more. Its shape near zero makes the hysteresis a spring, which the
/// library names as one.
fn no_loop(s: &Samples, theta: &[f64], cols: &[Vec<f64>]) -> Option<String> {
    let n = s.force.len();
    let force: Vec<f64> = (0..n)
        .map(|i| theta.iter().zip(cols).map(|(t, c)| t * c[i]).sum())
        .collect();
    let table = Learned {
        variable: Variable::Position,
        times: Multiplier::One,
    };
    let knots = table.knots(s, 12)?;
    let (_, mut of_position) = term_columns(s, Term::Learned(table), &knots)?;
    of_position.push(s.q.clone());
    of_position.push(vec![1.0; n]);
    let all: Vec<usize> = (0..n).collect();
    let fit = lstsq(&of_position, &force, &all)?;
    let total: f64 = force.iter().map(|f| f * f).sum();
    let share = (fit.rss / total.max(f64::MIN_POSITIVE)).sqrt();
    (share < 0.1).then(|| {
        format!(
            "no loop: all but {:.1} % of its force (rms) is a function of position, a spring",
            share * 100.0
        )
    })
}

/// The motion's free-form terms an input table is judged beside, with their knot counts (a
/// velocity table's per side): tables fine enough for a smooth curve, not for the record.
const MOTION_TABLES: [(Variable, usize); 4] = [
    (Variable::Position, 8),
    (Variable::PositionHistory, 6),
    (Variable::Velocity, 4),
    (Variable::Acceleration, 8),
];

/// A force mostly a line in the load is the load's gain or sign taken wrong,
/// which the diagnostics tell with the factor it wants.
fn load_gain_wrong(s: &Samples, force: &[f64]) -> Option<String> {
    let load = s.full_load.as_ref()?;
    let load = s.column(|k| load[k]);
    // About their means: the model's offset takes the load's mean with it.
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
    let (lm, fm) = (mean(&load), mean(force));
    let (lf, ll, ff) = load
        .iter()
        .zip(force)
        .fold((0.0, 0.0, 0.0), |(lf, ll, ff), (l, f)| {
            let (l, f) = (l - lm, f - fm);
            (lf + l * f, ll + l * l, ff + f * f)
        });
    let share = lf * lf / (ll * ff).max(f64::MIN_POSITIVE);
    (share > 0.5).then(|| {
        format!(
            "{:.0} % of the residual is proportional to the measured load: the load's gain or \
             sign is wrong (see `unexplained` against load)",
            share * 100.0
        )
    })
}

/// A force (at the kept samples) that follows the measured load is the load itself, taken with
/// the wrong gain or sign.
fn follows_the_load(s: &Samples, force: &[f64]) -> Option<String> {
    let load = s.full_load.as_ref()?;
    let load = s.column(|k| load[k]);
    let share = share_by(&load, force);
    (share > 0.5).then(|| {
        format!(
            "{:.0} % of its force follows the measured load: the load's gain or sign is wrong \
             (see `unexplained` against load)",
            share * 100.0
        )
    })
}

/// A disturbance periodic in time keeps its amplitude and phase (a fan, a neighbouring
/// machine, the mains): fitted on the first and on the second half of the record, its phasors
/// must differ by less than half the larger. A line that grows or turns over the record is
/// the trace of something else (a coefficient that drifts, under motion of nearly that
/// frequency).
fn not_stationary(s: &Samples, base_cols: &[Vec<f64>], extra: &[Vec<f64>]) -> Option<String> {
    let n = s.force.len();
    let half = |rows: Vec<usize>| -> Option<(f64, f64)> {
        let mut cols = base_cols.to_vec();
        cols.extend(extra.iter().cloned());
        let fit = lstsq(&cols, &s.force, &rows)?;
        let at = base_cols.len();
        Some((fit.theta[at], fit.theta[at + 1]))
    };
    let (a, b) = (half((0..n / 2).collect())?, half((n / 2..n).collect())?);
    let difference = (a.0 - b.0).hypot(a.1 - b.1);
    let larger = a.0.hypot(a.1).max(b.0.hypot(b.1));
    (difference > 0.5 * larger).then(|| {
        format!(
            "not stationary: amplitude {:.3} N in the first half of the record, {:.3} N in the \
             second, phasors {:.0} % of the larger apart",
            a.0.hypot(a.1),
            b.0.hypot(b.1),
            100.0 * difference / larger
        )
    })
}

/// One more harmonic of the ripple the model has (the screw lead's even harmonics, a cogging
/// shape): the same period, the next sine and cosine. `None` without a ripple, or at
/// [`MAX_HARMONICS`].
pub(crate) fn evaluate_harmonic(model: &Model, s: &Samples) -> IdentResult<Option<Candidate>> {
    let Some(at) = model
        .terms
        .iter()
        .position(|t| t.0 == Term::Effect(EffectKind::PositionRipple))
    else {
        return Ok(None);
    };
    let period = model.terms[at].1[0];
    let harmonics = model.terms[at].1.get(1).map_or(1, |h| *h as usize);
    if harmonics >= MAX_HARMONICS {
        return Ok(None);
    }
    let mut trial = model.clone();
    trial.terms[at].1 = vec![period, (harmonics + 1) as f64];
    let (names, cols) = trial.columns(s)?;
    let all: Vec<usize> = (0..s.force.len()).collect();
    let Some(f) = lstsq(&cols, &s.force, &all) else {
        return Ok(None);
    };
    let score = Score {
        cv: cv_rms(&cols, &s.force),
        rss: f.rss,
        bic: bic(f.rss, all.len(), cols.len() + trial.shape_count()),
    };
    let ripple = trial.coefficients_of(at);
    let mut params: BTreeMap<String, f64> = names[ripple.clone()]
        .iter()
        .zip(&f.theta[ripple])
        .map(|(n, t)| (n.clone(), *t))
        .collect();
    params.insert("period_m".into(), period);
    params.insert("harmonics".into(), (harmonics + 1) as f64);
    derived_params(
        EffectKind::PositionRipple,
        &mut params,
        &Declared::default(),
    );
    Ok(Some(Candidate {
        term: Term::Effect(EffectKind::PositionRipple),
        params,
        trial,
        score,
        unphysical: None,
        harmonic: Some(harmonics + 1),
        table: None,
    }))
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
    /// A library effect, or a free-form table.
    pub(crate) term: Term,
    pub(crate) params: BTreeMap<String, f64>,
    pub(crate) trial: Model,
    pub(crate) score: Score,
    /// Why the fit cannot be the effect: coefficients no physical axis has, or a shape at
    /// the edge of its searched range.
    pub(crate) unphysical: Option<String>,
    /// The ripple's harmonic this candidate adds, when it adds one to the model's ripple
    /// rather than a new effect.
    pub(crate) harmonic: Option<usize>,
    /// A free-form term's table and its shape.
    pub(crate) table: Option<LearnedTable>,
}

impl Candidate {
    /// The free-form term it is judged against (its own kind for a free-form one).
    pub(crate) fn variables(&self) -> Learned {
        match self.term {
            Term::Learned(l) => l,
            Term::Effect(kind) => Learned::competitor_of(kind),
            Term::Declared(_) => Learned::competitor_of(EffectKind::Stribeck),
        }
    }

    /// How the report names it: the effect, or `learned` with its variable.
    pub(crate) fn label(&self) -> String {
        match self.term {
            Term::Learned(l) => format!("learned ({})", l.label()),
            t => t.name().to_string(),
        }
    }
}

pub(crate) fn found_entry(
    c: &Candidate,
    share: f64,
    evidence: String,
    alternatives: Vec<String>,
) -> Found {
    Found {
        effect: c.term.name().to_string(),
        params: c.params.clone(),
        share_of_residual: share,
        alternatives,
        evidence,
        learned: c.table.clone(),
        free_form: None,
        instead_of: Vec::new(),
    }
}

/// Coefficients no axis can have: a load mass that is negative or more than the whole, bristles
/// that carry more Coulomb friction than there is, negative bristle damping, a viscous
/// coefficient negative in one direction, friction below zero at low speed, a negative drag. Such a fit describes
/// something else the record holds (a delay, the processing), not this effect.
fn unphysical(
    effect: EffectKind,
    params: &BTreeMap<String, f64>,
    declared: impl Fn(&str) -> f64,
    largest_load: f64,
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
        // A passive spring (a cable carrier, a bellows, a return spring) pulls the axis back;
        // a negative one describes something else (a load taken with the wrong sign, drift).
        EffectKind::PositionSpring if p("stiffness_n_m") < 0.0 => Some(format!(
            "a stiffness of {:.3} N/m is negative: no passive spring pushes the axis away",
            p("stiffness_n_m")
        )),
        // A hysteresis stiffens the axis against its motion; a negative α drives it.
        EffectKind::BoucWen if p("hysteresis_stiffness_n_m") <= 0.0 => Some(format!(
            "a hysteresis stiffness of {:.3} N/m is not positive: no hysteresis pushes the axis \
             along its motion",
            p("hysteresis_stiffness_n_m")
        )),
        // A friction profile cannot take the Coulomb level below zero anywhere on the travel.
        EffectKind::PositionCoulomb => {
            let lowest = (0..=200)
                .map(|i| {
                    let x = -1.0 + 0.01 * i as f64;
                    coulomb
                        + (1..=4)
                            .map(|k| p(&format!("profile_{k}_n")) * legendre(k, x))
                            .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min);
            (lowest <= 0.0).then(|| {
                format!(
                    "the profile takes a {coulomb:.3} N Coulomb level to {lowest:.3} N on the \
                     travel: friction below zero"
                )
            })
        }
        // Friction that grows with the load cannot fall below zero at the largest load.
        EffectKind::LoadCoulomb if coulomb + p("coulomb_per_load") * largest_load <= 0.0 => {
            Some(format!(
                "{:.4} per newton of load takes a {coulomb:.3} N Coulomb level below zero at \
                 the largest load, {largest_load:.1} N",
                p("coulomb_per_load")
            ))
        }
        // A fluid's drag grows with speed; a negative one describes something else the record
        // holds (friction that falls at some speed, a wrong gain).
        EffectKind::QuadraticDrag if p("n_s2_m2") < 0.0 => Some(format!(
            "a quadratic drag of {:.3} N·s²/m² is negative",
            p("n_s2_m2")
        )),
        _ => None,
    }
}

/// The largest magnitude of the measured load at the kept samples (0 without one).
fn largest_load(s: &Samples) -> f64 {
    s.full_load.as_ref().map_or(0.0, |l| {
        s.index.iter().fold(0.0_f64, |m, &k| m.max(l[k].abs()))
    })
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

/// What derived parameters need of the same fit and record.
#[derive(Default)]
struct Declared {
    /// The symmetric Coulomb and viscous coefficients beside the effect.
    coulomb_n: f64,
    viscous_n_s_m: f64,
    /// The first and last kept sample's time [s].
    span_s: (f64, f64),
}

/// Parameters a user reads more easily than the regressors' coefficients.
fn derived_params(effect: EffectKind, params: &mut BTreeMap<String, f64>, declared: &Declared) {
    let coulomb = declared.coulomb_n;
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
            for h in 2..=MAX_HARMONICS {
                if let (Some(a), Some(b)) = (
                    params.get(&format!("sin_{h}_n")).copied(),
                    params.get(&format!("cos_{h}_n")).copied(),
                ) {
                    params.insert(format!("amplitude_{h}_n"), a.hypot(b));
                }
            }
        }
        EffectKind::PeriodicDisturbance => {
            let (a, b) = (p(params, "sin_n"), p(params, "cos_n"));
            params.insert("amplitude_n".into(), a.hypot(b));
        }
        // The viscous coefficient over the record: the declared one is its value at t = 0.
        EffectKind::ViscousDrift => {
            let rate = p(params, "n_s_m_per_s");
            let (start, end) = declared.span_s;
            params.insert(
                "viscous_n_s_m_at_start".into(),
                declared.viscous_n_s_m + rate * start,
            );
            params.insert(
                "viscous_n_s_m_at_end".into(),
                declared.viscous_n_s_m + rate * end,
            );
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
