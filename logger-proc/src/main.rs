//! `hil-logger`: records every sample of every stream of a loop into MCAP.
//!
//! Off the critical path by construction: it never wakes the loop, drains its subscribers in
//! batches every millisecond, and writes tick by tick in stream order (reference, sensor,
//! command, timing), so that the file's bytes do not depend on when samples arrived. Its
//! subscribers' buffers never overflow: a publisher that finds one full waits (backpressure)
//! rather than dropping, and the wait is counted.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hil_logger::Recorder;
use hil_loop::metrics::TrackingAccumulator;
use hil_loop::{LoopConfig, LoopModels};
use hil_services::clock::now_ns;
use hil_services::ipc::{DRAIN_BUFFER, Inbox, IpcError, LoopNode};
use hil_services::report::ProcessReport;
use hil_services::sample::Sample;
use hil_services::settings::{BadInput, LoopArgs, exit_code_for, parse_cli};
use hil_services::stop::StopFlag;
use hil_services::{
    CommandSample, Frame, ReferenceSample, SensorSample, StatusSample, Stream, TimingSample,
};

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
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hil-logger: {e:#}");
            ExitCode::from(exit_code_for(e.as_ref()))
        }
    }
}

/// A subscriber of one logged stream and the frames taken from it but not yet written.
struct Lane {
    stream: Stream,
    drain: Box<dyn FnMut() -> Result<Option<Frame>, IpcError>>,
    queue: VecDeque<Frame>,
    end: Option<u64>,
    received: u64,
}

fn lane<S: Sample>(mut inbox: Inbox<S>) -> Lane {
    Lane {
        stream: S::STREAM,
        drain: Box::new(move || inbox.try_next()),
        queue: VecDeque::new(),
        end: None,
        received: 0,
    }
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let file = cli.loop_args.load().map_err(BadInput::from_display)?;
    let config = LoopConfig::from_file(&file).map_err(BadInput::from_display)?;
    let models = LoopModels::build(config).map_err(BadInput::from_display)?;
    let settings = &models.config.settings;
    let streams = models.layouts.recorded(settings.mode);
    let path = cli
        .mcap
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", settings.name)));

    let stop = StopFlag::install().context("installing signal handlers")?;
    let node = LoopNode::join(&settings.name, "logger")?;
    let len = |s: Stream| Some(models.layouts.of(s).len());
    let mut lanes = Vec::new();
    for &stream in &streams {
        lanes.push(match stream {
            Stream::Reference => {
                lane(node.inbox::<ReferenceSample>(len(stream), DRAIN_BUFFER, false)?)
            }
            Stream::Sensor => lane(node.inbox::<SensorSample>(len(stream), DRAIN_BUFFER, false)?),
            Stream::Command => {
                lane(node.inbox::<CommandSample>(len(stream), DRAIN_BUFFER, false)?)
            }
            Stream::Timing => lane(node.inbox::<TimingSample>(len(stream), DRAIN_BUFFER, false)?),
            Stream::Status => unreachable!("status is not recorded"),
        });
    }
    let mut status = node.outbox::<StatusSample>(false)?;
    let channels: Vec<(Stream, &hil_services::Layout)> =
        streams.iter().map(|&s| (s, models.layouts.of(s))).collect();
    let mut recorder = Recorder::create(&path, &settings.name, &channels, &models.metadata())
        .map_err(BadInput::from_display)?;

    let (tracked_sensor, tracked_reference) = models.tracked;
    let mut tracking = TrackingAccumulator::new(models.plant.tracked_signal());
    let sensor_lane = lanes
        .iter()
        .position(|l| l.stream == Stream::Sensor)
        .unwrap_or(0);
    let reference_lane = lanes
        .iter()
        .position(|l| l.stream == Stream::Reference)
        .unwrap_or(0);
    let mut next = 0u64;
    let mut last_status_ns = 0;
    let mut stopped_by_signal = false;
    loop {
        let mut progress = false;
        for lane in lanes.iter_mut() {
            while let Some(frame) = (lane.drain)()? {
                progress = true;
                if frame.is_end() {
                    lane.end = Some(frame.tick);
                } else {
                    lane.received += 1;
                    lane.queue.push_back(frame);
                }
            }
        }
        // The loop's length is the plant's: references published ahead of it are not ticks.
        let end = lanes[sensor_lane].end;
        while end.is_none_or(|e| next < e)
            && lanes
                .iter()
                .all(|l| l.queue.front().is_some_and(|f| f.tick == next))
        {
            let (mut measured, mut wanted) = (0.0, 0.0);
            for (i, lane) in lanes.iter_mut().enumerate() {
                let frame = lane.queue.pop_front().expect("checked above");
                recorder.write(lane.stream, &frame)?;
                if i == sensor_lane {
                    measured = frame.values[tracked_sensor];
                } else if i == reference_lane {
                    wanted = frame.values[tracked_reference];
                }
            }
            tracking.push(wanted, measured);
            next += 1;
        }
        if lanes.iter().all(|l| l.end.is_some()) {
            break;
        }
        if stop.is_set() {
            stopped_by_signal = true;
            break;
        }
        let now = now_ns();
        if now - last_status_ns > 200_000_000 {
            last_status_ns = now;
            let t = tracking.result();
            status.send(Frame::new(0, 0, &[STATUS_LOGGER, next as f64, t.rms_error]))?;
        }
        if !progress {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    // Whatever arrived but could not be paired into whole ticks is still written: a recording
    // of a loop that broke keeps every sample that reached the logger.
    let end = lanes[sensor_lane].end.unwrap_or(u64::MAX);
    let mut unpaired = 0;
    for lane in lanes.iter_mut() {
        while let Some(frame) = lane.queue.pop_front() {
            if frame.tick < end {
                recorder.write(lane.stream, &frame)?;
                unpaired += 1;
            }
        }
    }
    let counts: BTreeMap<String, u64> = recorder
        .counts()
        .iter()
        .map(|(s, n)| (s.name().to_string(), *n))
        .collect();
    recorder.finish()?;
    let ticks = lanes[sensor_lane].end.unwrap_or(next);
    if let Some(report_path) = &cli.report {
        let mut report = ProcessReport::new("logger");
        for lane in &lanes {
            report
                .received
                .insert(lane.stream.name().into(), lane.received);
        }
        report.details = serde_json::json!({
            "mcap": path.display().to_string(),
            "ticks": ticks,
            "whole_ticks_written": next,
            "written": counts,
            "unpaired_written": unpaired,
            "stopped_by_signal": stopped_by_signal,
            "tracking": tracking.result(),
        });
        report
            .write(report_path)
            .with_context(|| format!("writing {}", report_path.display()))?;
    } else {
        eprintln!("hil-logger: {} ticks written to {}", next, path.display());
    }
    Ok(())
}

/// Status role code of the logger (first value of its status samples).
const STATUS_LOGGER: f64 = 2.0;
