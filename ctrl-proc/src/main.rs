//! `hil-ctrl`: the controller process. It answers every sensor tick with a command naming that
//! tick, in order, and never reads a clock: timing is the plant's business. It is the node
//! library (`hil-node`) around the built-in controllers' step, as a user's controller is the
//! node library around the user's code.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use hil_contract::MAX_SIGNALS;
use hil_node::{ControllerNode, Options};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::{BadInput, exit_with, parse_cli};
use hil_runtime::step::ControllerStep;

#[derive(Parser, Debug)]
#[command(version, about = "Controller process of a hil loop")]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    /// Spin this long before blocking when waiting for a sensor sample.
    #[arg(long, default_value_t = 20, value_name = "US")]
    spin_us: u64,
    /// Of that, spin without yielding this long first (the rest yields between polls).
    #[arg(long, default_value_t = 0, value_name = "US")]
    hot_spin_us: u64,
    /// SCHED_FIFO priority in real-time mode: the controller is on the critical path, just
    /// below the plant (needs root; degraded without).
    #[arg(long, default_value_t = 79)]
    fifo_priority: i32,
    /// Real-time mode: wake this long before the next sensor sample is due and spin for it
    /// (0: block on its event instead).
    #[arg(long, default_value_t = 30, value_name = "US")]
    anticipate_us: u64,
    /// How long to wait for the first sensor sample.
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    attach_timeout: f64,
    /// Write this process's counts as JSON here when it ends.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Fault injection, for tests of the loop's fault handling: `nan@TICK` sends a NaN
    /// command at TICK, `repeat@TICK` sends tick TICK-1's command again in its place. Also
    /// read from HIL_CTRL_INJECT_FAULT (so that `hil up` passes it on).
    #[arg(long, value_name = "KIND@TICK")]
    inject_fault: Option<String>,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with("hil-ctrl", result.as_ref().err().map(|e| e.as_ref()))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let mut step = ControllerStep::new(&plan, "hil-ctrl").map_err(BadInput::from_display)?;
    let command_len = step.command_len();
    let inject = injection(cli)?;
    let options = Options {
        spin: Duration::from_micros(cli.spin_us),
        hot_spin: Duration::from_micros(cli.hot_spin_us),
        anticipate: Duration::from_micros(cli.anticipate_us),
        fifo_priority: cli.fifo_priority,
        attach_timeout: Duration::from_secs_f64(cli.attach_timeout),
        report: cli.report.clone(),
    };
    let mut node = ControllerNode::join(&plan, options)?;
    if let Some(grant) = node.realtime_grant()
        && grant.fifo_priority.is_none()
        && cli.fifo_priority > 0
    {
        eprintln!("hil-ctrl: {}", grant.note);
    }
    let mut u = [0.0; MAX_SIGNALS];
    while let Some(tick) = node.next()? {
        while let Some(request) = node.request()? {
            if let Some(refused) = step.request(request, tick.k) {
                node.publish_change(refused)?;
            }
        }
        // Published before the tick's command: a recorder that has the command has the change.
        for change in step.step(tick.k, tick.sensor(), tick.reference(), &mut u) {
            node.publish_change(change)?;
        }
        let mut named = tick.k;
        match inject {
            Some(Injection::Nan(at)) if at == tick.k => u[0] = f64::NAN,
            Some(Injection::Repeat(at)) if at == tick.k && at > 0 => named = at - 1,
            _ => {}
        }
        node.send(named, &u[..command_len])?;
    }
    node.finish()?;
    Ok(())
}

#[derive(Debug, Clone, Copy)]
enum Injection {
    Nan(u64),
    Repeat(u64),
}

fn injection(cli: &Cli) -> anyhow::Result<Option<Injection>> {
    let Some(text) = cli
        .inject_fault
        .clone()
        .or_else(|| std::env::var("HIL_CTRL_INJECT_FAULT").ok())
    else {
        return Ok(None);
    };
    let bad = || {
        BadInput(format!(
            "--inject-fault `{text}`: expected nan@TICK or repeat@TICK"
        ))
    };
    let (kind, tick) = text.split_once('@').ok_or_else(bad)?;
    let tick: u64 = tick.parse().map_err(|_| bad())?;
    Ok(Some(match kind {
        "nan" => Injection::Nan(tick),
        "repeat" => Injection::Repeat(tick),
        _ => return Err(bad().into()),
    }))
}
