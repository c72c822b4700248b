//! `hil run`: the loop in one process with no IPC: the reference implementation that a
//! lockstep `hil up` must match bit for bit. Same models, same order of operations per tick.

use std::path::Path;

use hil_contract::{Frame, MAX_SIGNALS, Stream};
use hil_plan::metrics::{Tracking, TrackingAccumulator};
use hil_recording::Recorder;
use hil_recording::writer::{ENDED_COMPLETE, ParameterRecord, RecordError};
use hil_transport::clock::now_ns;

use crate::LoopModels;

/// Every tick's samples as the loop publishes them.
pub struct TickSamples<'a> {
    pub tick: u64,
    pub reference: &'a [f64],
    pub sensor: &'a [f64],
    pub truth: &'a [f64],
    pub command: &'a [f64],
}

pub type TickObserver<'a> = &'a mut dyn FnMut(&TickSamples<'_>);

/// What a run in one process did.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub ticks: u64,
    pub wall_s: f64,
    pub tracking: Tracking,
    /// The streams it recorded, each with every tick (no timing stream: nothing keeps time).
    pub recorded: Vec<Stream>,
}

pub fn run_in_process(models: LoopModels, mcap: Option<&Path>) -> Result<RunOutcome, RecordError> {
    run_observed(models, mcap, &mut |_| {})
}

/// The same run, showing each tick to `observe` (experiments read their traces this way).
pub fn run_observed(
    mut models: LoopModels,
    mcap: Option<&Path>,
    observe: TickObserver<'_>,
) -> Result<RunOutcome, RecordError> {
    let plan = &models.plan;
    let settings = plan.settings().clone();
    let dt_ns = settings.dt_ns();
    // In one process there is no clock to keep and no link: no timing stream.
    let streams: Vec<_> = plan
        .recorded()
        .into_iter()
        .filter(|s| *s != Stream::Timing)
        .collect();
    let mut recorder = match mcap {
        Some(path) => {
            let channels: Vec<_> = streams.iter().map(|&s| (s, plan.layouts.of(s))).collect();
            Some(Recorder::create(
                path,
                &settings.name,
                &channels,
                &plan.metadata(),
            )?)
        }
        None => None,
    };
    let (n_sensor, n_command, n_reference, n_truth) = (
        plan.layouts.sensor.len(),
        plan.layouts.command.len(),
        plan.layouts.reference.len(),
        plan.layouts.truth.len(),
    );
    let inputs = plan.inputs;
    let ticks = plan.ticks;
    let (tracked_sensor, tracked_reference) = plan.tracked;
    let mut tracking = TrackingAccumulator::new(&plan.tracked_signal);
    let (mut y, mut u, mut r) = ([0.0; MAX_SIGNALS], [0.0; MAX_SIGNALS], [0.0; MAX_SIGNALS]);
    let mut truth = [0.0; MAX_SIGNALS];
    let start = now_ns();
    for tick in 0..ticks {
        let time_ns = tick * dt_ns;
        // A tick's reference is made before the controller's update: its changes come first,
        // as the logger orders them.
        let reference_changes = models.reference.step(tick, &mut r);
        models.plant.measure(tick, &mut y);
        models.plant.truth(&mut truth[..n_truth]);
        let controller_changes =
            models
                .controller
                .step(tick, &y[..n_sensor], &r[..n_reference], &mut u);
        if let Some(rec) = recorder.as_mut() {
            for change in reference_changes.iter().chain(&controller_changes) {
                if change.applied() {
                    rec.write_parameter(&ParameterRecord::of(change, dt_ns))?;
                }
            }
        }
        if let Some(rec) = recorder.as_mut() {
            rec.write(
                Stream::Reference,
                &Frame::new(tick, time_ns, &r[..n_reference]),
            )?;
            rec.write(Stream::Sensor, &Frame::new(tick, time_ns, &y[..n_sensor]))?;
            if n_truth > 0 {
                rec.write(Stream::Truth, &Frame::new(tick, time_ns, &truth[..n_truth]))?;
            }
            rec.write(Stream::Command, &Frame::new(tick, time_ns, &u[..n_command]))?;
        }
        observe(&TickSamples {
            tick,
            reference: &r[..n_reference],
            sensor: &y[..n_sensor],
            truth: &truth[..n_truth],
            command: &u[..n_command],
        });
        tracking.push(r[tracked_reference], y[tracked_sensor]);
        models.plant.advance(&u[..inputs], &r);
    }
    let wall_s = (now_ns() - start) as f64 * 1e-9;
    if let Some(rec) = recorder {
        rec.finish(ticks, ENDED_COMPLETE, None)?;
    }
    Ok(RunOutcome {
        ticks,
        wall_s,
        tracking: tracking.result(),
        recorded: if mcap.is_some() { streams } else { Vec::new() },
    })
}
