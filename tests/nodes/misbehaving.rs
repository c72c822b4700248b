//! A program of the user's that misbehaves at a tick, as the device under test (or a model or
//! a test sequence of the user's) may: the tests start it in a place of the loop to see that
//! each fault ends the loop with one line naming it and a recording complete up to there.
//!
//! `HIL_TEST_PLACE` says which place it opens: `controller` (the default), `reference` or
//! `plant`. `HIL_TEST_FAULT` says what goes wrong and when: `crash@K` (abort), `nan@K` (a NaN
//! value), `wrong-tick@K` (sample K names tick K−1), `exit@K` (return before K), `error@K`
//! (the plant's model fails advancing K), `never` (never connect). Until then:
//! - the controller commands `gain·(reference − position)` volts, `gain` its declared
//!   parameter when the loop file declares one (the loop changes it), else 0.5;
//! - the reference generator publishes `amplitude·sin(2π·0.5 Hz·t)` on its first signal and
//!   0 on the others, `amplitude` its declared `amplitude_m`, else 0.05 m;
//! - the plant is the rig's own simulation (`hil-sim`) behind the node.

use std::process::ExitCode;

use hil_node::{ControllerNode, ModelError, PlantModel, PlantNode, ReferenceNode};

struct Fault {
    kind: String,
    at: u64,
}

impl Fault {
    fn at(&self, tick: u64, kind: &str) -> bool {
        tick == self.at && self.kind == kind
    }

    /// The sample `values` of `tick` as the program sends it: the tick it names, or `None`
    /// when the program returns instead (it may also abort here).
    fn misbehave(&self, tick: u64, values: &mut [f64]) -> Option<u64> {
        if self.at(tick, "crash") {
            std::process::abort();
        }
        if self.at(tick, "exit") {
            return None;
        }
        if self.at(tick, "nan") {
            values[0] = f64::NAN;
        }
        Some(if self.at(tick, "wrong-tick") {
            tick - 1
        } else {
            tick
        })
    }
}

fn main() -> ExitCode {
    let fault = std::env::var("HIL_TEST_FAULT").unwrap_or_default();
    if fault == "never" {
        // Alive, but never in the loop: hil up must give up on it and say so.
        loop {
            std::thread::park();
        }
    }
    let (kind, at) = fault.split_once('@').unwrap_or(("none", ""));
    let fault = Fault {
        kind: kind.to_string(),
        at: at.parse().unwrap_or(u64::MAX),
    };
    let place = std::env::var("HIL_TEST_PLACE").unwrap_or_else(|_| "controller".into());
    let ran = match place.as_str() {
        "reference" => reference(&fault),
        "plant" => plant(&fault),
        _ => controller(&fault),
    };
    match ran {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("misbehaving: {e}");
            ExitCode::FAILURE
        }
    }
}

fn controller(fault: &Fault) -> Result<(), hil_node::NodeError> {
    let mut node = ControllerNode::from_env()?;
    let info = node.info().clone();
    let position = info.sensor_index("position_m").unwrap_or(0);
    let wanted = info.reference_index("position_m").unwrap_or(0);
    let gain = info.parameter_index("gain");
    let mut command = vec![0.0; info.command.len()];
    while let Some(tick) = node.next()? {
        let k = gain.and_then(|i| node.parameter(i)).unwrap_or(0.5);
        command[0] = k * (tick.reference()[wanted] - tick.sensor()[position]);
        let Some(named) = fault.misbehave(tick.k, &mut command) else {
            return Ok(());
        };
        node.send(named, &command)?;
    }
    Ok(())
}

fn reference(fault: &Fault) -> Result<(), hil_node::NodeError> {
    let mut node = ReferenceNode::from_env()?;
    let info = node.info().clone();
    let amplitude = info.parameter_index("amplitude_m");
    let mut reference = vec![0.0; info.reference.len()];
    while let Some(tick) = node.next()? {
        let a = amplitude.and_then(|i| node.parameter(i)).unwrap_or(0.05);
        reference[0] = a * (2.0 * std::f64::consts::PI * 0.5 * tick.time_s).sin();
        let Some(named) = fault.misbehave(tick.k, &mut reference) else {
            return Ok(());
        };
        node.send(named, &reference)?;
    }
    Ok(())
}

/// The rig's simulation as a model of the user's, with the faults on request.
struct Misbehaving<'f> {
    plant: Box<dyn hil_sim::Plant>,
    fault: &'f Fault,
}

impl PlantModel for Misbehaving<'_> {
    fn measure(&mut self, tick: u64, out: &mut [f64]) -> Result<(), ModelError> {
        if self.fault.at(tick, "crash") {
            std::process::abort();
        }
        if self.fault.at(tick, "exit") {
            std::process::exit(0);
        }
        self.plant.measure(tick, out);
        if self.fault.at(tick, "nan") {
            out[0] = f64::NAN;
        }
        Ok(())
    }

    fn advance(&mut self, tick: u64, command: &[f64], reference: &[f64]) -> Result<(), ModelError> {
        if self.fault.at(tick, "error") {
            return Err("the solver diverged".into());
        }
        self.plant.advance(command, reference);
        Ok(())
    }
}

fn plant(fault: &Fault) -> Result<(), hil_node::NodeError> {
    let node = PlantNode::from_env()?;
    // The model a user would build from the loop's plan: the rig's simulation.
    let plan = hil_plan::Plan::load(&hil_plan::LoopArgs {
        config: std::env::var_os(hil_node::env::LOOP_CONFIG).map(Into::into),
        ..Default::default()
    })
    .map_err(|e| hil_node::NodeError::Plan(e.to_string()))?;
    let settings = plan.settings();
    let plant = hil_sim::build(
        &plan.config.rig,
        &plan.layouts.reference,
        settings.dt_s(),
        settings.seed,
    )
    .map_err(|e| hil_node::NodeError::Plan(e.to_string()))?;
    node.run(&mut Misbehaving { plant, fault })
}
