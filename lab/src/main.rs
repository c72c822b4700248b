//! `hil-lab` (run as `hil ident`, `hil experiment`, `hil plot`): the lab's commands, which work
//! on recordings and simulated studies rather than on a running loop: identification from a
//! record, the papers' experiments, the standard views of a recording as pictures. A binary of
//! their own, so that their numerics and plots (plotters, fonts, statistics) stay out of the
//! loop's first build.

mod experiment;
mod export;
mod ident;
mod plot;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hil_runtime::cli::{exit_with, parse_cli};

#[derive(Parser, Debug)]
#[command(
    name = "hil",
    bin_name = "hil",
    version,
    about = "The lab's commands of hil: ident, experiment, plot, export-fmu"
)]
struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Subcommand, Debug)]
enum Commands {
    /// Run a rig's study: every controller on every scenario, metrics, tables and figures.
    Experiment(experiment::ExperimentArgs),
    /// Identify a model: from a measured record (`--data`), or a rig's simulated bench.
    Ident(Box<ident::IdentArgs>),
    /// Write the plant of a rig as a co-simulation FMU (FMI 3.0 or 2.0).
    ExportFmu(Box<export::ExportArgs>),
    /// Draw the standard views of a recording as PNG files.
    Plot {
        mcap: PathBuf,
        /// Directory for the pictures.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = match cli.command {
        Commands::Ident(args) => ident::ident(&args).map(|()| ExitCode::SUCCESS),
        Commands::Experiment(args) => experiment::experiment(&args).map(|()| ExitCode::SUCCESS),
        Commands::ExportFmu(args) => export::export_fmu(&args).map(|()| ExitCode::SUCCESS),
        Commands::Plot { mcap, out } => plot::plot(&mcap, &out),
    };
    match result {
        Ok(code) => code,
        Err(e) => exit_with("hil", Some(e.as_ref())),
    }
}
