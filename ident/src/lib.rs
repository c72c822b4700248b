//! Identification of an axis from a measured record (`hil ident --data`): from the record to
//! the effect the declared model lacks, with the evidence for it.
//!
//! The method, module by module:
//! - [`record`]: the columns of a CSV file or an MCAP recording, checked;
//! - [`signal`]: the equation-error samples of inverse dynamics as the EMPS benchmark's IDIM-LS
//!   computes them (zero-phase Butterworth, central differences, parallel anti-alias
//!   decimation, standstill left out), with the drive's hold and delay accounted for;
//! - [`model`]: the declared terms and the effects, as regressor columns (each effect's
//!   definition is `hil_rig::effects`'s, the one `[[rig.effects]]` simulates);
//! - [`regression`]: least squares, held-out error over contiguous blocks, BIC;
//! - [`search`]: each candidate's shape, over the range its kind gives for the record;
//! - [`evidence`]: a candidate accepted only on evidence (a share of the residual and of the
//!   force, held-out error, the information criterion, physical coefficients), greedily;
//! - [`simulate`]: both models open loop and in closed loop with the rig's cascade;
//! - [`report`]: the JSON report, the Markdown and figures, the improved model as a loop file;
//! - [`friction`]: the load simulator's friction identification on its simulated bench.

pub mod diagnostics;
pub mod errors;
pub mod evidence;
pub mod friction;
pub mod learned;
pub mod model;
pub mod record;
pub mod refine;
pub mod regression;
pub mod report;
pub mod search;
pub mod signal;
pub mod simulate;
pub mod study;

use std::path::PathBuf;

use hil_rig::effects::{DeclaredTerm, EffectKind};

use crate::diagnostics::diagnose;
use crate::evidence::{
    Candidate, Outcome, Round, Score, check_rate, enough_motion, evaluate, evaluate_harmonic,
    evaluate_learned, found_entry, in_parallel,
};
use crate::learned::Learned;
use crate::model::{Model, Term, fit};
use crate::record::{InputHold, Record, read_record};
use crate::refine::{Criterion, Refined, refine};
use crate::regression::{bic, cv_rms, lstsq};
use crate::report::{
    Equivalent, Found, FreeForm, IdentReport, NotGeneralising, RefinedReport, TestReport,
    Validation,
};
use crate::signal::{Samples, samples};
use crate::simulate::{Evidence, compare, measure};

