//! `hil run`: the loop in one process with no IPC: the reference implementation that a
//! lockstep `hil up` must match bit for bit. Same models, same order of operations per tick.

use std::path::Path;

use anyhow::Context;
use hil_logger::Recorder;
use hil_logger::writer::ENDED_COMPLETE;
use hil_loop::LoopModels;
use hil_loop::metrics::TrackingAccumulator;
use hil_services::clock::now_ns;
use hil_services::{Frame, MAX_SIGNALS, Stream};

use crate::summary::{StreamCounts, Summary};

/// Every tick's reference, sensor and command samples, in that order.
pub type TickObserver<'a> = &'a mut dyn FnMut(u64, &[f64], &[f64], &[f64]);

pub fn run_in_process(models: LoopModels, mcap: Option<&Path>) -> anyhow::Result<Summary> {
    run_observed(models, mcap, &mut |_, _, _, _| {})
}

/// The same run, showing each tick to `observe` (experiments read their traces this way).
pub fn run_observed(
    mut models: LoopModels,
    mcap: Option<&Path>,
    observe: TickObserver<'_>,
) -> anyhow::Result<Summary> {
    let settings = models.config.settings.clone();
    let dt_ns = settings.dt_ns();
    // In one process there is no clock to keep and no link: no timing stream.
    let streams: Vec<_> = models
        .layouts
        .recorded()
        .into_iter()
        .filter(|s| *s != hil_services::Stream::Timing)
        .collect();
    let mut recorder = match mcap {
        Some(path) => {
            let channels: Vec<_> = streams.iter().map(|&s| (s, models.layouts.of(s))).collect();
            Some(Recorder::create(
                path,
                &settings.name,
                &channels,
                &models.metadata(),
            )?)
        }
        None => None,
    };
    let (n_sensor, n_command, n_reference) = (
        models.layouts.sensor.len(),
        models.layouts.command.len(),
        models.layouts.reference.len(),
    );
    let inputs = models.plant.inputs();
    let (tracked_sensor, tracked_reference) = models.tracked;
    let mut tracking = TrackingAccumulator::new(models.plant.tracked_signal());
    let (mut y, mut u, mut r) = ([0.0; MAX_SIGNALS], [0.0; MAX_SIGNALS], [0.0; MAX_SIGNALS]);
    let start = now_ns();
    for tick in 0..models.ticks {
        let time_ns = tick * dt_ns;
        models.scenario.sample(tick, &mut r);
        models.plant.measure(tick, &mut y);
        models
            .controller
            .update(tick, &y[..n_sensor], &r[..n_reference], &mut u);
        if let Some(rec) = recorder.as_mut() {
            rec.write(
                Stream::Reference,
                &Frame::new(tick, time_ns, &r[..n_reference]),
            )?;
            rec.write(Stream::Sensor, &Frame::new(tick, time_ns, &y[..n_sensor]))?;
            rec.write(Stream::Command, &Frame::new(tick, time_ns, &u[..n_command]))?;
        }
        observe(tick, &r[..n_reference], &y[..n_sensor], &u[..n_command]);
        tracking.push(r[tracked_reference], y[tracked_sensor]);
        models.plant.advance(&u[..inputs], &r);
    }
    let wall_s = (now_ns() - start) as f64 * 1e-9;
    let mut summary = Summary::for_loop("hil run", &models);
    summary.ticks = models.ticks;
    summary.wall_s = wall_s;
    summary.ticks_per_s = models.ticks as f64 / wall_s.max(1e-9);
    summary.tracking = tracking.result();
    for stream in streams {
        summary.streams.insert(
            stream.name().to_string(),
            StreamCounts {
                published: models.ticks,
                received: Default::default(),
                logged: if recorder.is_some() { models.ticks } else { 0 },
            },
        );
    }
    if let Some(rec) = recorder {
        rec.finish(models.ticks, ENDED_COMPLETE)
            .context("finishing the recording")?;
        summary.mcap = mcap.map(|p| p.display().to_string());
    }
    Ok(summary)
}
