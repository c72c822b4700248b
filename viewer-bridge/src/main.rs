//! `hil-viewer-bridge`: streams every sample of a running loop to Rerun, or converts a
//! recording. Never on the critical path: it drains its subscribers in batches, may lag, and
//! never drops (a full buffer makes the publisher wait, and that wait is counted).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use hil_contract::sizing::DRAIN_BUFFER;
use hil_contract::{Frame, Role, StatusSample, Stream};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_recording::Recording;
use hil_recording::writer::ParameterRecord;
use hil_runtime::cli::{BadInput, exit_with, parse_cli, require_loopback};
use hil_runtime::consumer::{SinkError, TickSink, consume, report_buffers};
use hil_runtime::report::{Details, ProcessReport, ViewerReport};
use hil_transport::assembly::TickAssembler;
use hil_transport::parameters::{self, ChangeSubscriber};
use hil_transport::stop::StopFlag;
use hil_transport::{Joining, LoopNode, Outbox, assembly::subscribe_all};
use hil_viewer::{Batch, log_parameter, open_stream, views_of};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Streams a hil loop to Rerun (.rrd file or live viewer)"
)]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    /// Save to this Rerun file.
    #[arg(long, value_name = "FILE")]
    rrd: Option<PathBuf>,
    /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    viewer: Option<String>,
    /// Allow a viewer URL that is not on this machine.
    #[arg(long)]
    allow_remote: bool,
    /// Convert this MCAP recording instead of attaching to a loop.
    #[arg(long, value_name = "FILE")]
    from_mcap: Option<PathBuf>,
    /// Longest time samples wait in the bridge before they are sent (default 50 ms with a
    /// live viewer, 1000 ms into a file only).
    #[arg(long, value_name = "MS")]
    batch_ms: Option<u64>,
    /// Write this process's counts as JSON here when it ends.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with(
        "hil-viewer-bridge",
        result.as_ref().err().map(|e| e.as_ref()),
    )
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    if let Some(url) = &cli.viewer {
        require_loopback("--viewer", url, cli.allow_remote)?;
    }
    if cli.from_mcap.is_none() {
        // Configuration errors first: they are what a user most often gets wrong.
        cli.loop_args.load().map_err(BadInput::from_display)?;
    }
    if cli.rrd.is_none() && cli.viewer.is_none() {
        return Err(BadInput("give --rrd FILE, --viewer URL or both".into()).into());
    }
    match &cli.from_mcap {
        Some(mcap) => convert(cli, mcap),
        None => bridge(cli),
    }
}

fn bridge(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let settings = plan.settings();
    let views = views_of(&plan);
    let streams = plan.recorded();

    let stop = StopFlag::install().context("installing signal handlers")?;
    let node = LoopNode::join(&settings.name, Role::Viewer)?.retaining(settings.retention());
    // Before the streams' subscriptions release the start barrier (see the logger).
    let status = node.outbox::<StatusSample>(false)?;
    let changes = node.parameter_changes_in()?;
    let ticks = TickAssembler::new(subscribe_all(
        &node,
        &|s| plan.layouts.of(s).len(),
        &streams,
        Joining::Start {
            buffer: DRAIN_BUFFER,
        },
    )?);
    let rec = open_stream(
        &settings.name,
        &views,
        cli.rrd.as_deref(),
        cli.viewer.as_deref(),
    )?;
    // Every batch is one chunk per entity, and a Rerun file keeps an index entry per chunk in
    // memory until it is closed (its footer): a file alone is batched by the second, which
    // makes that growth 20 times smaller (about 0.2 MiB per minute at 1 kHz).
    let period =
        Duration::from_millis(
            cli.batch_ms
                .unwrap_or(if cli.viewer.is_some() { 50 } else { 1000 }),
        );
    let mut sink = Viewed {
        batch: Batch::new(&views, streams.clone(), plan.tracked),
        views: &views,
        tracked: plan.tracked,
        rec: &rec,
        period,
        last_send: Instant::now(),
        changes,
        dt_ns: settings.dt_ns(),
        status,
        last_status: Instant::now(),
    };
    let consumed = consume(ticks, &settings.name, &stop, &mut sink)?;
    let (ticks, stopped_by_signal, peer_lost) = (
        consumed.ticks,
        consumed.stopped_by_signal,
        consumed.peer_lost,
    );
    rec.flush_blocking().context("flushing to Rerun")?;
    let sent = sink.batch.sent_ticks;
    if let Some(path) = &cli.report {
        let mut report = ProcessReport::new(
            Role::Viewer,
            Details::Viewer(ViewerReport {
                rrd: cli.rrd.as_ref().map(|p| p.display().to_string()),
                viewer: cli.viewer.clone(),
                ticks_sent: sent,
                unpaired_sent: consumed.unpaired as u64,
                stopped_by_signal,
            }),
        );
        report.received.extend(ticks.received());
        report
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?;
    } else {
        eprintln!("hil-viewer-bridge: {sent} ticks sent to Rerun");
    }
    match peer_lost {
        Some(lost) => anyhow::bail!(
            "{}; {sent} ticks were sent to Rerun",
            lost.in_loop(&settings.name)
        ),
        None => Ok(()),
    }
}