#[derive(Debug, thiserror::Error)]
pub enum IdentError {
    /// What the user gave is at fault: a file, a column, an option.
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Figure(#[from] hil_figures::FigureError),
    #[error("writing {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Toml(#[from] toml::ser::Error),
}

impl IdentError {
    pub fn input(e: impl std::fmt::Display) -> IdentError {
        IdentError::Input(e.to_string())
    }
}

pub type IdentResult<T> = Result<T, IdentError>;

/// What identification reads and how; each field is the `hil ident` flag of the same name
/// (the messages name the flags).
#[derive(Debug, Clone)]
pub struct IdentOptions {
    /// The record: a CSV (header of column names, `#` comments) or an MCAP from `hil up`
    /// (columns `<stream>.<field>`).
    pub data: PathBuf,
    /// A second record to validate on (the fit is not repeated on it).
    pub validate: Option<PathBuf>,
    /// Records the model is only judged on (a benchmark's test data): no choice is made with
    /// them.
    pub tests: Vec<PathBuf>,
    /// Test records of one period of a periodic steady state, judged on a second period.
    pub periodic_tests: Vec<PathBuf>,
    pub time: String,
    /// A record without a time column: its sample rate [Hz] (`time` is then not read).
    pub sample_rate_hz: Option<f64>,
    /// The rows of `data` to use (0-based, half-open, counted after the header): a
    /// benchmark's split of one file into training and test.
    pub rows: Option<std::ops::Range<usize>>,
    /// The rows of `validate` to use.
    pub validate_rows: Option<std::ops::Range<usize>>,
    /// Samples at the start of each record that the open-loop simulation's rms leaves out
    /// (a benchmark's state-initialisation window: EMPS 20, Silverbox 50).
    pub init_window: usize,
    /// The drive command; times `input_gain` it is the force or torque on the axis.
    pub input: String,
    pub input_gain: f64,
    /// How the recorded input acts between samples.
    pub input_hold: InputHold,
    /// Whole samples between the recorded input and the force it makes (a drive's transport
    /// delay); the hold over one sample is always accounted for. `None`: the one of 0–3 that
    /// leaves the declared model the smallest equation error.
    pub input_delay_samples: Option<usize>,
    /// The measured position.
    pub output: String,
    /// A measured external force on the axis, positive along positive motion.
    pub load: Option<String>,
    /// Times `load` it is a force or torque on the axis.
    pub load_gain: f64,
    /// The structure the user believes in.
    pub declared: Vec<DeclaredTerm>,
    /// Cut-off of the zero-phase low-pass filter [Hz].
    pub cutoff_hz: f64,
    /// Keep every n-th sample after filtering.
    pub decimate: usize,
    /// Exclude samples slower than this share of the record's largest speed.
    pub min_speed_share: f64,
    /// An effect must explain at least this share of the drive force (rms) to be reported.
    pub min_force_share: f64,
    /// Also exclude samples this close to a slow one [ms]; `None`: one period of the cut-off.
    pub standstill_guard_ms: Option<f64>,
    /// The position reference of a closed-loop record, for the closed-loop simulations.
    pub reference: Option<String>,
    /// A column of the validation record added to the controller's output after its
    /// saturation, in its unit, for its closed-loop simulation (the EMPS pulses).
    pub validate_input_disturbance: Option<String>,
    /// Candidates not to try (to see what the residual says without them).
    pub without: Vec<EffectKind>,
    /// Leave the free-form terms out (`--without learned`): no competitor, nothing learned.
    pub without_learned: bool,
    /// With `validate`: keep the effects that make the validation record worse.
    pub keep_all: bool,
    /// After the search, refine the model's coefficients by its simulation error on the fit
    /// record (the model written is then the refined one).
    pub refine: Option<Criterion>,
}

impl IdentOptions {
    /// The options of `hil ident --data FILE` with every other flag at its default.
    pub fn of(data: PathBuf) -> IdentOptions {
        IdentOptions {
            data,
            validate: None,
            tests: Vec::new(),
            periodic_tests: Vec::new(),
            time: "t_s".into(),
            sample_rate_hz: None,
            rows: None,
            validate_rows: None,
            init_window: 20,
            input: "vir_V".into(),
            input_gain: 1.0,
            input_hold: InputHold::Zoh,
            input_delay_samples: None,
            output: "qm_m".into(),
            load: None,
            load_gain: 1.0,
            declared: DeclaredTerm::RIGID_AXIS.to_vec(),
            cutoff_hz: 100.0,
            decimate: 10,
            min_speed_share: 0.02,
            min_force_share: 0.005,
            standstill_guard_ms: None,
            reference: None,
            validate_input_disturbance: None,
            without: Vec::new(),
            without_learned: false,
            keep_all: false,
            refine: None,
        }
    }
}

/// Rows as `A..B` (0-based, B excluded), as `--rows` gives them.
pub fn parse_rows(text: &str) -> IdentResult<std::ops::Range<usize>> {
    let bad = || {
        IdentError::Input(format!(
            "rows `{text}`: expected A..B, the first row and one past the last (0-based)"
        ))
    };
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let (a, b): (usize, usize) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if b <= a {
        return Err(bad());
    }
    Ok(a..b)
}

/// The declared terms by name, as `--declared` gives them.
pub fn parse_declared(names: &[String]) -> IdentResult<Vec<DeclaredTerm>> {
    names
        .iter()
        .map(|name| {
            DeclaredTerm::from_name(name).ok_or_else(|| {
                IdentError::Input(format!(
                    "--declared {name}: known terms are inertia, viscous, coulomb, offset, stiffness"
                ))
            })
        })
        .collect()
}

/// The candidates by name, as `--without` gives them (`learned`: the free-form terms), and
/// whether the free-form terms are left out.
pub fn parse_effects(names: &[String]) -> IdentResult<(Vec<EffectKind>, bool)> {
    let effects = names
        .iter()
        .filter(|name| *name != "learned")
        .map(|name| {
            EffectKind::from_name(name).ok_or_else(|| {
                IdentError::Input(format!(
                    "--without {name}: known effects are {}, and learned (the free-form terms)",
                    EffectKind::ALL.map(|e| e.name()).join(", ")
                ))
            })
        })
        .collect::<IdentResult<_>>()?;
    Ok((effects, names.iter().any(|n| n == "learned")))
}

/// What a long identification tells as it goes.
pub trait Progress: Sync {
    fn round(&self, _round: usize) {}
    fn candidate(&self) {}
}

impl Progress for () {}

/// Identifies the effects `args.data` holds beyond the declared model, with their evidence;
/// `progress` hears of every round and candidate (the search takes seconds).
pub fn identify(
    args: &IdentOptions,
    progress: &dyn Progress,
) -> IdentResult<(IdentReport, Evidence)> {
    check_options(args)?;
    let record = read_record(&args.data, args, args.rows.clone(), None)?;
    check_rate(&record, args)?;
    // The test records are read before the search, so that one that cannot be read says so at
    // once rather than after it.
    let test_records = args
        .tests
        .iter()
        .map(|p| (p, false))
        .chain(args.periodic_tests.iter().map(|p| (p, true)))
        .map(|(path, periodic)| -> IdentResult<(Record, bool)> {
            let r = read_record(path, args, None, None)?;
            check_rate(&r, args)?;
            Ok((if periodic { r.one_period_twice() } else { r }, periodic))
        })
        .collect::<IdentResult<Vec<_>>>()?;
    let declared = Model {
        terms: args
            .declared
            .iter()
            .map(|d| (Term::Declared(*d), Vec::new()))
            .collect(),
    };
    let (delay, s) = choose_delay(&record, args, &declared)?;
    let (names, theta, _) = fit(&declared, &s)?;
    let declared_params = names.iter().cloned().zip(theta.iter().copied()).collect();
    let search = greedy(declared.clone(), &s, args, progress)?;
    let validation_record = match &args.validate {
        Some(v) => {
            let r = read_record(
                v,
                args,
                args.validate_rows.clone(),
                args.validate_input_disturbance.as_ref(),
            )?;
            check_rate(&r, args)?;
            let sv = samples(&r, args, delay);
            enough_motion(&sv, &r)?;
            Some((r, sv))
        }
        None => None,
    };
    // What the residual still holds is judged on the record the search ran on, with
    // everything it found.
    let (_, theta_searched, searched_errors) = fit(&search.model, &s)?;
    let diagnostics = diagnose(&search.model, &theta_searched, &s, &record)?;
    let force_rms = searched_errors.force_rms_n / (searched_errors.force_relerr_pct / 100.0);
    let unexplained = diagnostics.unexplained(force_rms);
    let (model, not_generalising) = match &validation_record {
        Some((r, sv)) => {
            let (kept, judged) = generalising(&declared, &search, &s, (sv, r), args.keep_all)?;
            (kept, Some(judged))
        }
        None => (search.model.clone(), None),
    };
    let (_, theta_after, _) = fit(&model, &s)?;
    let (before, after, fit_evidence) =
        compare((&declared, &theta), (&model, &theta_after), &s, &record)?;
    let (validation, validation_evidence) = match &validation_record {
        Some((r, sv)) => {
            let (before, after, evidence) =
                compare((&declared, &theta), (&model, &theta_after), sv, r)?;
            (Some(Validation { before, after }), Some(evidence))
        }
        None => (None, None),
    };
    // Simulation as the judge: the coefficients moved to what the open-loop simulation of the
    // fit record wants, the shapes held; both criteria on both records.
    let refined = if let Some(criterion) = args.refine {
        refine(
            &model,
            &theta_after,
            &s,
            &record,
            criterion,
            REFINE_ITERATIONS,
        )
        .map(|refined| -> IdentResult<(RefinedReport, Refined)> {
            let fit_errors = measure(&refined.model, &refined.theta, &s, &record)?;
            let validation = match &validation_record {
                Some((r, sv)) => Some(measure(&refined.model, &refined.theta, sv, r)?),
                None => None,
            };
            let params = refined
                .model
                .qualified_names()
                .into_iter()
                .zip(refined.theta.iter().copied())
                .chain(refined.model.qualified_shapes())
                .collect();
            Ok((
                RefinedReport {
                    criterion: criterion.name().into(),
                    iterations: refined.iterations,
                    fit_rms_before: refined.rms_before,
                    fit_rms_after: refined.rms_after,
                    params,
                    fit: fit_errors,
                    validation,
                },
                refined,
            ))
        })
        .transpose()?
    } else {
        None
    };
    let (written_model, written_theta) = refined.as_ref().map_or_else(
        || (model.clone(), theta_after.clone()),
        |(_, r)| (r.model.clone(), r.theta.clone()),
    );
    let tests = test_records
        .iter()
        .map(|(r, periodic)| -> IdentResult<TestReport> {
            let periodic = *periodic;
            let st = samples(r, args, delay);
            enough_motion(&st, r)?;
            let (before, after, _) = compare((&declared, &theta), (&model, &theta_after), &st, r)?;
            let refined = match &refined {
                Some((_, refined)) => Some(measure(&refined.model, &refined.theta, &st, r)?),
                None => None,
            };
            Ok(TestReport {
                data: r.name.clone(),
                periodic,
                before,
                after,
                refined,
            })
        })
        .collect::<IdentResult<Vec<_>>>()?;
    let report = IdentReport {
        data: record.name.clone(),
        declared: args.declared.iter().map(|d| d.name().to_string()).collect(),
        declared_params,
        input_delay_samples: delay,
        found: search.found,
        equivalent: search.equivalent,
        rejected: search.rejected,
        not_generalising,
        unexplained,
        diagnostics,
        before,
        after,
        validation,
        refined: refined.map(|(r, _)| r),
        tests,
    };
    let evidence = Evidence {
        axis: written_model.axis(&written_theta, &s),
        fit: fit_evidence,
        validation: validation_evidence,
    };
    Ok((report, evidence))
}

/// Levenberg–Marquardt steps of the refinement by simulation error at most.
const REFINE_ITERATIONS: usize = 30;

/// Options a record cannot be identified with, named by their flags.
fn check_options(args: &IdentOptions) -> IdentResult<()> {
    if !(args.cutoff_hz > 0.0
        && args.input_gain.is_finite()
        && args.load_gain.is_finite()
        && args.decimate >= 1)
    {
        return Err(IdentError::Input(
            "--cutoff-hz must be positive, --input-gain and --load-gain finite, --decimate at \
             least 1"
                .into(),
        ));
    }
    if args
        .standstill_guard_ms
        .is_some_and(|g| !(g.is_finite() && g >= 0.0))
    {
        return Err(IdentError::Input(
            "--standstill-guard-ms must be zero or positive".into(),
        ));
    }
    if args.refine == Some(Criterion::ClosedLoop) && args.reference.is_none() {
        return Err(IdentError::Input(
            "--refine closed-loop simulates the loop from the reference: give --reference".into(),
        ));
    }
    // A Stribeck curve is searched between the slowest kept speed and a fifth of the top.
    if !(args.min_speed_share > 0.0 && args.min_speed_share < 0.2) {
        return Err(IdentError::Input(format!(
            "--min-speed-share {}: must be above 0 and below 0.2",
            args.min_speed_share
        )));
    }
    if !(args.min_force_share.is_finite() && args.min_force_share >= 0.0) {
        return Err(IdentError::Input(
            "--min-force-share must be zero or positive".into(),
        ));
    }
    for (i, term) in args.declared.iter().enumerate() {
        if args.declared[..i].contains(term) {
            return Err(IdentError::Input(format!(
                "--declared: `{}` is named twice",
                term.name()
            )));
        }
    }
    Ok(())
}

/// The input delay (0–3 samples unless given) that leaves the smallest equation error, and
/// the samples with it. The delay is the drive's, not the model's: it is chosen with the
/// declared terms and the linear terms of the motion the declaration lacks (mass, damping,
/// spring), so that a declared model that misses one does not pick a delay to make up for
/// it — an oscillator declared without its spring picked 2 samples where its input has none,
/// and a table of the input then took up what the spring leaves.
fn choose_delay(
    record: &Record,
    args: &IdentOptions,
    model: &Model,
) -> IdentResult<(usize, Samples)> {
    let delays = match args.input_delay_samples {
        Some(d) => d..=d,
        None => 0..=3,
    };
    let mut judge = model.clone();
    for term in DeclaredTerm::LINEAR_IN_THE_MOTION {
        if !judge.terms.iter().any(|t| t.0 == Term::Declared(term)) {
            judge.terms.push((Term::Declared(term), Vec::new()));
        }
    }
    let mut best: Option<(f64, usize, Samples)> = None;
    for delay in delays {
        let s = samples(record, args, delay);
        enough_motion(&s, record)?;
        let (_, _, e) = fit(&judge, &s)?;
        if best.as_ref().is_none_or(|b| e.force_relerr_pct < b.0) {
            best = Some((e.force_relerr_pct, delay, s));
        }
    }
    let Some((_, delay, s)) = best else {
        return Err(IdentError::Input("no input delay to try".into()));
    };
    enough_motion(&s, record)?;
    Ok((delay, s))
}

/// What the greedy search found, turned down and found equivalent, and the model it ended on.
struct Search {
    model: Model,
    found: Vec<Found>,
    rejected: Vec<Found>,
    equivalent: Vec<Equivalent>,
    /// For each found learned effect, the best library effect in its variables that passed
    /// every rule: what takes its place where it does not generalise.
    fallback: Vec<Option<(Term, Vec<f64>)>>,
}

/// Every candidate of a round on top of `model`, scored: the library's effects not tried yet
/// (those the model spans go to `equivalent` and count as tried), one more harmonic of a
/// ripple found, and the free-form terms not in the model yet.
fn candidates(
    model: &Model,
    s: &Samples,
    args: &IdentOptions,
    base_cols: &[Vec<f64>],
    (tried, tried_learned): (&mut Vec<EffectKind>, &[Learned]),
    equivalent: &mut Vec<Equivalent>,
    progress: &dyn Progress,
) -> IdentResult<Vec<Candidate>> {
    let pending: Vec<EffectKind> = EffectKind::ALL
        .into_iter()
        .filter(|e| !tried.contains(e) && !model.terms.iter().any(|t| t.0 == Term::Effect(*e)))
        .filter(|e| !e.needs_load() || s.has_load)
        .filter(|e| !args.without.contains(e))
        .collect();
    // The candidates are independent: searched on every core, merged in their order.
    let outcomes = in_parallel(&pending, |effect| {
        let outcome = evaluate(model, s, *effect, base_cols);
        progress.candidate();
        outcome
    });
    let mut scored: Vec<Candidate> = Vec::new();
    for (effect, outcome) in pending.iter().zip(outcomes) {
        match outcome? {
            Outcome::NotOnThisRecord => {}
            Outcome::Equivalent => {
                equivalent.push(Equivalent {
                    effect: effect.name().to_string(),
                    equivalent_to: format!(
                        "{} on the moving samples (the model already spans it)",
                        model
                            .terms
                            .iter()
                            .map(|t| t.0.name())
                            .collect::<Vec<_>>()
                            .join(" + ")
                    ),
                });
                tried.push(*effect);
            }
            Outcome::Scored(c) => scored.push(*c),
        }
    }
    scored.extend(evaluate_harmonic(model, s)?);
    let free_forms: Vec<Learned> = learned::CANDIDATES
        .into_iter()
        .filter(|_| !args.without_learned)
        .filter(|l| !tried_learned.contains(l))
        .filter(|l| !model.terms.iter().any(|t| t.0 == Term::Learned(*l)))
        .collect();
    for outcome in in_parallel(&free_forms, |l| evaluate_learned(model, s, *l, base_cols)) {
        scored.extend(outcome?);
    }
    Ok(scored)
}

/// Greedily, round by round, the candidate with the lowest held-out error is added while it
/// passes every rule of evidence; the last round's candidates are reported with the rule each
/// failed.
fn greedy(
    mut model: Model,
    s: &Samples,
    args: &IdentOptions,
    progress: &dyn Progress,
) -> IdentResult<Search> {
    let mut found = Vec::new();
    let mut rejected = Vec::new();
    let mut equivalent = Vec::new();
    let mut tried: Vec<EffectKind> = Vec::new();
    let mut tried_learned: Vec<Learned> = Vec::new();
    let mut fallback = Vec::new();
    let all: Vec<usize> = (0..s.force.len()).collect();
    let force_norm: f64 = s.force.iter().map(|f| f * f).sum();
    loop {
        let (_, base_cols) = model.columns(s)?;
        let base = Score {
            cv: cv_rms(&base_cols, &s.force),
            rss: lstsq(&base_cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss),
            bic: 0.0,
        };
        let base = Score {
            bic: bic(base.rss, all.len(), base_cols.len() + model.shape_count()),
            ..base
        };
        progress.round(found.len() + 1);
        let mut scored = candidates(
            &model,
            s,
            args,
            &base_cols,
            (&mut tried, &tried_learned),
            &mut equivalent,
            progress,
        )?;
        scored.sort_by(|a, b| a.score.cv.total_cmp(&b.score.cv));
        let round = Round {
            base,
            force_norm,
            min_force_share: args.min_force_share,
        };
        let share = |c: &Candidate| round.share(c);
        let fails = |c: &Candidate| round.fails(c);
        let evidence = |c: &Candidate, verdict: Option<&str>| round.evidence(c, verdict);
        // The chosen one is the best by held-out error among the physical candidates; one that
        // fits better but is not physical is reported, not used, and a better physical one that
        // fails a rule blocks the round (the data's best explanation is not good enough).
        let first_physical = match scored.iter().position(|c| c.unphysical.is_none()) {
            Some(i) => Some(named_unless_free_form_holds_more(&scored, i, s, &round)?),
            None => None,
        };
        let Some(best) = first_physical.filter(|&i| fails(&scored[i]).is_none()) else {
            for c in &scored {
                let verdict = fails(c).unwrap_or_else(|| {
                    format!(
                        "`{}` explains the residual better on held-out data and fails",
                        first_physical.map_or(String::new(), |b| scored[b].label())
                    )
                });
                rejected.push(found_entry(
                    c,
                    share(c),
                    evidence(c, Some(&verdict)),
                    Vec::new(),
                ));
            }
            break;
        };
        let chosen = &scored[best];
        // Others that the data supports almost as well (90 % of the best's held-out gain)
        // are named beside it: the record cannot tell them apart.
        let alternatives: Vec<String> = scored
            .iter()
            .enumerate()
            .filter(|(i, c)| {
                *i != best
                    && c.unphysical.is_none()
                    && c.table.is_none()
                    && base.cv - c.score.cv >= 0.9 * (base.cv - chosen.score.cv)
            })
            .map(|(_, c)| c.label())
            .collect();
        let mut entry = found_entry(chosen, share(chosen), evidence(chosen, None), alternatives);
        against_free_form(&mut entry, chosen, &scored);
        match chosen.harmonic {
            // A harmonic refines the ripple already found: one effect, its evidence grown.
            Some(h) => {
                if let Some(ripple) = found
                    .iter_mut()
                    .find(|f: &&mut Found| f.effect == entry.effect)
                {
                    ripple.params = entry.params;
                    ripple.share_of_residual =
                        1.0 - (1.0 - ripple.share_of_residual) * (1.0 - entry.share_of_residual);
                    ripple.evidence =
                        format!("{}; harmonic {h}: {}", ripple.evidence, entry.evidence);
                }
            }
            None => {
                found.push(entry);
                fallback.push(match chosen.term {
                    Term::Learned(l) => scored
                        .iter()
                        .find(|c| {
                            c.table.is_none()
                                && c.harmonic.is_none()
                                && c.variables() == l
                                && fails(c).is_none()
                        })
                        .and_then(|c| c.trial.terms.last().cloned()),
                    _ => None,
                });
                match chosen.term {
                    Term::Learned(l) => tried_learned.push(l),
                    Term::Effect(e) => tried.push(e),
                    Term::Declared(_) => {}
                }
            }
        }
        model = chosen.trial.clone();
    }
    Ok(Search {
        model,
        found,
        rejected,
        equivalent,
        fallback,
    })
}

fn not_generalising(
    found: &Found,
    without: &errors::Errors,
    with: &errors::Errors,
    worse: Vec<String>,
    kept: bool,
    replaced_by: Option<String>,
) -> NotGeneralising {
    NotGeneralising {
        effect: found.effect.clone(),
        params: found.params.clone(),
        without: without.clone(),
        with: with.clone(),
        worse,
        kept,
        replaced_by,
    }
}

/// The candidate to take of `scored` (sorted by held-out error) when `best` is the best
/// physical one. A free-form term gives the name to the best library effect in its variables
/// that passes every rule, unless the table, added on top of that effect, would itself pass
/// every rule of evidence (a share of what the effect leaves, of the force, held-out error,
/// the information criterion): only then does the table hold more than the mechanism. A
/// table matches a library shape and also takes up the processing's own traces (the filters'
/// smear near standstill, quantisation), so its lower held-out error alone does not take the
/// name from the mechanism that made the record. Nor does what the effect leaves when a table
/// of another variable explains more of it: that is another effect not yet in the model (a
/// friction profile along the travel, seen through the velocity of a fixed trajectory), which a
/// later round takes up.
fn named_unless_free_form_holds_more(
    scored: &[Candidate],
    best: usize,
    s: &Samples,
    round: &Round,
) -> IdentResult<usize> {
    let b = &scored[best];
    let Term::Learned(l) = b.term else {
        return Ok(best);
    };
    let Some(named) = scored.iter().position(|c| {
        c.table.is_none()
            && c.unphysical.is_none()
            && c.variables() == l
            && round.fails(c).is_none()
    }) else {
        return Ok(best);
    };
    let library = &scored[named];
    let (_, cols) = library.trial.columns(s)?;
    let beyond = Round {
        base: library.score,
        force_norm: round.force_norm,
        min_force_share: round.min_force_share,
    };
    // What the effect leaves, by free-form terms of every variable.
    let tables = in_parallel(&learned::CANDIDATES, |k| {
        evaluate_learned(&library.trial, s, *k, &cols)
    });
    let mut on_top = None;
    let mut elsewhere = f64::INFINITY;
    for (k, table) in learned::CANDIDATES.iter().zip(tables) {
        match table? {
            Some(t) if *k == l => on_top = Some(t),
            Some(t) => elsewhere = elsewhere.min(t.score.cv),
            None => {}
        }
    }
    Ok(match on_top {
        Some(table) if beyond.fails(&table).is_none() && table.score.cv <= elsewhere => best,
        _ => named,
    })
}

/// What the report says of the free-form competitor: for a library effect, the free-form term
/// in its variables that it beat; for a learned one, the library effects in its variables that
/// it explains more than.
fn against_free_form(entry: &mut Found, chosen: &Candidate, scored: &[Candidate]) {
    let variables = chosen.variables();
    match chosen.term {
        Term::Learned(_) => {
            let beaten: Vec<&Candidate> = scored
                .iter()
                .filter(|c| c.table.is_none() && c.variables() == variables)
                .collect();
            if !beaten.is_empty() {
                entry.evidence = format!(
                    "{}; no library effect in {} explains as much on held-out blocks ({})",
                    entry.evidence,
                    variables.label(),
                    beaten
                        .iter()
                        .map(|c| format!("`{}` {:.3} N", c.label(), c.score.cv))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            entry.instead_of = beaten.iter().map(|c| c.label()).collect();
        }
        _ => {
            if let Some(free) = scored
                .iter()
                .find(|c| c.table.is_some() && c.variables() == variables)
            {
                entry.evidence = format!(
                    "{}; a free-form term in {} ({} knots) does no better on held-out blocks \
                     ({:.3} N)",
                    entry.evidence,
                    variables.label(),
                    free.params.get("knots").copied().unwrap_or(0.0),
                    free.score.cv
                );
                entry.free_form = Some(FreeForm {
                    variable: variables.label(),
                    knots: free.params.get("knots").map_or(0, |k| *k as usize),
                    held_out_rms_n: free.score.cv,
                    effect_held_out_rms_n: chosen.score.cv,
                });
            }
        }
    }
}

/// The effects found, in the order found, each judged on the validation record against the
/// model of the declared terms and the effects kept before it (both fitted on the fit
/// record): one that makes any measure worse is not generalising and is left out unless
/// `keep_all`. The model kept, and the verdict on each one left out.
fn generalising(
    declared: &Model,
    search: &Search,
    s: &Samples,
    (sv, rv): (&Samples, &Record),
    keep_all: bool,
) -> IdentResult<(Model, Vec<NotGeneralising>)> {
    let on_validation = |m: &Model| -> IdentResult<errors::Errors> {
        let (_, theta, _) = fit(m, s)?;
        measure(m, &theta, sv, rv)
    };
    let mut kept = declared.clone();
    let mut without = on_validation(&kept)?;
    let mut judged = Vec::new();
    let effects = &search.model.terms[declared.terms.len()..];
    for ((term, found), fallback) in effects.iter().zip(&search.found).zip(&search.fallback) {
        let mut trial = kept.clone();
        trial.terms.push(term.clone());
        let with = on_validation(&trial)?;
        let worse = with.worse_than(&without);
        if worse.is_empty() || keep_all {
            if !worse.is_empty() {
                judged.push(not_generalising(found, &without, &with, worse, true, None));
            }
            kept = trial;
            without = with;
            continue;
        }
        // A table fitted to the fit record's own states may not carry over where the
        // mechanism it was preferred to does.
        let replacement = match fallback {
            Some(library) => {
                let mut trial = kept.clone();
                trial.terms.push(library.clone());
                let with = on_validation(&trial)?;
                with.worse_than(&without)
                    .is_empty()
                    .then_some((trial, with, library.0.name()))
            }
            None => None,
        };
        let replaced_by = replacement.as_ref().map(|r| r.2.to_string());
        judged.push(not_generalising(
            found,
            &without,
            &with,
            worse,
            false,
            replaced_by,
        ));
        if let Some((trial, with, _)) = replacement {
            kept = trial;
            without = with;
        }
    }
    Ok((kept, judged))
}
