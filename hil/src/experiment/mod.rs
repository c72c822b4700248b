//! `hil experiment`: the studies of the rigs' papers, run in process with the loop's own
//! models (the same ones `hil up` runs), with their metrics, tables and figures.

mod ells;
mod positioning;

use std::path::PathBuf;

use clap::ValueEnum;
use hil_loop::{LoopModels, TickSamples, run_observed};
use hil_plan::{LoopConfig, Plan};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Study {
    /// The positioning rig under LQG control with friction compensation (seed 001).
    Emps,
    /// The electric linear load simulator under NFC, FFC and OBAC force control (seed 000).
    Ells,
}

#[derive(clap::Args, Debug)]
pub struct ExperimentArgs {
    #[arg(value_enum)]
    study: Study,
    /// Write the results as JSON here.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Directory for the Markdown report, the JSON and the figures.
    #[arg(long, value_name = "DIR", default_value = "experiment")]
    out: PathBuf,
    /// Skip drawing the figures (tables and JSON only).
    #[arg(long)]
    no_plots: bool,
}

pub fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    match args.study {
        Study::Emps => positioning::run(args),
        Study::Ells => ells::run(args),
    }
}

/// Prints the report and writes it, with the JSON, into `--out` (and the JSON to `--json`).
pub fn write_report(
    args: &ExperimentArgs,
    markdown: &str,
    report: &impl serde::Serialize,
) -> anyhow::Result<()> {
    use anyhow::Context;
    print!("{markdown}");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(args.out.join("results.json"), &json)?;
    std::fs::write(args.out.join("report.md"), markdown)?;
    if let Some(path) = &args.json {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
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
pub fn trace(config: LoopConfig) -> anyhow::Result<Trace> {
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
