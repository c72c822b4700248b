//! `hil-plant`: the simulated rig in the plant's place, clock master of its loop. The tick is
//! `hil_runtime::master`'s, the model on the clock `hil_runtime::model`'s: this binary binds
//! the rig's simulation to them.

use std::process::ExitCode;

use clap::Parser;
use hil_contract::Role;
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::{BadInput, ClockMasterArgs, exit_with, parse_cli};
use hil_runtime::master::{self, MasterSetup, SideError};
use hil_runtime::model::{ModelSide, PlantModel};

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
    if let Some(plant) = &plan.config.plant {
        return Err(BadInput(format!(
            "[plant] kind = \"{}\" stands in the plant's place; `hil up` starts it, not hil-plant",
            match plant {
                hil_plan::PlantConfig::Process(_) => "process",
            }
        ))
        .into());
    }
    let settings = plan.settings();
    let plant = hil_sim::build(
        &plan.config.rig,
        &plan.layouts.reference,
        settings.dt_s(),
        settings.seed,
    )
    .map_err(BadInput::from_display)?;
    let setup = MasterSetup::from_plan(&plan, Role::Plant, &cli.master);
    let mut model = Simulated(plant);
    master::run(&setup, &cli.master, &mut ModelSide::new(&plan, &mut model))?;
    Ok(())
}

/// The rig's simulation, whose steps cannot fail.
struct Simulated(Box<dyn hil_sim::Plant>);

impl PlantModel for Simulated {
    fn measure(&mut self, tick: u64, out: &mut [f64]) -> Result<(), SideError> {
        self.0.measure(tick, out);
        Ok(())
    }

    fn truth(&self, out: &mut [f64]) {
        self.0.truth(out);
    }

    fn advance(&mut self, _tick: u64, command: &[f64], reference: &[f64]) -> Result<(), SideError> {
        self.0.advance(command, reference);
        Ok(())
    }
}
