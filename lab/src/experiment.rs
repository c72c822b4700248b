//! `hil experiment`: a rig's study (`hil-studies`) from the command line.

use std::path::PathBuf;

use clap::ValueEnum;
use hil_studies::{Study, StudyOptions};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StudyName {
    /// The positioning rig under LQG control with friction compensation (seed 001).
    Emps,
    /// The electric linear load simulator under NFC, FFC and OBAC force control (seed 000).
    Ells,
}

#[derive(clap::Args, Debug)]
pub struct ExperimentArgs {
    #[arg(value_enum)]
    study: StudyName,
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
    let (study, name) = match args.study {
        StudyName::Emps => (Study::Emps, "emps"),
        StudyName::Ells => (Study::Ells, "ells"),
    };
    let written = hil_studies::run(
        study,
        &StudyOptions {
            out: args.out.clone(),
            json: args.json.clone(),
            plots: !args.no_plots,
        },
    )?;
    print!("{}", written.markdown);
    for path in &written.figures {
        println!("{}", path.display());
    }
    eprintln!(
        "hil experiment {name}: report, JSON and figures in {}",
        args.out.display()
    );
    Ok(())
}
