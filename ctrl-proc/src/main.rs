//! `hil-ctrl`: the controller process. It answers every sensor tick with a command naming that
//! tick, in order, and never reads a clock: timing is the plant's business.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hil_contract::sizing::DRAIN_BUFFER;
use hil_contract::{
    CommandSample, Frame, MAX_SIGNALS, ReferenceSample, Role, SensorSample, Stream,
};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_plan::settings::Mode;
use hil_runtime::cli::{BadInput, exit_with, parse_cli};
use hil_runtime::report::{Details, ProcessReport, ProgressReports};
use hil_runtime::step::ControllerStep;
use hil_transport::clock::{request_realtime, sleep_until_ns};
use hil_transport::parameters;
use hil_transport::stop::StopFlag;
use hil_transport::{IpcError, LoopNode, WaitPolicy};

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
    let settings = plan.settings().clone();
    let layouts = &plan.layouts;
    let mut step = ControllerStep::new(&plan, "hil-ctrl").map_err(BadInput::from_display)?;
    let command_len = step.command_len();

    let stop = StopFlag::install().context("installing signal handlers")?;
    let node = LoopNode::join(&settings.name, Role::Controller)?.retaining(settings.retention());
    let mut sensors = node.inbox::<SensorSample>(Some(layouts.sensor.len()), DRAIN_BUFFER, true)?;
    let mut references =
        node.inbox::<ReferenceSample>(Some(layouts.reference.len()), DRAIN_BUFFER, false)?;
    let mut commands = node.outbox::<CommandSample>(true)?;
    let requests = node.parameter_requests_in()?;
    let changes = node.parameter_changes_out()?;
    let mut progress = ProgressReports::new(&node, Stream::Command)?;

    if settings.mode == Mode::Realtime {
        let grant = request_realtime(cli.fifo_priority);
        if grant.fifo_priority.is_none() && cli.fifo_priority > 0 {
            eprintln!("hil-ctrl: {}", grant.note);
        }
    }
    let running = WaitPolicy {
        spin: Duration::from_micros(cli.spin_us),
        hot_spin: Duration::from_micros(cli.hot_spin_us),
        ..WaitPolicy::default()
    };
    let first = WaitPolicy {
        peer_timeout: Duration::from_secs_f64(plan.attach_timeout_s(cli.attach_timeout)),
        ..running
    };
    let realtime = settings.mode == Mode::Realtime;
    let dt_ns = settings.dt_ns();
    let anticipating = WaitPolicy {
        hot_spin: Duration::from_micros(2 * cli.anticipate_us),
        spin: Duration::from_micros(2 * cli.anticipate_us),
        ..running
    };
    let inject = injection(cli)?;
    let mut origin_ns: Option<u64> = None;
    let mut lateness_ns = 0.0f64;
    let mut u = [0.0; MAX_SIGNALS];
    loop {
        let policy = if sensors.received() == 0 {
            &first
        } else {
            &running
        };
        // Real-time: sample k is due at the plant's `origin + k·dt` (its stamps are the
        // monotonic clock every process of the machine shares), plus the plant's own, fairly
        // steady, wake-up lateness, learnt as a running mean. Sleeping until just before that
        // and spinning across it answers in microseconds, where a wake-up from the event costs
        // tens of them here.
        let next_tick = sensors.next_tick();
        if let Some(origin) = origin_ns {
            let expected = origin + next_tick * dt_ns + lateness_ns as u64;
            sleep_until_ns(expected.saturating_sub(cli.anticipate_us * 1000));
        }
        let policy = if origin_ns.is_some() {
            &anticipating
        } else {
            policy
        };
        let sensor = match sensors.wait_next(policy, None, &stop, "plant") {
            Ok(Some(frame)) => frame,
            Ok(None) => unreachable!("no deadline was given"),
            Err(IpcError::Stopped) => break,
            Err(e) => return Err(end_on_fault(&mut commands, e, sensors.next_tick(), dt_ns)),
        };
        if realtime && cli.anticipate_us > 0 && !sensor.is_end() && sensor.tick > 0 {
            // The least late sample seen marks the plant's schedule.
            let at = sensor.stamp_ns.saturating_sub(sensor.tick * dt_ns);
            let origin = origin_ns.map_or(at, |o| o.min(at));
            origin_ns = Some(origin);
            let late = (sensor.stamp_ns - (origin + sensor.tick * dt_ns)).min(dt_ns / 2) as f64;
            lateness_ns += (late - lateness_ns) / 16.0;
        }
        if sensor.is_end() {
            commands.send(Frame::end(sensor.tick, sensor.time_ns))?;
            break;
        }
        let reference = match references.wait_next(&running, None, &stop, "reference generator") {
            Ok(Some(frame)) => frame,
            Ok(None) => unreachable!("no deadline was given"),
            Err(IpcError::Stopped) => break,
            Err(e) => return Err(end_on_fault(&mut commands, e, sensor.tick, dt_ns)),
        };
        if reference.is_end() {
            // The generator ends its stream only when the loop ends (the plant's end marker
            // or its fault); the clock master reports why, so this side just ends too.
            commands.send(Frame::end(sensor.tick, sensor.time_ns))?;
            break;
        }
        while let Some(request) = parameters::receive(&requests)? {
            if let Some(refused) = step.request(request, sensor.tick) {
                parameters::send(&changes, refused)?;
            }
        }
        // Published before the tick's command: a recorder that has the command has the change.
        for change in step.step(sensor.tick, sensor.values(), reference.values(), &mut u) {
            parameters::send(&changes, change)?;
        }
        let mut command = Frame::new(sensor.tick, sensor.time_ns, &u[..command_len]);
        match inject {
            Some(Injection::Nan(at)) if at == sensor.tick => command.values[0] = f64::NAN,
            Some(Injection::Repeat(at)) if at == sensor.tick && at > 0 => command.tick = at - 1,
            _ => {}
        }
        commands.send(command)?;
        progress.sent(commands.sent(), commands.backpressure_events())?;
    }
    if let Some(path) = &cli.report {
        let mut report = ProcessReport::new(Role::Controller, Details::Counts);
        report.published.insert(Stream::Command, commands.sent());
        report.received.insert(Stream::Sensor, sensors.received());
        report
            .received
            .insert(Stream::Reference, references.received());
        report.backpressure_events = commands.backpressure_events();
        report
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// A rejected sample: the command stream ends with the fault recorded in its end marker, so
/// that the plant stops applying commands and the recording says why; then the error.
fn end_on_fault(
    commands: &mut hil_transport::Outbox<hil_contract::CommandSample>,
    error: IpcError,
    tick: u64,
    dt_ns: u64,
) -> anyhow::Error {
    if let IpcError::Frame(fault) = &error {
        let _ = commands.send(Frame::end_with_fault(
            commands.sent(),
            tick * dt_ns,
            hil_contract::Role::Controller,
            fault,
        ));
    }
    error.into()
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
