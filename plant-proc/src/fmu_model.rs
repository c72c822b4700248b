//! A model of the user's as an FMU in the plant's place: its library loaded in this process,
//! its variables bound to the rig's signals, one communication step of the loop's period per
//! tick. Sensor k is the FMU's outputs at t_k; command k is set on its inputs and held over
//! the step [t_k, t_k+1). A step that fails ends the loop with the FMU's own words.
//!
//! Beside the table's bindings, an FMU input named like one of the scenario's signals (a
//! disturbance such as `load_force_n`, or `scenario.<name>` where the FMU measures it too) is
//! fed from the reference, as an FMU that `hil export-fmu` wrote has them; a disturbance the
//! scenario feeds and the FMU has no input for is refused. (The loop records no truth of an
//! FMU: every process plans the loop's streams, and only this one reads the FMU.)

use std::path::Path;

use hil_fmu::binding::{present, units_agree};
use hil_fmu::export::SCENARIO_PREFIX;
use hil_fmu::ode::Method;
use hil_fmu::{Binding, Causality, CoSimulation, Fmu};
use hil_plan::{FmuIntegrator, FmuPlant, Plan};
use hil_runtime::cli::BadInput;
use hil_runtime::master::SideError;
use hil_runtime::model::PlantModel;

pub struct FmuModel {
    // The instance before the unpacked FMU: it is freed before its library's files go.
    instance: Box<dyn CoSimulation>,
    _fmu: Fmu,
    /// Libraries the FMU's binary needs from its host, kept loaded for as long as it runs.
    _host: Vec<libloading::os::unix::Library>,
    inputs: Vec<u32>,
    outputs: Vec<u32>,
    /// Reference signals the FMU takes: their places in the reference layout, their value
    /// references.
    fed: (Vec<usize>, Vec<u32>),
    fed_values: Vec<f64>,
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
        let units = |layout: &hil_contract::Layout, n: usize| {
            (0..n)
                .map(|i| layout.unit(i).to_string())
                .collect::<Vec<_>>()
        };
        for (bound, layout) in [
            (&binding.inputs, &plan.layouts.command),
            (&binding.outputs, &plan.layouts.sensor),
        ] {
            let units = units(layout, bound.len());
            let units: Vec<&str> = units.iter().map(String::as_str).collect();
            units_agree(&fmu.description, bound, &units).map_err(BadInput::from_display)?;
        }
        let refs = |b: &[hil_fmu::Bound]| b.iter().map(|b| b.value_reference).collect();
        let inputs: Vec<u32> = refs(&binding.inputs);
        let outputs: Vec<u32> = refs(&binding.outputs);
        // A disturbance the FMU also has as an output is its input under the scenario's prefix.
        let prefixed: Vec<String> = plan
            .layouts
            .reference
            .names()
            .iter()
            .map(|n| format!("{SCENARIO_PREFIX}{n}"))
            .collect();
        let fed: (Vec<usize>, Vec<u32>) = present(
            &fmu.description,
            plan.layouts.reference.names(),
            Causality::Input,
        )
        .into_iter()
        .chain(present(&fmu.description, &prefixed, Causality::Input))
        .filter(|(_, b)| !inputs.contains(&b.value_reference))
        .map(|(i, b)| (i, b.value_reference))
        .collect();
        refuse_unfed_disturbances(plan, &fmu, &fed.0)?;
        let tolerance = config
            .tolerance
            .or(fmu.description.default_tolerance)
            .unwrap_or(1e-6);
        let integrator = config.integrator.map(|i| match i {
            FmuIntegrator::Rk4 => Method::Rk4 {
                steps: config.rk4_steps.unwrap_or(10),
            },
            FmuIntegrator::Adaptive => Method::Adaptive { tolerance },
        });
        let mut instance =
            hil_fmu::instantiate(&fmu, "plant", integrator).map_err(BadInput::from_display)?;
        for (p, value) in &binding.parameters {
            instance
                .set_real(&[p.value_reference], &[*value])
                .map_err(BadInput::from_display)?;
        }
        instance.initialize().map_err(BadInput::from_display)?;
        Ok(FmuModel {
            inputs,
            outputs,
            fed_values: vec![0.0; fed.0.len()],
            fed,
            instance,
            _fmu: fmu,
            _host: host,
            dt_s: plan.settings().dt_s(),
        })
    }
}

/// A disturbance of the rig that the scenario feeds (a load force, the benchmark's pulses)
/// which the FMU has no input for would be dropped without a word: refused, naming it.
fn refuse_unfed_disturbances(plan: &Plan, fmu: &Fmu, fed: &[usize]) -> Result<(), BadInput> {
    let reference = &plan.layouts.reference;
    let signals = plan.config.rig.signals();
    let unfed: Vec<&str> = signals
        .disturbances
        .iter()
        .filter(|d| reference.position(d).is_some_and(|i| !fed.contains(&i)))
        .map(String::as_str)
        .collect();
    if unfed.is_empty() {
        return Ok(());
    }
    let inputs = fmu.description.names_of(Causality::Input);
    Err(BadInput(format!(
        "scenario `{}` feeds {} into the plant; FMU `{}` has no input of that name (its inputs: {}): choose a scenario without it, or give the FMU the input",
        plan.config.scenario.name(),
        unfed.join(", "),
        fmu.description.model_name,
        if inputs.is_empty() {
            "none".to_string()
        } else {
            inputs.join(", ")
        }
    )))
}

impl PlantModel for FmuModel {
    fn measure(&mut self, _tick: u64, out: &mut [f64]) -> Result<(), SideError> {
        self.instance
            .get_real(&self.outputs, out)
            .map_err(|e| e.to_string().into())
    }

    fn advance(&mut self, tick: u64, command: &[f64], reference: &[f64]) -> Result<(), SideError> {
        self.instance
            .set_real(&self.inputs, command)
            .map_err(|e| -> SideError { e.to_string().into() })?;
        if !self.fed.1.is_empty() {
            for (i, v) in self.fed.0.iter().zip(self.fed_values.iter_mut()) {
                *v = reference.get(*i).copied().unwrap_or(0.0);
            }
            self.instance
                .set_real(&self.fed.1, &self.fed_values)
                .map_err(|e| -> SideError { e.to_string().into() })?;
        }
        // The communication point from the tick, not a running sum: t_k exactly k·dt.
        self.instance
            .do_step(tick as f64 * self.dt_s, self.dt_s)
            .map_err(|e| e.to_string().into())
    }
}
