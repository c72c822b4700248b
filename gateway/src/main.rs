//! `hil-gateway`: carries a loop's streams between this host and the others of its layout
//! (`[hosts.<name>]`). `hil up --host NAME` starts it; by hand, give it the loop's file and
//! this host's name, like every other process of the loop.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use hil_gateway::{GatewayError, GatewayOptions};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_plan::settings::Mode;
use hil_runtime::cli::{BadInput, exit_with, parse_cli};
use hil_transport::clock::request_realtime;
use hil_transport::stop::StopFlag;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Carries a hil loop's streams to and from the other hosts of its layout"
)]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    /// This host, as `[hosts.<name>]` names it.
    #[arg(long, value_name = "NAME")]
    host: String,
    /// On the plant's host: whether a logger runs there without the layout placing it.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    logger: bool,
    /// On the plant's host: whether a viewer bridge runs there without the layout placing it.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    viewer: bool,
    /// SCHED_FIFO priority in real-time mode, for this process and the Zenoh threads it
    /// starts (they inherit it): below the plant's and the controller's, above the reference
    /// generator's, since a remote controller's every command passes through here.
    #[arg(long, default_value_t = 70)]
    fifo_priority: i32,
    /// Write this process's counts as JSON here when it ends.
    #[arg(long, value_name = "FILE")]
    report: Option<std::path::PathBuf>,
}

fn main() -> ExitCode {
    // Zenoh's own diagnostics, on RUST_LOG (e.g. RUST_LOG=zenoh_transport=debug); errors only
    // otherwise.
    zenoh::init_log_from_env_or("error");
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with("hil-gateway", result.as_ref().err().map(|e| e.as_ref()))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let stop = StopFlag::install().context("installing signal handlers")?;
    if plan.settings().mode == Mode::Realtime && cli.fifo_priority > 0 {
        let grant = request_realtime(cli.fifo_priority);
        if grant.fifo_priority.is_none() {
            eprintln!("hil-gateway: {}", grant.note);
        }
    }
    let opts = GatewayOptions {
        host: cli.host.clone(),
        logger: cli.logger,
        viewer: cli.viewer,
    };
    let report = match hil_gateway::run(&plan, &opts, &stop) {
        Ok(report) => report,
        Err(e @ (GatewayError::Setup(_) | GatewayError::Link(_))) => {
            return Err(BadInput::from_display(e).into());
        }
        Err(e) => return Err(e.into()),
    };
    match &cli.report {
        Some(path) => hil_gateway::process_report(&report)
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?,
        None => eprintln!(
            "hil-gateway: host `{}`: forwarded {:?}, imported {:?}, {} blocked puts, put p99 {} µs",
            report.host,
            report.forwarded,
            report.imported,
            report.blocked_puts,
            report.put_ns.p99_ns / 1000
        ),
    }
    Ok(())
}
