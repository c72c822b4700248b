//! `hil-logger`: records every sample of every stream of a loop into MCAP.
//!
//! Off the critical path by construction: it never wakes the loop, drains its subscribers in
//! batches every millisecond, and writes tick by tick in stream order (reference, sensor,
//! command, timing), so that the file's bytes do not depend on when samples arrived. Its
//! subscribers' buffers never overflow: a publisher that finds one full waits (backpressure)
//! rather than dropping, and the wait is counted.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use hil_contract::parameters::{ParameterChange, ParameterOwner};
use hil_contract::sample::StatusReport;
use hil_contract::sizing::DRAIN_BUFFER;
use hil_contract::{Frame, Role, StatusSample, Stream};
use hil_plan::Plan;
use hil_plan::metrics::TrackingAccumulator;
use hil_plan::settings::LoopArgs;
use hil_recording::Recorder;
use hil_recording::writer::{ENDED_COMPLETE, ParameterRecord};
use hil_runtime::cli::{BadInput, exit_with, parse_cli};
use hil_runtime::consumer::{SinkError, TickSink, consume, report_buffers};
use hil_runtime::report::{Details, LoggerReport, ProcessReport};
use hil_transport::assembly::TickAssembler;
use hil_transport::clock::now_ns;
use hil_transport::parameters::{self, ChangeSubscriber};
use hil_transport::stop::StopFlag;
use hil_transport::{Joining, LoopNode, Outbox, assembly::subscribe_all};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Logger process of a hil loop: every sample into MCAP"
)]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    /// The recording to write (default: `<loop>.mcap`).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Write this process's counts and the tracking metrics as JSON here when it ends.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Join the running loop in the place of a logger that died while writing FILE: this
    /// recording starts with what the loop's publishers retained, from the first tick every
    /// stream still holds (at or before the first one FILE lacks).
    #[arg(long, value_name = "FILE")]
    continues: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with("hil-logger", result.as_ref().err().map(|e| e.as_ref()))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let settings = plan.settings();
    let streams = plan.recorded();
    let path = cli
        .mcap
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", settings.name)));

    let stop = StopFlag::install().context("installing signal handlers")?;
    // The file and every service but the recorded ones exist before the subscriptions release
    // the plant's start barrier: once the loop runs, a failure elsewhere makes the supervisor
    // signal this process, and a signal interrupts an iceoryx2 service creation in progress.
    let channels: Vec<(Stream, &hil_contract::Layout)> =
        streams.iter().map(|&s| (s, plan.layouts.of(s))).collect();
    let mut recorder = Recorder::create(&path, &settings.name, &channels, &plan.metadata())
        .map_err(BadInput::from_display)?;
    let resumed = cli.continues.is_some();
    if let Some(earlier) = &cli.continues {
        // The parts of a recording lie side by side: the name finds it wherever they are moved.
        let name = earlier.file_name().unwrap_or(earlier.as_os_str());
        recorder.write_continuation(&name.to_string_lossy())?;
    }
    let signals = |s| plan.layouts.of(s).len();
    // The node lives as long as its ports.
    let (_node, status, changes, ticks) = if resumed {
        // The dead logger's node stays until this one's subscribers exist (see `Joining`).
        let node = LoopNode::join_beside_dead(&settings.name, Role::Logger)?
            .retaining(settings.retention());
        let status = node.outbox::<StatusSample>(false)?;
        let changes = node.parameter_changes_in_resumed()?;
        let lanes = subscribe_all(&node, &signals, &streams, Joining::Resume)?;
        node.cleanup_dead_nodes();
        (node, status, changes, TickAssembler::resuming(lanes))
    } else {
        let node = LoopNode::join(&settings.name, Role::Logger)?.retaining(settings.retention());
        let status = node.outbox::<StatusSample>(false)?;
        // Before the streams' subscriptions, which release the start barrier: no change the
        // controller makes can come before this subscriber exists.
        let changes = node.parameter_changes_in()?;
        let start = Joining::Start {
            buffer: DRAIN_BUFFER,
        };
        let lanes = subscribe_all(&node, &signals, &streams, start)?;
        (node, status, changes, TickAssembler::new(lanes))
    };

    let (tracked_sensor, tracked_reference) = plan.tracked;
    let position = |stream| streams.iter().position(|s| *s == stream).unwrap_or(0);
    let mut sink = Logged {
        recorder,
        streams: streams.clone(),
        tracking: TrackingAccumulator::new(&plan.tracked_signal),
        tracked: (
            (position(Stream::Sensor), tracked_sensor),
            (position(Stream::Reference), tracked_reference),
        ),
        status,
        last_status_ns: 0,
        changes,
        pending_changes: Vec::new(),
        first_tick: (!resumed).then_some(0),
        dt_ns: settings.dt_ns(),
    };
    let consumed = consume(ticks, &settings.name, &stop, &mut sink)?;
    let Logged {
        recorder, tracking, ..
    } = sink;
    let (ticks, stopped_by_signal, peer_lost) = (
        consumed.ticks,
        consumed.stopped_by_signal,
        consumed.peer_lost,
    );
    let counts: BTreeMap<Stream, u64> = recorder.counts().iter().map(|(s, n)| (*s, *n)).collect();
    let whole = ticks.ticks_complete();
    let loop_ticks = ticks.end().unwrap_or(whole);
    let fault = ticks.fault();
    let ended = match (&fault, &peer_lost, stopped_by_signal) {
        (Some(reason), _, _) => format!("fault: {reason}"),
        (None, Some(lost), _) => lost.to_string(),
        (None, None, _) if ticks.stopped() == Some(true) => match plan.config.drive {
            Some(_) => format!(
                "quick stop at tick {loop_ticks}: the drive was sent the CiA 402 quick stop"
            ),
            None => format!("quick stop at tick {loop_ticks}"),
        },
        (None, None, _) if ticks.stopped() == Some(false) => {
            format!("stopped by signal at tick {loop_ticks}")
        }
        (None, None, true) => "stopped by signal".to_string(),
        (None, None, false) if ticks.end() == Some(plan.ticks) => ENDED_COMPLETE.to_string(),
        (None, None, false) => format!(
            "ended by the plant after {loop_ticks} of {} ticks",
            plan.ticks
        ),
    };
    let first_tick = ticks.first_tick();
    let written = whole - first_tick.unwrap_or(whole);
    recorder.finish(whole, &ended, first_tick.filter(|_| resumed))?;
    if let Some(report_path) = &cli.report {
        let mut report = ProcessReport::new(
            Role::Logger,
            Details::Logger(Box::new(LoggerReport {
                mcap: path.display().to_string(),
                ticks: loop_ticks,
                first_tick,
                continues: cli.continues.as_ref().map(|p| p.display().to_string()),
                whole_ticks_written: written,
                written: counts,
                unpaired_written: consumed.unpaired as u64,
                stopped_by_signal,
                ended,
                rejected: ticks.rejected(),
                tracking: tracking.result(),
            })),
        );
        report.received.extend(ticks.received());
        report
            .write(report_path)
            .with_context(|| format!("writing {}", report_path.display()))?;
    } else {
        eprintln!("hil-logger: {written} ticks written to {}", path.display());
    }
    match peer_lost {
        Some(lost) => anyhow::bail!(
            "{}; {} is finished with {written} whole ticks",
            lost.in_loop(&settings.name),
            path.display()
        ),
        None => Ok(()),
    }
}

