//! What identification says: the JSON report (its keys are stable and documented in
//! docs/ident.md), the evidence a control engineer looks at before believing an effect (Markdown and
//! figures, `--report`), and the improved model as a loop configuration (`--write-plant`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hil_figures::{self as charts, Line, PALETTE, RGBColor};
use hil_sim::axis::Axis;
use serde::Serialize;

pub use crate::errors::Errors;

use crate::diagnostics::{Against, Curves, Diagnostics, Finding, Stability};
use crate::learned::LearnedTable;
use crate::signal::{amplitude_spectrum, range};
use crate::simulate::{Evidence, RecordEvidence};
use crate::{IdentError, IdentOptions, IdentResult};

/// Writes `text` to `path`, naming the file on failure.
pub fn write(path: &Path, text: &str) -> IdentResult<()> {
    std::fs::write(path, text).map_err(|source| IdentError::Write {
        path: path.display().to_string(),
        source,
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct Found {
    pub effect: String,
    pub params: BTreeMap<String, f64>,
    pub share_of_residual: f64,
    /// Effects that explain the same residual about as well on this record.
    pub alternatives: Vec<String>,
    pub evidence: String,
    /// A learned effect's table and shape (`effect` is `learned`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learned: Option<LearnedTable>,
    /// The free-form term in the same variables that a library effect beat before it was
    /// named.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub free_form: Option<FreeForm>,
    /// The library effects in its variables that a learned effect explains more than.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub instead_of: Vec<String>,
}

/// A free-form competitor's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct FreeForm {
    /// Its variable (`velocity`, `position × direction`).
    pub variable: String,
    pub knots: usize,
    pub held_out_rms_n: f64,
    /// The library effect's own held-out rms, against it.
    pub effect_held_out_rms_n: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Equivalent {
    pub effect: String,
    pub equivalent_to: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Validation {
    pub before: Errors,
    /// The model `--write-plant` writes: the declared one with the effects found that do not
    /// make this record worse (all of them with `--keep-all`).
    pub after: Errors,
}

/// An effect found on the fit record that makes the validation record worse.
#[derive(Debug, Clone, Serialize)]
pub struct NotGeneralising {
    pub effect: String,
    pub params: BTreeMap<String, f64>,
    /// The validation record's errors with the effects kept before it, without and with it.
    pub without: Errors,
    pub with: Errors,
    /// The measures it makes worse, by their names in `Errors`.
    pub worse: Vec<String>,
    /// Whether the written model has it all the same (`--keep-all`).
    pub kept: bool,
    /// A learned effect that does not generalise gives its place to the library effect in
    /// its variables that it was preferred to, when that one does (then in the written model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replaced_by: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct IdentReport {
    pub data: String,
    pub declared: Vec<String>,
    pub declared_params: BTreeMap<String, f64>,
    /// Whole samples between the input and its force, besides the hold.
    pub input_delay_samples: usize,
    pub found: Vec<Found>,
    pub equivalent: Vec<Equivalent>,
    /// The candidates of the last round, turned down, with the numbers that decided it.
    pub rejected: Vec<Found>,
    /// With `--validate`: the effects found that make the validation record worse.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_generalising: Option<Vec<NotGeneralising>>,
    /// What the residual of the fit record still holds after the search, significant and
    /// large enough to matter, most important first; empty when it is white within its bounds
    /// and independent of every variable.
    pub unexplained: Vec<Finding>,
    /// Every diagnostic of that residual, with its numbers.
    pub diagnostics: Diagnostics,
    pub before: Errors,
    pub after: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<Validation>,
    /// With `--refine`: the model written, its coefficients refined by simulation error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined: Option<RefinedReport>,
    /// With `--test`: each test record's errors, the declared model's, the model's and the
    /// refined one's.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub tests: Vec<TestReport>,
}

/// A benchmark's test record: the model judged on it, nothing chosen with it.
#[derive(Debug, Clone, Serialize)]
pub struct TestReport {
    pub data: String,
    /// One period of a steady state, judged on a second period after one to settle.
    pub periodic: bool,
    pub before: Errors,
    pub after: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined: Option<Errors>,
}

/// The model after its refinement by simulation error (its effects and shapes as `after`).
#[derive(Debug, Clone, Serialize)]
pub struct RefinedReport {
    /// `open_loop`: the position of the open-loop simulation from the recorded input;
    /// `closed_loop`: the drive force of the closed-loop simulation from the reference.
    pub criterion: String,
    pub iterations: usize,
    /// The criterion's rms on the fit record before and after the refinement (position [m]
    /// after the initialisation window, or force [N]).
    pub fit_rms_before: f64,
    pub fit_rms_after: f64,
    /// Every coefficient by its qualified name, as `after`'s model has them, and every shape
    /// the search chose (`bouc_wen.beta_gamma_per_m`), refined with them.
    pub params: BTreeMap<String, f64>,
    /// Both criteria, on the fit record and on the validation record.
    pub fit: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<Errors>,
}

const BEFORE: RGBColor = PALETTE[0];
const AFTER: RGBColor = PALETTE[1];
const MEASURED: RGBColor = RGBColor(40, 40, 40);
const BOUND: RGBColor = RGBColor(150, 150, 150);

/// The amplitude spectrum of `y` over `x` at `n` frequencies from `lo` to `hi`, as points.
fn spectrum(x: &[f64], y: &[f64], (lo, hi): (f64, f64), n: usize, scale: f64) -> Vec<(f64, f64)> {
    let step = (hi - lo) / (n - 1) as f64;
    amplitude_spectrum(x, y, lo, step, n)
        .into_iter()
        .enumerate()
        .map(|(i, a)| ((lo + step * i as f64) * scale, a))
        .collect()
}

fn pairs(x: &[f64], y: &[f64], scale_x: f64) -> Vec<(f64, f64)> {
    x.iter().zip(y).map(|(a, b)| (a * scale_x, *b)).collect()
}

fn residuals(e: &RecordEvidence, x: &[f64], scale_x: f64) -> Vec<Line> {
    vec![
        Line {
            label: "declared model [N]".into(),
            color: BEFORE,
            points: pairs(x, &e.residual_before, scale_x),
        },
        Line {
            label: "with the effects found [N]".into(),
            color: AFTER,
            points: pairs(x, &e.residual_after, scale_x),
        },
    ]
}

/// The figures of one record, with a line for the Markdown on what each shows: the residual
/// against each variable, its spectra, and the simulations beside the measurement.
fn figures(dir: &Path, prefix: &str, e: &RecordEvidence) -> IdentResult<Figures> {
    let mut figures = RecordFigures {
        dir,
        prefix,
        out: Vec::new(),
    };
    figures.residual_scatters(e)?;
    figures.residual_spectra(e)?;
    if !e.before.open_loop_position.is_empty() {
        figures.open_loop_position(e)?;
    }
    if !e.before.closed_loop_force.is_empty() {
        figures.closed_loop_force(e)?;
    }
    Ok(figures.out)
}

/// Where one record's figures go (`prefix` tells the fit record's from the validation
/// record's), and the file and caption of each, in the order they are drawn.
struct RecordFigures<'a> {
    dir: &'a Path,
    prefix: &'a str,
    out: Figures,
}

impl RecordFigures<'_> {
    /// The path of the figure `name`, its file and caption noted for the Markdown.
    fn figure(&mut self, name: &str, caption: &str) -> PathBuf {
        let file = format!("{}{name}.png", self.prefix);
        self.out.push((file.clone(), caption.to_string()));
        self.dir.join(file)
    }

    /// The residual, before and after, against velocity, position, the load if the record
    /// has one, and time.
    fn residual_scatters(&mut self, e: &RecordEvidence) -> IdentResult<()> {
        let path = self.figure(
            "residual_vs_velocity",
            "Residual against velocity: friction that the model lacks is a curve here (a step at \
             zero speed, a slope that differs by direction, a Stribeck dip).",
        );
        charts::scatter(
            &path,
            "equation-error residual against velocity",
            ("velocity [mm/s]", "residual [N]"),
            &residuals(e, &e.qd, 1e3),
        )?;
        let path = self.figure(
            "residual_vs_position",
            "Residual against position: a spring is a slope, a ripple a wave, a rough spot of the \
             guide a bump.",
        );
        charts::scatter(
            &path,
            "equation-error residual against position",
            ("position [mm]", "residual [N]"),
            &residuals(e, &e.q, 1e3),
        )?;
        if let Some(load) = &e.load {
            let path = self.figure(
                "residual_vs_load",
                "Residual against the external load: friction that grows with the load fans out \
                 here.",
            );
            charts::scatter(
                &path,
                "equation-error residual against load",
                ("load [N]", "residual [N]"),
                &residuals(e, load, 1.0),
            )?;
        }
        let path = self.figure(
            "residual_vs_time",
            "Residual against time: drift, warm-up, and events the model does not know.",
        );
        charts::scatter(
            &path,
            "equation-error residual against time",
            ("time [s]", "residual [N]"),
            &residuals(e, &e.t, 1.0),
        )?;
        Ok(())
    }

    /// Spectra of the residual in time and in position: lines are periodic effects.
    fn residual_spectra(&mut self, e: &RecordEvidence) -> IdentResult<()> {
        let duration = e.t.last().copied().unwrap_or(1.0) - e.t.first().copied().unwrap_or(0.0);
        // The kept samples' spacing is the decimated sample time; their band ends below its
        // Nyquist frequency.
        let spacing =
            e.t.windows(2)
                .map(|w| w[1] - w[0])
                .filter(|d| *d > 0.0)
                .fold(f64::MAX, f64::min);
        let band = 0.4 / spacing.min(1.0);
        let hz = (2.0 / duration.max(1e-9), band);
        let span = range(&e.q);
        // Spatial frequencies from a tenth of the travel to 5 cycles per millimetre.
        let per_m = (10.0 / span.max(1e-9), 5000.0);
        for (name, caption, axis, frequencies, x, scale) in [
            (
                "spectrum_time",
                "Residual spectrum in time: a line at a fixed frequency is a vibration or a \
                 disturbance of the drive.",
                &e.t,
                hz,
                "frequency [Hz]",
                1.0,
            ),
            (
                "spectrum_position",
                "Residual spectrum in position: a line at a fixed spatial frequency is a ripple \
                 tied to the mechanism (once per screw revolution at 1/lead).",
                &e.q,
                per_m,
                "spatial frequency [cycles/mm]",
                1e-3,
            ),
        ] {
            let path = self.figure(name, caption);
            let lines = [
                ("declared model", BEFORE, &e.residual_before),
                ("with the effects found", AFTER, &e.residual_after),
            ]
            .into_iter()
            .map(|(label, color, y)| Line {
                label: format!("{label} [N]"),
                color,
                points: spectrum(axis, y, frequencies, 4000, scale),
            })
            .collect::<Vec<_>>();
            charts::draw(&path, &format!("{name}: residual amplitude"), x, &lines)?;
        }
        Ok(())
    }

    /// The open-loop simulations of both models from the recorded drive force, beside the
    /// measured position.
    fn open_loop_position(&mut self, e: &RecordEvidence) -> IdentResult<()> {
        let dt = e.record.dt_s;
        let path = self.figure(
            "open_loop_position",
            "Open-loop simulation from the recorded drive force, both models, beside the \
             measured position.",
        );
        let mut lines = vec![Line {
            label: "measured [mm]".into(),
            color: MEASURED,
            points: charts::sampled(&e.record.position, dt, 1e3),
        }];
        for (label, color, sim) in [
            ("declared model", BEFORE, &e.before.open_loop_position),
            ("with the effects found", AFTER, &e.after.open_loop_position),
        ] {
            if !sim.is_empty() {
                lines.push(Line {
                    label: format!("{label} [mm]"),
                    color,
                    points: charts::sampled(sim, dt, 1e3),
                });
            }
        }
        charts::draw(&path, "open-loop position", "time [s]", &lines)?;
        Ok(())
    }

    /// The closed-loop simulations of both models from the recorded reference: the drive force
    /// beside the measured one, and the error of each.
    fn closed_loop_force(&mut self, e: &RecordEvidence) -> IdentResult<()> {
        let dt = e.record.dt_s;
        let path = self.figure(
            "closed_loop_force",
            "Closed-loop simulation with the rig's controller from the recorded reference: \
             the drive force it needs, beside the measured one.",
        );
        let mut lines = vec![Line {
            label: "measured [N]".into(),
            color: MEASURED,
            points: charts::sampled(&e.record.force, dt, 1.0),
        }];
        for (label, color, sim) in [
            ("declared model", BEFORE, &e.before.closed_loop_force),
            ("with the effects found", AFTER, &e.after.closed_loop_force),
        ] {
            if !sim.is_empty() {
                lines.push(Line {
                    label: format!("{label} [N]"),
                    color,
                    points: charts::sampled(sim, dt, 1.0),
                });
            }
        }
        charts::draw(&path, "closed-loop drive force", "time [s]", &lines)?;
        let path = self.figure(
            "closed_loop_force_error",
            "The closed-loop force error of both models: what the effects found take away.",
        );
        let lines: Vec<Line> = [
            ("declared model", BEFORE, &e.before.closed_loop_force),
            ("with the effects found", AFTER, &e.after.closed_loop_force),
        ]
        .into_iter()
        .filter(|(_, _, sim)| !sim.is_empty())
        .map(|(label, color, sim)| Line {
            label: format!("{label}: measured − simulated [N]"),
            color,
            points: e
                .record
                .force
                .iter()
                .zip(sim.iter())
                .enumerate()
                .map(|(k, (m, s))| (k as f64 * dt, m - s))
                .collect(),
        })
        .collect();
        charts::draw(&path, "closed-loop force error", "time [s]", &lines)?;
        Ok(())
    }
}

/// A level and its negative across the points' span, as two bound lines.
fn bounds(points: &[(f64, f64)], level: f64) -> [Line; 2] {
    let x0 = points.first().map_or(0.0, |p| p.0);
    let x1 = points.last().map_or(1.0, |p| p.0);
    [
        Line {
            label: "99 % bound".into(),
            color: BOUND,
            points: vec![(x0, level), (x1, level)],
        },
        Line {
            label: "99 % bound (lower)".into(),
            color: BOUND,
            points: vec![(x0, -level), (x1, -level)],
        },
    ]
}

/// The diagnostics of the final residual, each drawn with its bound.
fn diagnostic_figures(dir: &Path, d: &Diagnostics) -> IdentResult<Vec<(String, String)>> {
    let mut out = Vec::new();
    correlation_figures(dir, &d.curves, &mut out)?;
    binned_figures(dir, &d.curves, &mut out)?;
    spectrum_figures(dir, &d.curves, &mut out)?;
    stability_figure(dir, &d.stability, &mut out)?;
    Ok(out)
}

type Figures = Vec<(String, String)>;

/// The residual's autocorrelation and its cross-correlation with the drive force.
fn correlation_figures(dir: &Path, c: &Curves, out: &mut Figures) -> IdentResult<()> {
    for (name, caption, title, points, level) in [
        (
            "residual_autocorrelation",
            "Autocorrelation of the final residual with the 99 % bound of a white one: beyond \
             the filters' first lags it should stay inside.",
            "residual autocorrelation",
            &c.autocorrelation,
            c.correlation_bound,
        ),
        (
            "residual_input_correlation",
            "Cross-correlation of the final residual with the drive force leading it, with its \
             99 % bound: dynamics the model lacks correlate here.",
            "residual × drive force cross-correlation",
            &c.cross_correlation,
            c.cross_correlation_bound,
        ),
    ] {
        if points.is_empty() {
            continue;
        }
        let file = format!("diagnostics_{name}.png");
        let mut lines = vec![Line {
            label: "correlation".into(),
            color: AFTER,
            points: points.clone(),
        }];
        lines.extend(bounds(points, level));
        charts::draw(&dir.join(&file), title, "lag [s]", &lines)?;
        out.push((file, caption.to_string()));
    }
    Ok(())
}

/// The residual's means in bins of every variable.
fn binned_figures(dir: &Path, c: &Curves, out: &mut Figures) -> IdentResult<()> {
    for (against, bins) in &c.binned {
        if bins.is_empty() {
            continue;
        }
        let file = format!("diagnostics_binned_{}.png", against.name());
        let lines = vec![
            Line {
                label: "residual mean in the bin [N]".into(),
                color: AFTER,
                points: bins.iter().map(|b| (b.centre, b.mean)).collect(),
            },
            Line {
                label: "99 % bound of a mean [N]".into(),
                color: BOUND,
                points: bins
                    .iter()
                    .map(|b| (b.centre, b.grand + b.spread))
                    .collect(),
            },
            Line {
                label: "99 % bound (lower) [N]".into(),
                color: BOUND,
                points: bins
                    .iter()
                    .map(|b| (b.centre, b.grand - b.spread))
                    .collect(),
            },
        ];
        let quantity = against.quantity().0.replace('_', " ");
        charts::draw(
            &dir.join(&file),
            &format!("final residual by {quantity}"),
            &against.axis(),
            &lines,
        )?;
        out.push((
            file,
            format!(
                "Means of the final residual in 16 equal-count bins of {quantity}, with the 99 % \
                 bound of each mean: a curve outside it is an effect of {quantity} the model lacks."
            ),
        ));
    }
    Ok(())
}

/// The residual's spectra in time and in position.
fn spectrum_figures(dir: &Path, c: &Curves, out: &mut Figures) -> IdentResult<()> {
    for (against, spectrum) in &c.spectra {
        let file = format!("diagnostics_spectrum_{}.png", against.name());
        let lines = vec![
            Line {
                label: "final residual amplitude [N]".into(),
                color: AFTER,
                points: spectrum
                    .iter()
                    .map(|p| (p.frequency, p.amplitude))
                    .collect(),
            },
            Line {
                label: "a line is significant above [N]".into(),
                color: BOUND,
                points: spectrum.iter().map(|p| (p.frequency, p.level)).collect(),
            },
        ];
        charts::draw(
            &dir.join(&file),
            &format!("final residual spectrum, {}", against.name()),
            &against.axis(),
            &lines,
        )?;
        out.push((
            file,
            format!(
                "Spectrum of the final residual against {}, with the level a line must pass \
                 (judged against the spectrum around it, over every line of the band).",
                if *against == Against::PositionFrequency {
                    "position"
                } else {
                    "time"
                }
            ),
        ));
    }
    Ok(())
}

/// Every coefficient re-fitted on consecutive windows.
fn stability_figure(dir: &Path, stability: &[Stability], out: &mut Figures) -> IdentResult<()> {
    if !stability.is_empty() {
        let file = "diagnostics_parameter_stability.png".to_string();
        let mut lines: Vec<Line> = stability
            .iter()
            .enumerate()
            .map(|(i, p)| Line {
                label: format!(
                    "{} (window − whole record) / its standard error",
                    p.parameter
                ),
                color: PALETTE[i % PALETTE.len()],
                points: p
                    .windows
                    .iter()
                    .map(|w| {
                        (
                            0.5 * (w.from_s + w.to_s),
                            (w.value - p.whole_record) / w.std_error.max(1e-300),
                        )
                    })
                    .collect(),
            })
            .collect();
        let points: Vec<(f64, f64)> = lines.iter().flat_map(|l| l.points.clone()).collect();
        let mut span = points.clone();
        span.sort_by(|a, b| a.0.total_cmp(&b.0));
        lines.extend(bounds(&span, 2.576));
        charts::draw(
            &dir.join(&file),
            "coefficients re-fitted on consecutive windows",
            "time [s]",
            &lines,
        )?;
        out.push((
            file,
            "Every coefficient re-fitted on five consecutive windows, as its distance from the \
             whole record's value in standard errors: a trend across the bound is a drifting \
             parameter."
                .to_string(),
        ));
    }
    Ok(())
}

fn diagnostics_markdown(text: &mut String, report: &IdentReport) {
    let d = &report.diagnostics;
    text.push_str("\n## What the residual still holds\n\n");
    let _ = writeln!(
        text,
        "Final residual (the model with every effect found, on the fit record): {:.4} N rms \
         over {} samples, correlated over {:.2} samples. Whiteness: largest autocorrelation \
         {:.3} at {:.3} s against a 99 % bound of {:.3}; Ljung–Box beyond the filters' lags \
         p = {:.3e} ({}).\n",
        d.residual_rms_n,
        d.samples,
        d.correlation_time_samples,
        d.whiteness.max_abs_autocorrelation,
        d.whiteness.at_lag_s,
        d.whiteness.bound,
        d.whiteness.ljung_box_p,
        if d.whiteness.white {
            "white"
        } else {
            "not white"
        },
    );
    if report.unexplained.is_empty() {
        text.push_str(
            "Unexplained: nothing significant that matters (p < 0.01 over all tests, at least \
             2 % of the residual and 0.1 % of the drive force).\n\n",
        );
    } else {
        text.push_str("Unexplained, most important first:\n\n");
    }
    text.push_str("| against | test | share of residual | p (Bonferroni) | detail | unexplained |\n|---|---|---|---|---|---|\n");
    let mut tests: Vec<&Finding> = d.tests.iter().collect();
    tests.sort_by(|a, b| b.share_of_residual.total_cmp(&a.share_of_residual));
    for t in tests {
        let detail: Vec<String> = t
            .detail
            .iter()
            .map(|(k, v)| match v.as_f64() {
                Some(x) => format!("{k} = {}", significant(x)),
                None => format!("{k} = {}", v.as_str().unwrap_or_default()),
            })
            .collect();
        let listed = report
            .unexplained
            .iter()
            .any(|u| u.against == t.against && u.test == t.test);
        let _ = writeln!(
            text,
            "| {} | {} | {:.1} % | {:.2e} | {} | {} |",
            t.against.name(),
            t.test.name(),
            t.share_of_residual * 100.0,
            t.p_value,
            detail.join(", "),
            if listed { "yes" } else { "" }
        );
    }
}

/// Five significant digits, whatever the magnitude.
fn significant(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (4 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

fn errors_rows(text: &mut String, record: &str, before: &Errors, after: &Errors) {
    let closed = |v: Option<f64>| v.map_or("—".to_string(), significant);
    for (model, e) in [("declared", before), ("with the effects found", after)] {
        let _ = writeln!(
            text,
            "| {record} | {model} | {:.2} | {:.3} | {:.3} | {} | {} |",
            e.force_relerr_pct,
            e.force_rms_n,
            e.sim_position_rms_m * 1e3,
            closed(e.closed_loop_force_relerr_pct),
            closed(e.closed_loop_position_relerr_pct),
        );
    }
}

/// The evidence as Markdown and figures in `dir`.
pub fn write_evidence(dir: &Path, report: &IdentReport, evidence: &Evidence) -> IdentResult<()> {
    std::fs::create_dir_all(dir).map_err(|source| IdentError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let mut text = String::new();
    let _ = writeln!(text, "# Identification of `{}`\n", report.data);
    let _ = writeln!(
        text,
        "Declared model: {}. Parameters by least squares of inverse dynamics:\n",
        report.declared.join(" + ")
    );
    text.push_str("| parameter | value |\n|---|---|\n");
    for (k, v) in &report.declared_params {
        let _ = writeln!(text, "| {k} | {v:.4} |");
    }
    text.push_str("\n## Effects found\n\n");
    if report.found.is_empty() {
        text.push_str("None: every candidate was turned down; the reasons are below.\n");
    } else {
        text.push_str("| effect | parameters | share of residual | evidence | equally supported |\n|---|---|---|---|---|\n");
        for f in &report.found {
            let params: Vec<String> = f
                .params
                .iter()
                .map(|(k, v)| format!("{k} = {}", significant(*v)))
                .collect();
            let _ = writeln!(
                text,
                "| {} | {} | {:.1} % | {} | {} |",
                f.effect,
                params.join(", "),
                f.share_of_residual * 100.0,
                f.evidence,
                if f.alternatives.is_empty() {
                    "—".to_string()
                } else {
                    f.alternatives.join(", ")
                }
            );
        }
    }
    if !report.equivalent.is_empty() {
        text.push_str("\nEquivalent on this record (not counted twice):\n\n");
        for e in &report.equivalent {
            let _ = writeln!(text, "- `{}` = {}", e.effect, e.equivalent_to);
        }
    }
    if !report.rejected.is_empty() {
        text.push_str("\nTried and turned down in the last round:\n\n");
        for r in &report.rejected {
            let _ = writeln!(text, "- `{}`: {}", r.effect, r.evidence);
        }
    }
    text.push_str(
        "\n## Error before and after\n\n| record | model | equation error % | force rms N | \
         open-loop position rms mm | closed-loop force error % | closed-loop position error % \
         |\n|---|---|---|---|---|---|---|\n",
    );
    errors_rows(&mut text, "fit", &report.before, &report.after);
    if let Some(v) = &report.validation {
        errors_rows(&mut text, "validation", &v.before, &v.after);
    }
    for t in &report.tests {
        errors_rows(
            &mut text,
            &format!("test `{}`", t.data),
            &t.before,
            &t.after,
        );
    }
    diagnostics_markdown(&mut text, report);
    text.push_str("\n## Figures\n");
    for (prefix, title, e) in [
        ("fit_", "Fit record", Some(&evidence.fit)),
        (
            "validation_",
            "Validation record",
            evidence.validation.as_ref(),
        ),
    ] {
        let Some(e) = e else { continue };
        let _ = writeln!(text, "\n### {title}\n");
        for (file, caption) in figures(dir, prefix, e)? {
            let _ = writeln!(text, "{caption}\n\n![{file}]({file})\n");
        }
    }
    text.push_str("\n### Diagnostics of the final residual\n\n");
    for (file, caption) in diagnostic_figures(dir, &report.diagnostics)? {
        let _ = writeln!(text, "{caption}\n\n![{file}]({file})\n");
    }
    let path = dir.join("report.md");
    write(&path, &text)?;
    Ok(())
}

/// Writes the improved model as a loop configuration's `[rig]`, for `hil up --config`.
pub fn write_plant(
    path: &Path,
    args: &IdentOptions,
    report: &IdentReport,
    axis: Option<&Axis>,
) -> IdentResult<()> {
    let axis = axis.ok_or_else(|| {
        IdentError::Input(
            "--write-plant: the model has no positive mass (declare inertia)".to_string(),
        )
    })?;
    let mut emps = hil_rig::emps::EmpsRig::default();
    emps.nominal = hil_rig::emps::EmpsNominal {
        mass_kg: axis.mass_kg,
        viscous_n_s_m: axis.viscous_n_s_m,
        coulomb_n: axis.coulomb_n,
        offset_n: axis.offset_n,
        drive_gain_n_v: args.input_gain,
        input_delay_samples: report.input_delay_samples,
        ..emps.nominal
    };
    emps.simulated.effects = axis.effects.clone();
    let rig = hil_rig::RigConfig::Emps(emps);
    rig.validate().map_err(|e| {
        IdentError::Input(format!(
            "--write-plant: the identified model is not a physical axis: {e}"
        ))
    })?;
    #[derive(Serialize)]
    struct File<'a> {
        rig: &'a hil_rig::RigConfig,
    }
    let body = toml::to_string(&File { rig: &rig })?;
    let written: Vec<&str> = axis.effects.iter().map(|e| e.name()).collect();
    let left_out: Vec<&str> = report
        .not_generalising
        .iter()
        .flatten()
        .filter(|n| !n.kept)
        .map(|n| n.effect.as_str())
        .collect();
    let left_out = if left_out.is_empty() {
        String::new()
    } else {
        format!(
            "\n# Found but left out, worse on the validation record: [{}].",
            left_out.join(", ")
        )
    };
    let text = format!(
        "# The axis identified by `hil ident --data {}`: declared {}, with [{}].{left_out}\n\
         # Run it with: hil up --plant sim --config {}\n{body}",
        report.data,
        report.declared.join(","),
        written.join(", "),
        path.display()
    );
    write(path, &text)?;
    Ok(())
}
