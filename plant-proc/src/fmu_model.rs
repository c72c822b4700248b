//! A model of the user's as an FMU in the plant's place: its library loaded in this process,
//! its variables bound to the rig's signals, one communication step of the loop's period per
//! tick. Sensor k is the FMU's outputs at t_k; command k is set on its inputs and held over
//! the step [t_k, t_k+1). A step that fails ends the loop with the FMU's own words.

use std::path::Path;

use hil_fmu::fmi2::Instance;
use hil_fmu::{Binding, Fmu};
use hil_plan::{FmuPlant, Plan};
use hil_runtime::cli::BadInput;
use hil_runtime::master::SideError;
use hil_runtime::model::PlantModel;

pub struct FmuModel {
    // The instance before the unpacked FMU: it is freed before its library's files go.
    instance: Instance,
    _fmu: Fmu,
    /// Libraries the FMU's binary needs from its host, kept loaded for as long as it runs.
    _host: Vec<libloading::os::unix::Library>,
    inputs: Vec<u32>,
    outputs: Vec<u32>,
    dt_s: f64,
}

impl FmuModel {
    /// Loads the host libraries, opens and binds the FMU, sets its parameters and
    /// initialises it: every refusal before the loop starts, naming what is wrong.
    pub fn open(plan: &Plan, config: &FmuPlant) -> Result<FmuModel, BadInput> {
        let host = config
            .host_libraries
            .iter()
            .map(|path| {
                // SAFETY: a library the loop's file names for the FMU to use; loaded once, its
                // symbols global, as a host that is that program would have them.
                unsafe {
                    libloading::os::unix::Library::open(
                        Some(path),
                        libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
                    )
                }
                .map_err(|e| BadInput(format!("[plant] host_libraries: {path}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let fmu = Fmu::open(Path::new(&config.path)).map_err(BadInput::from_display)?;
        let inputs = &plan.layouts.command.names()[..plan.inputs];
        let sensors = plan.layouts.sensor.names();
        let parameters: Vec<(&str, f64)> = config
            .parameters
            .iter()
            .map(|(n, v)| (n.as_str(), *v))
            .collect();
        let binding = Binding::new(
            &fmu.description,
            &FmuPlant::bind(inputs, &config.inputs),
            &FmuPlant::bind(sensors, &config.outputs),
            &parameters,
        )
        .map_err(BadInput::from_display)?;
        let mut instance = Instance::new(&fmu, "plant").map_err(BadInput::from_display)?;
        for (p, value) in &binding.parameters {
            instance
                .set_real(&[p.value_reference], &[*value])
                .map_err(BadInput::from_display)?;
        }
        instance.initialize().map_err(BadInput::from_display)?;
        let refs = |b: &[hil_fmu::Bound]| b.iter().map(|b| b.value_reference).collect();
        Ok(FmuModel {
            inputs: refs(&binding.inputs),
            outputs: refs(&binding.outputs),
            instance,
            _fmu: fmu,
            _host: host,
            dt_s: plan.settings().dt_s(),
        })
    }
}

impl PlantModel for FmuModel {
    fn measure(&mut self, _tick: u64, out: &mut [f64]) -> Result<(), SideError> {
        self.instance
            .get_real(&self.outputs, out)
            .map_err(|e| e.to_string().into())
    }

    fn advance(&mut self, tick: u64, command: &[f64], _reference: &[f64]) -> Result<(), SideError> {
        self.instance
            .set_real(&self.inputs, command)
            .map_err(|e| -> SideError { e.to_string().into() })?;
        // The communication point from the tick, not a running sum: t_k exactly k·dt.
        self.instance
            .do_step(tick as f64 * self.dt_s, self.dt_s)
            .map_err(|e| e.to_string().into())
    }
}
