//! `hil-plant`: the plant process, clock master of its loop.
//!
//! Per tick k: publish sensor k (from the state at t_k), wait for command k, integrate over
//! [t_k, t_k+1) with command k held. Lockstep waits as long as it takes; real-time mode wakes on
//! an absolute clock, gives the command until `deadline_fraction` of the period, and on a miss
//! holds the previous command, counts it and records it on the timing stream.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hil_plan::Plan;
use hil_services::clock::{now_ns, request_realtime, sleep_until_ns};
use hil_services::ipc::{Attendance, DRAIN_BUFFER, IpcError, LoopNode};
use hil_services::report::ProcessReport;
use hil_services::sample::TIMING_SIGNALS;
use hil_services::settings::{BadInput, ClockMasterArgs, LoopArgs, exit_with, parse_cli};
use hil_services::stats::Distribution;
use hil_services::stop::StopFlag;
use hil_services::{
    CommandSample, Frame, FrameError, MAX_SIGNALS, Mode, ReferenceSample, Role, SensorSample,
    StatusSample, Stream, TimingSample,
};

#[derive(Parser, Debug)]
#[command(version, about = "Plant process of a hil loop (the clock master)")]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    #[command(flatten)]
    master: ClockMasterArgs,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with("hil-plant", result.as_ref().err().map(|e| e.as_ref()))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let settings = plan.settings().clone();
    let ticks = plan.ticks;
    let mut plant = hil_sim::build(
        &plan.config.rig,
        &plan.layouts.reference,
        settings.dt_s(),
        settings.seed,
    )
    .map_err(BadInput::from_display)?;
    let sensor_len = plan.layouts.sensor.len();
    let inputs = plan.inputs;
    let realtime = settings.mode == Mode::Realtime;

    let stop = StopFlag::install().context("installing signal handlers")?;
    let node = LoopNode::join(&settings.name, "plant")?;
    let mut references =
        node.inbox::<ReferenceSample>(Some(plan.layouts.reference.len()), DRAIN_BUFFER, false)?;
    let mut commands = node.inbox::<CommandSample>(None, DRAIN_BUFFER, true)?;
    let mut sensors = node.outbox::<SensorSample>(true)?;
    let mut timing = if realtime {
        Some(node.outbox::<TimingSample>(false)?)
    } else {
        None
    };
    let mut status = node.outbox::<StatusSample>(false)?;

    let logger = cli.master.recorders();
    let mut needs = vec![
        // controller, reference generator, logger
        (Stream::Sensor, 1, 2 + logger),
        (Stream::Command, 1, 1 + logger),
        (Stream::Reference, 1, 2 + logger),
    ];
    if realtime {
        needs.push((Stream::Timing, 1, logger));
    }
    node.await_attendance(
        &Attendance { needs },
        Duration::from_secs_f64(cli.master.attach_timeout),
        &stop,
    )
    .map_err(anyhow::Error::msg)?;

    let grant = realtime.then(|| request_realtime(cli.master.fifo_priority));
    if let Some(g) = &grant {
        eprintln!(
            "hil-plant: real-time at {} Hz: {}",
            settings.rate_hz, g.note
        );
    }
    // Set when a stop came while a peer did not answer within the grace: the loop ended inside
    // a tick whose sensor sample was published.
    let mut abandoned = false;
    let policy = cli.master.wait_policy();
    let dt_ns = settings.dt_ns();
    let deadline_ns = (settings.deadline_fraction * dt_ns as f64) as u64;
    let mut y = [0.0; MAX_SIGNALS];
    let mut u = [0.0; MAX_SIGNALS];
    let mut reference = [0.0; MAX_SIGNALS];
    let mut wake_late = Distribution::default();
    let mut latency = Distribution::default();
    let mut misses = 0u64;
    // The tick whose command is applied; -1 before the first command (zero input).
    let mut last_applied: i64 = -1;
    let mut last_status_ns = 0;
    // Tick 0 is the start-up tick: it waits for the first reference and command as long as a
    // lockstep tick would (the reference generator starts publishing when it sees sensor 0),
    // and the clock starts when it is done, so that t_1 is the end of tick 0.
    let mut start_ns = now_ns();
    let wall_start_ns = start_ns;
    let mut tick = 0;
    // The loop's streams end whatever stops it, so that every consumer finishes its files;
    // a rejected sample is recorded in the end marker (the safe state: no command applied).
    let mut fault: Option<(Role, FrameError)> = None;
    let outcome = (|| -> anyhow::Result<()> {
        while tick < ticks && !stop.is_set() {
            let t_k = start_ns + tick * dt_ns;
            let mut late_ns = 0;
            if realtime && tick > 0 {
                sleep_until_ns(t_k);
                late_ns = now_ns().saturating_sub(t_k);
                wake_late.record(late_ns);
            }
            plant.measure(tick, &mut y);
            let sensor = Frame::new(tick, tick * dt_ns, &y[..sensor_len]);
            sensors.send(sensor)?;
            let sent_ns = now_ns();
            let deadline = (realtime && tick > 0).then_some(t_k + deadline_ns);

            let Some(r) =
                references.wait_in_tick(&policy, deadline, &stop, "reference generator")?
            else {
                if stop.is_set() {
                    abandoned = true;
                    break;
                }
                anyhow::bail!("the reference generator fell behind the real-time loop");
            };
            reference[..r.values().len()].copy_from_slice(r.values());

            if realtime {
                commands.expect_at_least(tick);
            }
            let command = commands.wait_in_tick(&policy, deadline, &stop, "controller")?;
            if command.is_none() && stop.is_set() && !realtime {
                abandoned = true;
                break;
            }
            let missed = command.is_none();
            let applied_tick = match command {
                Some(c) if c.is_end() => {
                    if let Some(reason) = c.fault() {
                        let v = c.values();
                        fault = FrameError::from_values(&v[..5])
                            .map(|f| (Role::from_code(v[5] as u8).unwrap_or(Role::Controller), f));
                        anyhow::bail!("the controller ended the loop at tick {tick}: {reason}");
                    }
                    anyhow::bail!("the controller ended the loop at tick {tick}")
                }
                Some(c) => {
                    latency.record(now_ns().saturating_sub(sent_ns));
                    if c.values().len() < inputs {
                        anyhow::bail!(
                            "command for tick {tick} has {} signals, the plant needs {inputs}",
                            c.values().len()
                        );
                    }
                    u[..inputs].copy_from_slice(&c.values()[..inputs]);
                    last_applied = tick as i64;
                    last_applied
                }
                None => {
                    misses += 1;
                    // Zero-order hold of the last command that arrived in time.
                    last_applied
                }
            };
            if let Some(timing) = timing.as_mut() {
                let mut frame = Frame::new(
                    tick,
                    tick * dt_ns,
                    &[
                        late_ns as f64 * 1e-3,
                        if missed {
                            deadline_ns as f64 * 1e-3
                        } else {
                            (now_ns() - sent_ns) as f64 * 1e-3
                        },
                        f64::from(u8::from(missed)),
                        applied_tick as f64,
                    ][..TIMING_SIGNALS.len()],
                );
                if missed {
                    frame.flags |= Frame::HELD;
                }
                timing.send(frame)?;
            }
            plant.advance(&u[..inputs], &reference);
            if tick == 0 {
                start_ns = now_ns().saturating_sub(dt_ns);
            }
            tick += 1;
            let now = now_ns();
            if now - last_status_ns > 100_000_000 {
                last_status_ns = now;
                let elapsed_s = (now - wall_start_ns) as f64 * 1e-9;
                status.send(Frame::new(
                    tick,
                    tick * dt_ns,
                    &[
                        hil_services::sample::STATUS_CLOCK_MASTER,
                        tick as f64,
                        misses as f64,
                        tick as f64 / elapsed_s.max(1e-9),
                    ],
                ))?;
            }
        }
        Ok(())
    })();
    if let Err(e) = &outcome
        && let Some(IpcError::Frame(f)) = e.downcast_ref::<IpcError>()
        && fault.is_none()
    {
        fault = Some((Role::Plant, f.clone()));
    }
    let wall_s = now_ns().saturating_sub(wall_start_ns) as f64 * 1e-9;
    let end = |n: u64| match &fault {
        Some((role, f)) => Frame::end_with_fault(n, n * dt_ns, *role, f),
        None => Frame::end(n, n * dt_ns),
    };
    sensors.send(end(sensors.sent()))?;
    if let Some(t) = timing.as_mut() {
        t.send(end(t.sent()))?;
    }
    let summary_line = format!(
        "hil-plant: {tick} ticks in {wall_s:.3} s ({:.0} ticks/s), {misses} deadline misses",
        tick as f64 / wall_s.max(1e-9)
    );
    if cli.master.report.is_none() {
        eprintln!("{summary_line}");
    }
    if let Some(path) = &cli.master.report {
        let mut report = ProcessReport::new("plant");
        report.published.insert("sensor".into(), sensors.sent());
        if let Some(t) = &timing {
            report.published.insert("timing".into(), t.sent());
        }
        report
            .received
            .insert("command".into(), commands.received());
        report
            .received
            .insert("reference".into(), references.received());
        report.backpressure_events =
            sensors.backpressure_events() + timing.as_ref().map_or(0, |t| t.backpressure_events());
        report.details = serde_json::json!({
            "ticks": tick,
            "wall_s": wall_s,
            "stopped_by_signal": stop.is_set(),
            "abandoned_tick": abandoned.then_some(tick),
            "error": outcome.as_ref().err().map(|e| format!("{e:#}")),
            "deadline_misses": misses,
            "late_commands": commands.late(),
            "wake_lateness_ns": wake_late.percentiles(),
            "sensor_to_command_ns": latency.percentiles(),
            "realtime": grant,
        });
        report
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    outcome
}