/// Whole ticks into Rerun, in batches of at most 4096 ticks or `period`, whichever comes
/// first (4096 ticks keep a batch's columns small at 10 kHz while amortising each send).
struct Viewed<'a> {
    batch: Batch,
    views: &'a [hil_recording::views::View],
    tracked: (usize, usize),
    rec: &'a rerun::RecordingStream,
    period: Duration,
    last_send: Instant,
    changes: ChangeSubscriber,
    dt_ns: u64,
    status: Outbox<StatusSample>,
    last_status: Instant,
}

impl Viewed<'_> {
    fn log_changes(&mut self) -> Result<(), SinkError> {
        while let Some(change) = parameters::receive(&self.changes)? {
            if change.applied() {
                log_parameter(self.rec, &ParameterRecord::of(&change, self.dt_ns))?;
            }
        }
        Ok(())
    }
}

impl TickSink for Viewed<'_> {
    fn tick(&mut self, frames: &[Frame]) -> Result<(), SinkError> {
        self.batch.push(frames);
        Ok(())
    }

    fn drained(&mut self, ticks: &mut TickAssembler) -> Result<(), SinkError> {
        self.log_changes()?;
        if self.last_status.elapsed() >= Duration::from_millis(200) {
            self.last_status = Instant::now();
            report_buffers(Role::Viewer, ticks, &mut self.status)?;
        }
        if self.batch.len() >= 4096
            || (!self.batch.is_empty() && self.last_send.elapsed() >= self.period)
        {
            self.batch.send(self.rec)?;
            self.last_send = Instant::now();
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.log_changes()?;
        self.batch.send(self.rec)?;
        Ok(())
    }

    fn unpaired(&mut self, stream: Stream, frame: &Frame) -> Result<(), SinkError> {
        let mut single = Batch::new(self.views, vec![stream], self.tracked);
        single.push(std::slice::from_ref(frame));
        single.send(self.rec)?;
        Ok(())
    }
}

/// A recording into Rerun, with the entity paths and blueprint of a live bridge.
fn convert(cli: &Cli, mcap: &std::path::Path) -> anyhow::Result<()> {
    let recording = Recording::read(mcap).map_err(BadInput::from_display)?;
    let shown = mcap.display().to_string();
    let plan = recording.plan().map_err(BadInput::from_display)?;
    let views = views_of(&plan);
    let mut streams = Vec::new();
    let mut channels = Vec::new();
    for stream in Stream::LOGGED {
        if let Some(c) = recording.channel(stream.name()) {
            streams.push(stream);
            channels.push(c);
        }
    }
    if !streams.contains(&Stream::Sensor) {
        return Err(BadInput(format!("{shown}: no sensor channel")).into());
    }
    let rec = open_stream(
        &plan.settings().name,
        &views,
        cli.rrd.as_deref(),
        cli.viewer.as_deref(),
    )?;
    let mut batch = Batch::new(&views, streams, plan.tracked);
    let rows = channels.iter().map(|c| c.ticks.len()).min().unwrap_or(0);
    let mut frames = Vec::with_capacity(channels.len());
    let mut values = Vec::new();
    for i in 0..rows {
        frames.clear();
        for c in &channels {
            values.clear();
            // columns[0] is time_s; the signals follow.
            values.extend(c.columns[1..].iter().map(|col| col[i]));
            frames.push(Frame::new(c.ticks[i], c.log_times_ns[i], &values));
        }
        batch.push(&frames);
        if batch.len() >= 65_536 {
            batch.send(&rec)?;
        }
    }
    batch.send(&rec)?;
    for change in &recording.parameters {
        log_parameter(&rec, change)?;
    }
    rec.flush_blocking().context("flushing to Rerun")?;
    eprintln!("hil-viewer-bridge: {rows} ticks of {shown} converted");
    Ok(())
}
