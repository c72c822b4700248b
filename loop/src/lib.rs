//! A loop in one process, with no IPC: the plan's models built once and stepped tick by tick in
//! the order the processes of a multi-process loop keep (reference k, sensor k, command k,
//! then the plant over [t_k, t_k+1)). It is the reference a lockstep `hil up` must match bit
//! for bit, and what the studies run their experiments on.

pub mod run;

use hil_plan::Plan;
use hil_runtime::step::{ControllerStep, ReferenceStep};
use hil_sim::Plant;

pub use run::{RunOutcome, TickObserver, TickSamples, run_in_process, run_observed};

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BuildError(pub String);

/// A plan with its models: the simulated plant, and the controller's and the reference
/// generator's steps, the same the processes run.
pub struct LoopModels {
    pub plan: Plan,
    pub plant: Box<dyn Plant>,
    pub controller: ControllerStep,
    pub reference: ReferenceStep,
}

impl LoopModels {
    pub fn build(plan: Plan) -> Result<LoopModels, BuildError> {
        let bad = |e: &dyn std::fmt::Display| BuildError(e.to_string());
        let settings = plan.settings();
        if plan.config.plant.is_some() {
            return Err(BuildError(
                "[plant] kind = \"process\" runs as a process of its own, which `hil up` starts; it cannot run inside this one"
                    .into(),
            ));
        }
        let plant = hil_sim::build(
            &plan.config.rig,
            &plan.layouts.reference,
            settings.dt_s(),
            settings.seed,
        )
        .map_err(|e| bad(&e))?;
        let controller = ControllerStep::new(&plan, "hil run").map_err(|e| bad(&e))?;
        let reference = ReferenceStep::new(&plan, "hil run").map_err(|e| bad(&e))?;
        Ok(LoopModels {
            plan,
            plant,
            controller,
            reference,
        })
    }
}
