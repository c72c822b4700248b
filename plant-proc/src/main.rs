//! `hil-plant`: the simulated rig in the plant's place, clock master of its loop. The tick is
//! `hil_runtime::master`'s, the model on the clock `hil_runtime::model`'s: this binary binds
//! the rig's simulation to them.

use std::process::ExitCode;

use clap::Parser;
use hil_contract::Role;
use hil_ethercat::servo::{self, Carrier};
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
    let through = match &plan.config.simulated_drive {
        Some(drive) => {
            let rig = &plan.config.rig;
            let inputs = &plan.layouts.command.names()[..plan.inputs];
            let sensors = plan.layouts.sensor.names();
            Some((
                servo::carriers(rig, &drive.sensor, sensors, "sensor signal").map_err(BadInput)?,
                servo::carriers(rig, &drive.inputs, inputs, "input").map_err(BadInput)?,
            ))
        }
        None => None,
    };
    let mut model = Simulated {
        plant,
        through,
        command: Vec::new(),
    };
    master::run(&setup, &cli.master, &mut ModelSide::new(&plan, &mut model))?;
    Ok(())
}

/// The rig's simulation, whose steps cannot fail; seen through a drive's objects when it
/// stands for a drive on a bus (`through`: what carries each sensor signal and input).
struct Simulated {
    plant: Box<dyn hil_sim::Plant>,
    through: Option<(Vec<Carrier>, Vec<Carrier>)>,
    command: Vec<f64>,
}

impl PlantModel for Simulated {
    fn measure(&mut self, tick: u64, out: &mut [f64]) -> Result<(), SideError> {
        self.plant.measure(tick, out);
        if let Some((sensors, _)) = &self.through {
            for (v, c) in out.iter_mut().zip(sensors) {
                *v = c.quantise(*v);
            }
        }
        Ok(())
    }

    fn truth(&self, out: &mut [f64]) {
        self.plant.truth(out);
    }

    fn advance(&mut self, _tick: u64, command: &[f64], reference: &[f64]) -> Result<(), SideError> {
        let Some((_, inputs)) = &self.through else {
            self.plant.advance(command, reference);
            return Ok(());
        };
        self.command.clear();
        self.command.extend_from_slice(command);
        for (v, c) in self.command.iter_mut().zip(inputs) {
            *v = c.quantise(*v);
        }
        self.plant.advance(&self.command, reference);
        Ok(())
    }
}
