//! Every signal of a loop into Rerun: a `.rrd` file, a live viewer, or both.
//!
//! Samples arrive as whole ticks (see `hil_transport::assembly`) and are batched into columns:
//! one `send_columns` per entity per batch, on a `tick` sequence timeline and a `time`
//! duration timeline. Entity paths are `stream/signal`, with the unit in the signal's name, and
//! `error/<tracked signal>` for the tracking error. The blueprint, built from the loop's
//! standard views, travels with the recording so that it opens ready to read.

use std::path::Path;

use hil_contract::{Frame, Stream};
use hil_plan::Plan;
use hil_recording::views::{Series, View, standard_views};
use rerun::RecordingStream;
use rerun::blueprint::{Blueprint, ContainerLike, TimeSeriesView, Vertical};

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("--viewer {url}: {detail}")]
    Url { url: String, detail: String },
    #[error("{path}: cannot create: {detail}")]
    File { path: String, detail: String },
    #[error("rerun: {0}")]
    Rerun(String),
    #[error("nothing to write to: give --rrd FILE, --viewer URL or both")]
    NoSink,
}

fn rerun_err(e: impl std::fmt::Display) -> ViewerError {
    ViewerError::Rerun(e.to_string())
}

/// Opens the recording stream with its sinks and the blueprint.
pub fn open_stream(
    recording_name: &str,
    views: &[View],
    rrd: Option<&Path>,
    viewer: Option<&str>,
) -> Result<RecordingStream, ViewerError> {
    let builder = rerun::RecordingStreamBuilder::new("hil")
        .recording_name(recording_name)
        .with_blueprint(blueprint(views));
    let file_sink = |path: &Path| {
        rerun::sink::FileSink::new(path).map_err(|e| ViewerError::File {
            path: path.display().to_string(),
            detail: e.to_string(),
        })
    };
    let grpc_sink = |url: &str| -> Result<rerun::sink::GrpcSink, ViewerError> {
        let uri = url
            .parse()
            .map_err(|e: rerun::external::re_uri::Error| ViewerError::Url {
                url: url.to_string(),
                detail: e.to_string(),
            })?;
        Ok(rerun::sink::GrpcSink::new(uri))
    };
    let rec = match (rrd, viewer) {
        (Some(path), None) => builder.set_sinks((file_sink(path)?,)),
        (None, Some(url)) => builder.set_sinks((grpc_sink(url)?,)),
        (Some(path), Some(url)) => builder.set_sinks((file_sink(path)?, grpc_sink(url)?)),
        (None, None) => return Err(ViewerError::NoSink),
    }
    .map_err(rerun_err)?;
    style(&rec, views)?;
    Ok(rec)
}

fn blueprint(views: &[View]) -> Blueprint {
    let contents: Vec<ContainerLike> = views
        .iter()
        .map(|v| {
            TimeSeriesView::new(v.name.clone())
                .with_contents(v.series.iter().map(|s| format!("/{}", s.entity)))
                .into()
        })
        .collect();
    Blueprint::new(Vertical::new(contents)).with_auto_views(false)
}

fn style(rec: &RecordingStream, views: &[View]) -> Result<(), ViewerError> {
    for v in views {
        for s in &v.series {
            rec.log_static(
                s.entity.as_str(),
                &rerun::SeriesLines::new()
                    .with_names([s.label.clone()])
                    .with_colors([rerun::Color::from_rgb(s.color[0], s.color[1], s.color[2])]),
            )
            .map_err(rerun_err)?;
        }
    }
    Ok(())
}

/// Columns of whole ticks, waiting to be sent.
pub struct Batch {
    streams: Vec<Stream>,
    series: Vec<Series>,
    tracked: (usize, usize),
    ticks: Vec<i64>,
    times_s: Vec<f64>,
    columns: Vec<Vec<f64>>,
    /// Ticks sent so far.
    pub sent_ticks: u64,
}

impl Batch {
    /// `streams`: the order of the frames handed to [`Batch::push`].
    pub fn new(views: &[View], streams: Vec<Stream>, tracked: (usize, usize)) -> Batch {
        let mut series: Vec<Series> = Vec::new();
        for s in views.iter().flat_map(|v| v.series.iter()) {
            if !series.iter().any(|x| x.entity == s.entity) {
                series.push(s.clone());
            }
        }
        Batch {
            columns: vec![Vec::new(); series.len()],
            streams,
            series,
            tracked,
            ticks: Vec::new(),
            times_s: Vec::new(),
            sent_ticks: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.ticks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ticks.is_empty()
    }

    /// One tick: a frame per stream, in the order given at construction.
    pub fn push(&mut self, frames: &[Frame]) {
        let of = |stream: Stream| {
            self.streams
                .iter()
                .position(|s| *s == stream)
                .map(|i| &frames[i])
        };
        let first = &frames[0];
        self.ticks.push(first.tick as i64);
        self.times_s.push(first.time_ns as f64 * 1e-9);
        for (column, s) in self.columns.iter_mut().zip(&self.series) {
            let value = match s.source {
                Some((stream, index)) => of(stream).map_or(f64::NAN, |f| f.values[index]),
                None => match (of(Stream::Reference), of(Stream::Sensor)) {
                    (Some(r), Some(y)) => r.values[self.tracked.1] - y.values[self.tracked.0],
                    _ => f64::NAN,
                },
            };
            column.push(value);
        }
    }

    pub fn send(&mut self, rec: &RecordingStream) -> Result<(), ViewerError> {
        if self.ticks.is_empty() {
            return Ok(());
        }
        for (column, s) in self.columns.iter_mut().zip(&self.series) {
            let timelines = [
                rerun::TimeColumn::new_sequence("tick", self.ticks.iter().copied()),
                rerun::TimeColumn::new_duration_secs("time", self.times_s.iter().copied()),
            ];
            rec.send_columns(
                s.entity.as_str(),
                timelines,
                rerun::Scalars::new(column.drain(..))
                    .columns_of_unit_batches()
                    .map_err(rerun_err)?,
            )
            .map_err(rerun_err)?;
        }
        self.sent_ticks += self.ticks.len() as u64;
        self.ticks.clear();
        self.times_s.clear();
        Ok(())
    }
}

/// A parameter change: its new value on `parameters/<name>` (a step in the plot) and a line in
/// `parameters/log`, at the tick it took effect.
pub fn log_parameter(
    rec: &RecordingStream,
    change: &hil_recording::writer::ParameterRecord,
) -> Result<(), ViewerError> {
    let timelines = |ticks: i64, secs: f64| {
        [
            rerun::TimeColumn::new_sequence("tick", [ticks]),
            rerun::TimeColumn::new_duration_secs("time", [secs]),
        ]
    };
    let (tick, secs) = (change.tick as i64, change.time_ns as f64 * 1e-9);
    rec.send_columns(
        format!("parameters/{}", change.name),
        timelines(tick, secs),
        rerun::Scalars::new([change.new])
            .columns_of_unit_batches()
            .map_err(rerun_err)?,
    )
    .map_err(rerun_err)?;
    let unit = if change.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", change.unit)
    };
    let line = format!(
        "{}: {} → {}{unit} ({})",
        change.name, change.old, change.new, change.source
    );
    rec.send_columns(
        "parameters/log",
        timelines(tick, secs),
        rerun::TextLog::new(line)
            .columns_of_unit_batches()
            .map_err(rerun_err)?,
    )
    .map_err(rerun_err)
}

/// The views of a loop, for the bridge and for conversion.
pub fn views_of(plan: &Plan) -> Vec<View> {
    standard_views(&plan.layouts, plan.inputs, plan.tracked)
}
