//! The plant's place: a model of the user's ([`PlantModel`]) is the loop's clock master. The
//! node runs the same tick as `hil-plant` (`hil_runtime::master` with the model on the
//! process's clock, `hil_runtime::model`): sensor k from the model at t_k, command k applied
//! over [t_k, t_k+1), real time paced by the clock and every miss counted.

use std::path::Path;

use clap::Parser;
use hil_contract::Role;
use hil_plan::Plan;
use hil_runtime::cli::ClockMasterArgs;
use hil_runtime::master::{self, MasterError, MasterSetup};
use hil_runtime::model::{ModelSide, PlantModel};

use crate::{LoopInfo, NodeError, Started, env, load_plan};

/// The clock master's flags as `hil up` passes them to `hil-plant`.
#[derive(Parser, Debug)]
struct Flags {
    #[command(flatten)]
    master: ClockMasterArgs,
}

/// A process in the plant's place, before its loop runs.
pub struct PlantNode {
    plan: Plan,
    args: ClockMasterArgs,
    info: LoopInfo,
}

impl PlantNode {
    /// The node of a process `hil up` started: the loop's file, the report's place, the
    /// real-time priority and the clock master's flags from the environment ([`env`]).
    pub fn from_env() -> Result<PlantNode, NodeError> {
        let started = Started::read(Role::Plant)?;
        let flags = std::env::var(env::CLOCK_MASTER_ARGS).unwrap_or_default();
        let mut args = PlantNode::flags(&flags)?;
        args.report = started.report;
        args.fifo_priority = started.fifo_priority;
        PlantNode::open_with(&started.config, args)
    }

    /// The node of a process started by hand, in the loop of `loop_file`, with the clock
    /// master's default flags (a logger takes part).
    pub fn open(loop_file: &Path) -> Result<PlantNode, NodeError> {
        PlantNode::open_with(loop_file, PlantNode::flags("")?)
    }

    pub fn open_with(loop_file: &Path, args: ClockMasterArgs) -> Result<PlantNode, NodeError> {
        let plan = load_plan(loop_file)?;
        Ok(PlantNode {
            info: LoopInfo::of_plan(&plan, Role::Plant),
            plan,
            args,
        })
    }

    /// The clock master's flags in `text` (`--logger false --attach-timeout 5`).
    fn flags(text: &str) -> Result<ClockMasterArgs, NodeError> {
        Flags::try_parse_from(std::iter::once("plant").chain(text.split_whitespace()))
            .map(|f| f.master)
            .map_err(|e| NodeError::Environment {
                var: env::CLOCK_MASTER_ARGS,
                value: text.to_string(),
                why: e.kind().to_string(),
            })
    }

    pub fn info(&self) -> &LoopInfo {
        &self.info
    }

    /// Runs the loop with `model` in the plant's place, to its end. The error names what
    /// ended it otherwise: a step of the model that failed, a peer that died or broke the
    /// contract; the recording keeps every tick before it.
    pub fn run(self, model: &mut dyn PlantModel) -> Result<(), NodeError> {
        let setup = MasterSetup::from_plan(&self.plan, Role::Plant, &self.args);
        let mut side = ModelSide::new(&self.plan, model);
        master::run(&setup, &self.args, &mut side).map_err(|e| match e {
            MasterError::Ipc(ipc) => NodeError::Ipc(ipc),
            other => NodeError::Loop(other.to_string()),
        })
    }
}
