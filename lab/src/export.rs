//! `hil export-fmu`: the plant of a loop's rig as a co-simulation FMU (FMI 3.0 or 2.0), for a
//! user's Modelica, Simulink or Python models. The rig is the loop's (`--rig`, or the `[rig]`
//! of `--config`, such as the file `hil ident --write-plant` writes with the identified
//! parameters); its numbers become the FMU's parameters, the loop's period its sample period.

use std::path::PathBuf;

use anyhow::Context as _;
use hil_fmu::FmiVersion;
use hil_fmu::export::{self, RigResource, Variables};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::BadInput;

/// The library every exported FMU carries, built beside the hil binaries.
const LIBRARY: &str = "libhil_fmu_plant.so";

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The rig whose plant is exported: `emps`, `emps-lqg`, `ells`.
    #[arg(long, value_name = "NAME")]
    pub rig: Option<String>,
    /// A loop configuration (or the file `hil ident --write-plant` wrote) whose `[rig]` is
    /// exported, with its rate and seed.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The FMU's sample period, as a rate (default: the loop's, the rig's own).
    #[arg(long, value_name = "HZ")]
    pub rate_hz: Option<f64>,
    /// The start of the FMU's `seed` parameter (its noise sources).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The FMI version of the FMU.
    #[arg(long, value_enum, default_value = "3")]
    pub fmi: Fmi,
    /// Where the FMU is written.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fmi {
    #[value(name = "2")]
    V2,
    #[value(name = "3")]
    V3,
}

pub fn export_fmu(args: &ExportArgs) -> anyhow::Result<()> {
    let loop_args = LoopArgs {
        config: args.config.clone(),
        rig: args.rig.clone(),
        rate_hz: args.rate_hz,
        seed: args.seed,
        ..LoopArgs::default()
    };
    let plan = Plan::load(&loop_args).map_err(BadInput::from_display)?;
    let rig = &plan.config.rig;
    let settings = plan.settings();
    let version = match args.fmi {
        Fmi::V2 => FmiVersion::V2,
        Fmi::V3 => FmiVersion::V3,
    };
    let library = hil_runtime::cli::installed(LIBRARY).ok_or_else(|| {
        BadInput(format!(
            "{LIBRARY}, the library inside every exported FMU, is not built beside hil: run ./scripts/install.sh"
        ))
    })?;
    let resource =
        RigResource::new(rig, settings.seed, settings.dt_s()).map_err(BadInput::from_display)?;
    let variables = Variables::of(&resource).map_err(BadInput::from_display)?;
    export::write_fmu(rig, &resource, version, &library, &args.out)
        .map_err(BadInput::from_display)
        .with_context(|| format!("exporting rig `{}`", rig.name()))?;
    println!(
        "wrote {}: FMI {} co-simulation FMU `{}` of rig `{}` — outputs {} (sensor) and {} (truth), inputs {}, {} parameters, sample period {} s",
        args.out.display(),
        match version {
            FmiVersion::V2 => "2.0",
            FmiVersion::V3 => "3.0",
        },
        export::model_identifier(rig),
        rig.name(),
        names(variables.sensor.iter().map(|s| &s.name)),
        names(variables.truth.iter().map(|s| &s.name)),
        names(
            variables
                .inputs
                .iter()
                .chain(&variables.disturbances)
                .map(|s| &s.name)
        ),
        variables.parameters.len(),
        resource.period_s,
    );
    Ok(())
}

fn names<'a>(names: impl Iterator<Item = &'a String>) -> String {
    names.map(String::as_str).collect::<Vec<_>>().join(", ")
}