/// Whole ticks into the recording, in stream order, with the tracking error beside.
struct Logged {
    recorder: Recorder<std::io::BufWriter<std::fs::File>>,
    streams: Vec<Stream>,
    tracking: TrackingAccumulator,
    /// (frame index, signal index) of the tracked sensor and reference signals.
    tracked: ((usize, usize), (usize, usize)),
    status: Outbox<StatusSample>,
    last_status_ns: u64,
    changes: ChangeSubscriber,
    /// Changes received for ticks not yet written.
    pending_changes: Vec<ParameterChange>,
    /// The first tick written (0, unless this logger continues a dead one's recording).
    first_tick: Option<u64>,
    dt_ns: u64,
}

impl Logged {
    /// The changes made up to `tick`, before its frames: where `hil run` writes them.
    fn write_changes(&mut self, tick: u64) -> Result<(), SinkError> {
        while let Some(change) = parameters::receive(&self.changes)? {
            if change.applied() {
                self.pending_changes.push(change);
            }
        }
        // Two owners publish changes, the reference generator up to its lookahead ahead of the
        // controller, and a subscriber's samples are in order per publisher only: ordered here
        // as `hil run` writes them (stable, so one owner's changes of a tick keep their order).
        self.pending_changes.sort_by_key(ParameterOwner::order_of);
        // A resumed logger receives the changes its predecessor may already have written: only
        // those from its own first tick on are this file's.
        let first = *self.first_tick.get_or_insert(tick);
        self.pending_changes.retain(|c| c.tick >= first);
        let due = self.pending_changes.partition_point(|c| c.tick <= tick);
        for change in self.pending_changes.drain(..due) {
            self.recorder
                .write_parameter(&ParameterRecord::of(&change, self.dt_ns))?;
        }
        Ok(())
    }
}

impl TickSink for Logged {
    fn tick(&mut self, frames: &[Frame]) -> Result<(), SinkError> {
        self.write_changes(frames[0].tick)?;
        for (stream, frame) in self.streams.iter().zip(frames) {
            self.recorder.write(*stream, frame)?;
        }
        let ((sensor, measured), (reference, wanted)) = self.tracked;
        self.tracking.push(
            frames[reference].values[wanted],
            frames[sensor].values[measured],
        );
        Ok(())
    }

    fn drained(&mut self, ticks: &mut TickAssembler) -> Result<(), SinkError> {
        let now = now_ns();
        if now - self.last_status_ns > 200_000_000 {
            self.last_status_ns = now;
            report_buffers(Role::Logger, ticks, &mut self.status)?;
            let t = self.tracking.result();
            self.status.send(Frame::new(
                0,
                0,
                &StatusReport::Logger {
                    ticks: ticks.ticks_complete() as f64,
                    tracking_rms: t.rms_error,
                }
                .values(),
            ))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.write_changes(u64::MAX)
    }

    fn unpaired(&mut self, stream: Stream, frame: &Frame) -> Result<(), SinkError> {
        self.recorder.write(stream, frame)?;
        Ok(())
    }
}
