//! The studies of the rigs' papers (`hil experiment`), run in process with the loop's own
//! models (the same ones `hil up` runs), with their metrics, tables and figures: the
//! positioning rig under LQG control with friction compensation (seed 001, [`positioning`]),
//! and the load simulator under NFC, FFC and OBAC force control (seed 000, [`ells`]).

pub mod ells;
pub mod positioning;

use std::path::{Path, PathBuf};

use hil_loop::{LoopModels, TickSamples, run_observed};
use hil_plan::{LoopConfig, Plan};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Study {
    /// The positioning rig under LQG control with friction compensation (seed 001).
    Emps,
    /// The electric linear load simulator under NFC, FFC and OBAC force control (seed 000).
    Ells,
}

/// Where a study writes.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Directory for the Markdown report, the JSON and the figures.
    pub out: PathBuf,
    /// Also write the results as JSON here.
    pub json: Option<PathBuf>,
    /// Draw the figures (off: tables and JSON only).
    pub plots: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Plan(#[from] hil_plan::PlanError),
    #[error(transparent)]
    Build(#[from] hil_loop::BuildError),
    #[error(transparent)]
    Record(#[from] hil_recording::writer::RecordError),
    #[error(transparent)]
    Controller(#[from] hil_controllers::ControllerError),
    #[error(transparent)]
    Control(#[from] hil_control::ControlError),
    #[error(transparent)]
    Figure(#[from] hil_figures::FigureError),
    #[error("{path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

pub type StudyResult<T> = Result<T, StudyError>;

/// What a study wrote: its report (Markdown, also in `report.md`) and its figures.
pub struct Written {
    pub markdown: String,
    pub figures: Vec<PathBuf>,
}

/// Runs the study and writes its report, JSON and figures.
pub fn run(study: Study, options: &StudyOptions) -> StudyResult<Written> {
    match study {
        Study::Emps => positioning::run(options),
        Study::Ells => ells::run(options),
    }
}

fn write(path: &Path, contents: &[u8]) -> StudyResult<()> {
    std::fs::write(path, contents).map_err(|source| StudyError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Writes the report, with the JSON, into `out` (and the JSON to `json`).
pub fn write_report(
    options: &StudyOptions,
    markdown: &str,
    report: &impl serde::Serialize,
) -> StudyResult<()> {
    std::fs::create_dir_all(&options.out).map_err(|source| StudyError::Write {
        path: options.out.display().to_string(),
        source,
    })?;
    let json = serde_json::to_string_pretty(report)?;
    write(&options.out.join("results.json"), json.as_bytes())?;
    write(&options.out.join("report.md"), markdown.as_bytes())?;
    if let Some(path) = &options.json {
        write(path, json.as_bytes())?;
    }
    Ok(())
}

/// A study's claims checked against the simulation, one Markdown bullet each.
pub fn claims_markdown<'a>(claims: impl Iterator<Item = (bool, &'a str, &'a str)>) -> String {
    claims
        .map(|(holds, claim, evidence)| {
            format!(
                "- **{}** {claim}: {evidence}\n",
                if holds { "holds" } else { "differs" }
            )
        })
        .collect()
}

/// Every tick of one run: reference, sensor, truth and command samples by signal.
pub struct Trace {
    pub dt_s: f64,
    pub reference: Vec<Vec<f64>>,
    pub sensor: Vec<Vec<f64>>,
    pub truth: Vec<Vec<f64>>,
    pub command: Vec<Vec<f64>>,
    pub names: (Vec<String>, Vec<String>, Vec<String>, Vec<String>),
}

impl Trace {
    fn find<'a>(names: &[String], columns: &'a [Vec<f64>], name: &str) -> &'a [f64] {
        let i = names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("signal {name} is not in the run's layout"));
        &columns[i]
    }

    pub fn reference(&self, name: &str) -> &[f64] {
        Self::find(&self.names.0, &self.reference, name)
    }

    pub fn sensor(&self, name: &str) -> &[f64] {
        Self::find(&self.names.1, &self.sensor, name)
    }

    pub fn command(&self, name: &str) -> &[f64] {
        Self::find(&self.names.2, &self.command, name)
    }

    /// A signal the simulation knows and no sensor measures.
    pub fn truth(&self, name: &str) -> &[f64] {
        Self::find(&self.names.3, &self.truth, name)
    }
}

/// Runs the loop of `config` in this process and keeps every sample.
pub fn trace(config: LoopConfig) -> StudyResult<Trace> {
    let models = LoopModels::build(Plan::resolve(config)?)?;
    let layouts = &models.plan.layouts;
    let names = (
        layouts.reference.names().to_vec(),
        layouts.sensor.names().to_vec(),
        layouts.command.names().to_vec(),
        layouts.truth.names().to_vec(),
    );
    let dt_s = models.plan.settings().dt_s();
    let ticks = models.plan.ticks as usize;
    let columns = |n: usize| vec![Vec::with_capacity(ticks); n];
    let mut out = Trace {
        dt_s,
        reference: columns(names.0.len()),
        sensor: columns(names.1.len()),
        command: columns(names.2.len()),
        truth: columns(names.3.len()),
        names,
    };
    let mut observe = |t: &TickSamples<'_>| {
        for (columns, values) in [
            (&mut out.reference, t.reference),
            (&mut out.sensor, t.sensor),
            (&mut out.truth, t.truth),
            (&mut out.command, t.command),
        ] {
            for (column, v) in columns.iter_mut().zip(values) {
                column.push(*v);
            }
        }
    };
    run_observed(models, None, &mut observe)?;
    Ok(out)
}
