//! `hil-plant`: the simulated rig in the plant's place, clock master of its loop. The tick is
//! `hil_runtime::master`'s, the model on the clock `hil_runtime::model`'s: this binary binds
//! the rig's simulation to them.

use std::process::ExitCode;

use clap::Parser;
use hil_contract::Role;
use hil_drive_link::{DriveConfig, OperatingMode};
use hil_ethercat::servo::{self, Carrier};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::{BadInput, ClockMasterArgs, exit_with, parse_cli};
use hil_runtime::master::{self, MasterSetup, SideError};
use hil_runtime::model::{ModelSide, PlantModel};
use hil_sim::servo::{DriveLoops, ServoTuning, SetPoint};

mod fmu_model;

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
        let Some(fmu) = plant.fmu() else {
            return Err(BadInput(
                "[plant] kind = \"process\" stands in the plant's place; `hil up` starts it, not hil-plant"
                    .into(),
            )
            .into());
        };
        let mut model = fmu_model::FmuModel::open(&plan, fmu)?;
        let setup = MasterSetup::from_plan(&plan, Role::Plant, &cli.master);
        master::run(&setup, &cli.master, &mut ModelSide::new(&plan, &mut model))?;
        return Ok(());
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
    let (through, loops) = match &plan.config.simulated_drive {
        Some(drive) => {
            let rig = &plan.config.rig;
            let inputs = &plan.layouts.command.names()[..plan.inputs];
            let sensors = plan.layouts.sensor.names();
            let sensors =
                servo::carriers(rig, &drive.sensor, sensors, "sensor signal").map_err(BadInput)?;
            let loops = drive_loops(&plan, drive, &sensors)?;
            let inputs = servo::carriers(rig, &drive.inputs, inputs, "input").map_err(BadInput)?;
            (Some((sensors, inputs)), loops)
        }
        None => (None, None),
    };
    let mut model = Simulated {
        plant,
        through,
        loops,
        position: 0.0,
        command: Vec::new(),
    };
    master::run(&setup, &cli.master, &mut ModelSide::new(&plan, &mut model))?;
    Ok(())
}

/// The loops of a simulated drive in CSV or CSP, on the rig's tuning, and which sensor signal
/// is the position they close on (the one in 0x6064, as the drive's encoder reads it).
fn drive_loops(
    plan: &Plan,
    drive: &DriveConfig,
    sensors: &[Carrier],
) -> Result<Option<(DriveLoops, usize)>, BadInput> {
    let set_point = match drive.mode {
        OperatingMode::Cst => return Ok(None),
        OperatingMode::Csv => SetPoint::Velocity,
        OperatingMode::Csp => SetPoint::Position,
    };
    let rig = &plan.config.rig;
    let refuse = |why: String| BadInput(format!("[drive] mode = \"{}\": {why}", drive.mode_name()));
    let tuning = ServoTuning::for_rig(rig).ok_or_else(|| {
        refuse(format!(
            "rig `{}` has no axis a drive's loops could close on",
            rig.name()
        ))
    })?;
    if rig.signals().inputs.len() != 1 {
        return Err(refuse(format!(
            "rig `{}` has {} inputs; a drive's loops drive one",
            rig.name(),
            rig.signals().inputs.len()
        )));
    }
    let position = sensors
        .iter()
        .position(|c| c.object.index == servo::POSITION_ACTUAL)
        .ok_or_else(|| refuse("no sensor signal travels in the position actual value (0x6064), which the drive's loops close on".into()))?;
    let dt_s = plan.settings().dt_s();
    Ok(Some((DriveLoops::new(set_point, tuning, dt_s), position)))
}

/// The rig's simulation, whose steps cannot fail; seen through a drive's objects when it
/// stands for a drive on a bus (`through`: what carries each sensor signal and input), behind
/// the drive's own loops when it runs in CSV or CSP (`loops`, on the sensor signal at the
/// index with it).
struct Simulated {
    plant: Box<dyn hil_sim::Plant>,
    through: Option<(Vec<Carrier>, Vec<Carrier>)>,
    loops: Option<(DriveLoops, usize)>,
    /// The position the drive's encoder read at this tick.
    position: f64,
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
        if let Some((_, i)) = &self.loops {
            self.position = out[*i];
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
        if let Some((loops, _)) = &mut self.loops {
            let demand = loops.demand(self.command[0], self.position);
            self.command.clear();
            self.command.push(demand);
        }
        self.plant.advance(&self.command, reference);
        Ok(())
    }
}
