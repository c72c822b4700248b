//! The library inside every FMU that `hil export-fmu` writes: a rig's simulated plant
//! (`hil-sim`, the arithmetic the loop's plant process runs) behind the FMI 2.0 and FMI 3.0
//! co-simulation interfaces ([`fmi2`], [`fmi3`]). One binary serves every rig: the rig comes
//! from the FMU's `resources/rig.toml`, its variables from `hil_fmu::export::Variables`, the
//! function that wrote the FMU's description.
//!
//! The model is discrete-time at its sample period (the parameter `sample_period_s`, the
//! rig's rate by default): a communication step is a whole number of periods, the inputs held
//! over it; the outputs at a communication point are the sensor sample and the truth of the
//! state there. What an importer sees is what the loop's plant process computes, step for
//! step, bit for bit.

mod ffi;
pub mod fmi2;
pub mod fmi3;

use std::path::{Path, PathBuf};

use hil_contract::Layout;
use hil_fmu::export::{self, Named, Number, RigResource, Variables};
use hil_sim::Plant;

/// FMI's status values, the same numbers in 2.0 and 3.0 (OK … Fatal).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
}

/// Where an instance is in FMI's state machine (the parts co-simulation has).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
}

/// How an instance tells its importer what went wrong (FMI 2.0's variadic logger, FMI 3.0's
/// callback), bound at instantiation.
pub trait Logger {
    fn log(&self, status: Status, category: &str, message: &str);
}

/// A rig's plant as one FMU instance, whichever FMI version calls it.
pub struct Model {
    logger: Box<dyn Logger>,
    logging_on: bool,
    resource: RigResource,
    variables: Variables,
    /// The parameters' values now (starts until set).
    parameters: Vec<Number>,
    /// Command inputs, then disturbances.
    inputs: Vec<f64>,
    /// Sensor signals, then truth, at the current communication point.
    outputs: Vec<f64>,
    plant: Option<Built>,
    start_time: f64,
    mode: Mode,
}

/// A plant built from the parameters' values, and where it is.
struct Built {
    plant: Box<dyn Plant>,
    period_s: f64,
    tick: u64,
}

/// What went wrong, for the importer's log; the call then returns `Error`.
type Fault = String;

impl Model {
    /// An instance of the FMU whose resources are in `resources`; `token` is the one the
    /// importer read from the description.
    pub fn new(
        resources: &Path,
        token: &str,
        logger: Box<dyn Logger>,
        logging_on: bool,
    ) -> Result<Model, (Box<dyn Logger>, Fault)> {
        let file = resources.join(export::RIG_RESOURCE);
        let resource = match RigResource::read(&file) {
            Ok(r) => r,
            Err(e) => return Err((logger, e.to_string())),
        };
        if resource.token != token {
            let fault = format!(
                "the instantiation token {token} is not this FMU's ({}): its modelDescription.xml and {} were not written together",
                resource.token,
                file.display()
            );
            return Err((logger, fault));
        }
        let variables = match Variables::of(&resource) {
            Ok(v) => v,
            Err(e) => return Err((logger, e.to_string())),
        };
        Ok(Model {
            logger,
            logging_on,
            parameters: variables.parameters.iter().map(|p| p.value).collect(),
            inputs: vec![0.0; variables.all_inputs()],
            outputs: vec![f64::NAN; variables.outputs()],
            resource,
            variables,
            plant: None,
            start_time: 0.0,
            mode: Mode::Instantiated,
        })
    }

    /// Logs `fault` (errors are always reported, whether or not logging is on) and gives the
    /// status that goes with it.
    fn report(&self, result: Result<(), Fault>) -> Status {
        match result {
            Ok(()) => Status::Ok,
            Err(fault) => {
                self.logger.log(Status::Error, "logStatusError", &fault);
                Status::Error
            }
        }
    }

    fn debug(&self, message: &str) {
        if self.logging_on {
            self.logger.log(Status::Ok, "logEvents", message);
        }
    }

    pub fn set_logging(&mut self, on: bool) {
        self.logging_on = on;
    }

    pub fn set_start_time(&mut self, start_time: f64) -> Status {
        let result = self
            .expect(&[Mode::Instantiated], "set up the experiment")
            .and_then(|()| {
                if start_time.is_finite() {
                    self.start_time = start_time;
                    Ok(())
                } else {
                    Err(format!("start time {start_time} is not a number"))
                }
            });
        self.report(result)
    }

    pub fn enter_initialization(&mut self) -> Status {
        let result = self.expect(&[Mode::Instantiated], "enter initialization mode");
        if result.is_ok() {
            self.mode = Mode::Initialization;
        }
        self.report(result)
    }

    /// Builds the plant from the parameters' values: the rig validated as `hil up` validates
    /// it, a value it refuses named.
    pub fn exit_initialization(&mut self) -> Status {
        let result = self
            .expect(&[Mode::Initialization], "exit initialization mode")
            .and_then(|()| self.build());
        if result.is_ok() {
            self.mode = Mode::Stepping;
            self.debug("initialised: the plant is built from the parameters' values");
        }
        self.report(result)
    }

    pub fn terminate(&mut self) -> Status {
        let result = self.expect(&[Mode::Stepping, Mode::Initialization], "terminate");
        if result.is_ok() {
            self.mode = Mode::Terminated;
        }
        self.report(result)
    }

    /// Back to the instantiated state with the parameters' starts.
    pub fn reset(&mut self) -> Status {
        self.parameters = self.variables.parameters.iter().map(|p| p.value).collect();
        self.inputs.fill(0.0);
        self.outputs.fill(f64::NAN);
        self.plant = None;
        self.start_time = 0.0;
        self.mode = Mode::Instantiated;
        Status::Ok
    }

    fn expect(&self, modes: &[Mode], to: &str) -> Result<(), Fault> {
        if modes.contains(&self.mode) {
            Ok(())
        } else {
            Err(format!("cannot {to} in {:?} mode", self.mode))
        }
    }

    fn build(&mut self) -> Result<(), Fault> {
        let values: Vec<export::Parameter> = self
            .variables
            .parameters
            .iter()
            .zip(&self.parameters)
            .map(|(p, v)| export::Parameter {
                value: *v,
                ..p.clone()
            })
            .collect();
        let table = export::with_values(&self.resource.rig, &values);
        let rig = export::rig_config(&table).map_err(|e| e.to_string())?;
        let named = |name: &str| {
            self.variables
                .parameters
                .iter()
                .position(|p| p.name == name)
                .map(|i| self.parameters[i])
        };
        let period_s = match named(export::SAMPLE_PERIOD) {
            Some(Number::Real(p)) if p.is_finite() && p > 0.0 => p,
            other => {
                return Err(format!(
                    "{} = {other:?}: a sample period is a positive number of seconds",
                    export::SAMPLE_PERIOD
                ));
            }
        };
        let seed = match named(export::SEED) {
            Some(Number::Integer(s)) => u64::try_from(s)
                .map_err(|_| format!("{} = {s}: a seed is not negative", export::SEED))?,
            _ => self.resource.seed,
        };
        // The plant binds its disturbances by the scenario's names.
        let disturbances = Layout::new(self.variables.disturbances.iter().map(|d| {
            d.name
                .strip_prefix(export::SCENARIO_PREFIX)
                .unwrap_or(&d.name)
                .to_string()
        }));
        let plant = hil_sim::build(&rig, &disturbances, period_s, seed)
            .map_err(|e| format!("[rig] {}: {e}", rig.name()))?;
        self.plant = Some(Built {
            plant,
            period_s,
            tick: 0,
        });
        self.measure();
        Ok(())
    }

    fn measure(&mut self) {
        if let Some(built) = &self.plant {
            let (sensor, truth) = self.outputs.split_at_mut(self.variables.sensor.len());
            built.plant.measure(built.tick, sensor);
            built.plant.truth(truth);
        }
    }

    /// One communication step `[t, t + h)`: a whole number of sample periods with the inputs
    /// held, then the outputs at t + h.
    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        let result = self.step(t, h);
        self.report(result)
    }

    fn step(&mut self, t: f64, h: f64) -> Result<(), Fault> {
        self.expect(&[Mode::Stepping], "do a step")?;
        let commands = self.variables.inputs.len();
        let start_time = self.start_time;
        let Some(built) = &mut self.plant else {
            return Err("no plant: initialisation did not finish".into());
        };
        let period = built.period_s;
        // A tolerance of rounding only: importers compute the step as the difference of two
        // communication points (FMPy: (n+1)·h − n·h).
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * period;
        let now = start_time + built.tick as f64 * period;
        if !close(t, now) {
            return Err(format!(
                "the communication point t = {t} s is not where the last step ended ({now} s)"
            ));
        }
        let periods = (h / period).round();
        if !(h.is_finite() && periods >= 1.0 && close(periods * period, h)) {
            return Err(format!(
                "a communication step of {h} s is not a whole number of the model's sample period ({period} s; parameter {})",
                export::SAMPLE_PERIOD
            ));
        }
        let (command, disturbance) = self.inputs.split_at(commands);
        for _ in 0..periods as u64 {
            built.plant.advance(command, disturbance);
            built.tick += 1;
        }
        self.measure();
        Ok(())
    }

    /// The time of the current communication point (the last successful one).
    pub fn time(&self) -> f64 {
        self.start_time
            + self
                .plant
                .as_ref()
                .map_or(0.0, |b| b.tick as f64 * b.period_s)
    }

    pub fn get_real(&self, refs: &[u32], values: &mut [f64]) -> Status {
        let result = self.each(refs, values.len(), |i, named| {
            values[i] = match named {
                Named::Output(o) => self.outputs[o],
                Named::Input(n) => self.inputs[n],
                Named::Parameter(p) => match self.parameters[p] {
                    Number::Real(v) => v,
                    Number::Integer(_) => return Err(self.not_of_type(refs[i], "Integer")),
                },
            };
            Ok(())
        });
        self.report(result)
    }

    pub fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Status {
        let result = self.set(refs, values.len(), |model, i, named| match named {
            Named::Input(n) => {
                model.inputs[n] = values[i];
                Ok(())
            }
            Named::Parameter(p) => match model.parameters[p] {
                Number::Real(_) => {
                    model.parameters[p] = Number::Real(values[i]);
                    Ok(())
                }
                Number::Integer(_) => Err(model.not_of_type(refs[i], "Integer")),
            },
            Named::Output(_) => Err(format!("{} is an output", model.name(refs[i]))),
        });
        self.report(result)
    }

    pub fn get_integer(&self, refs: &[u32], values: &mut [i64]) -> Status {
        let result = self.each(refs, values.len(), |i, named| match named {
            Named::Parameter(p) => match self.parameters[p] {
                Number::Integer(v) => {
                    values[i] = v;
                    Ok(())
                }
                Number::Real(_) => Err(self.not_of_type(refs[i], "Real")),
            },
            _ => Err(self.not_of_type(refs[i], "Real")),
        });
        self.report(result)
    }

    pub fn set_integer(&mut self, refs: &[u32], values: &[i64]) -> Status {
        let result = self.set(refs, values.len(), |model, i, named| match named {
            Named::Parameter(p) => match model.parameters[p] {
                Number::Integer(_) => {
                    model.parameters[p] = Number::Integer(values[i]);
                    Ok(())
                }
                Number::Real(_) => Err(model.not_of_type(refs[i], "Real")),
            },
            _ => Err(model.not_of_type(refs[i], "Real")),
        });
        self.report(result)
    }

    /// A call on variables of a type this FMU has none of: fine when it names none.
    pub fn none_of(&self, call: &str, refs: usize) -> Status {
        if refs == 0 {
            return Status::Ok;
        }
        self.report(Err(format!("{call}: this FMU has no variable of its type")))
    }

    /// A function this FMU does not offer (its description says so).
    pub fn unsupported(&self, call: &str) -> Status {
        self.report(Err(format!(
            "{call} is not offered by this FMU (see its modelDescription.xml)"
        )))
    }

    fn each(
        &self,
        refs: &[u32],
        values: usize,
        mut at: impl FnMut(usize, Named) -> Result<(), Fault>,
    ) -> Result<(), Fault> {
        if values < refs.len() {
            return Err(format!(
                "{} value references but room for {values} values",
                refs.len()
            ));
        }
        for (i, &vr) in refs.iter().enumerate() {
            let named = self
                .variables
                .lookup(vr)
                .ok_or_else(|| format!("no variable has value reference {vr}"))?;
            at(i, named)?;
        }
        Ok(())
    }

    /// Sets variables: parameters only before the plant is built (they are `fixed`), inputs
    /// until the instance terminates.
    fn set(
        &mut self,
        refs: &[u32],
        values: usize,
        mut at: impl FnMut(&mut Model, usize, Named) -> Result<(), Fault>,
    ) -> Result<(), Fault> {
        if values < refs.len() {
            return Err(format!(
                "{} value references but {values} values",
                refs.len()
            ));
        }
        for (i, &vr) in refs.iter().enumerate() {
            let named = self
                .variables
                .lookup(vr)
                .ok_or_else(|| format!("no variable has value reference {vr}"))?;
            match (named, self.mode) {
                (Named::Parameter(_), Mode::Stepping | Mode::Terminated) => {
                    return Err(format!(
                        "{} is a fixed parameter: set it before initialisation ends",
                        self.name(vr)
                    ));
                }
                (Named::Input(_), Mode::Terminated) => {
                    return Err("the instance has terminated".into());
                }
                _ => {}
            }
            at(self, i, named)?;
        }
        Ok(())
    }

    fn name(&self, vr: u32) -> String {
        let v = &self.variables;
        let name = match v.lookup(vr) {
            Some(Named::Output(i)) => v.sensor.iter().chain(&v.truth).nth(i).map(|s| &s.name),
            Some(Named::Input(i)) => v
                .inputs
                .iter()
                .chain(&v.disturbances)
                .nth(i)
                .map(|s| &s.name),
            Some(Named::Parameter(i)) => v.parameters.get(i).map(|p| &p.name),
            None => None,
        };
        match name {
            Some(n) => format!("`{n}` (value reference {vr})"),
            None => format!("value reference {vr}"),
        }
    }

    fn not_of_type(&self, vr: u32, is: &str) -> Fault {
        format!("{} is a {is} variable", self.name(vr))
    }
}

/// The directory an importer gives as the FMU's resources: FMI 2.0 a `file:` URI
/// (`file:///…`, `file:/…`, percent-encoded), FMI 3.0 a path.
pub fn resource_dir(location: &str) -> PathBuf {
    let path = location
        .strip_prefix("file://localhost")
        .or_else(|| location.strip_prefix("file://"))
        .or_else(|| location.strip_prefix("file:"));
    match path {
        Some(path) => PathBuf::from(percent_decoded(path)),
        None => PathBuf::from(location),
    }
}

fn percent_decoded(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        if bytes[i] == b'%'
            && let (Some(h), Some(l)) = (
                bytes.get(i + 1).and_then(|b| hex(*b)),
                bytes.get(i + 2).and_then(|b| hex(*b)),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    struct Kept(Arc<Mutex<Vec<String>>>);
    impl Logger for Kept {
        fn log(&self, _status: Status, _category: &str, message: &str) {
            self.0.lock().unwrap().push(message.to_string());
        }
    }

    fn instance(rig: hil_rig::RigConfig) -> (Model, Arc<Mutex<Vec<String>>>, tempdir::Dir) {
        let dir = tempdir::Dir::new();
        let resource = RigResource::new(&rig, 3, 1e-3).unwrap();
        std::fs::write(
            dir.0.join(export::RIG_RESOURCE),
            toml::to_string(&resource).unwrap(),
        )
        .unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let model = Model::new(&dir.0, &resource.token, Box::new(Kept(log.clone())), false)
            .map_err(|(_, f)| f)
            .unwrap();
        (model, log, dir)
    }

    mod tempdir {
        pub struct Dir(pub std::path::PathBuf);
        impl Dir {
            pub fn new() -> Dir {
                static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
                let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let dir = std::env::temp_dir()
                    .join(format!("hil-fmu-plant-test-{}-{n}", std::process::id()));
                std::fs::create_dir_all(&dir).unwrap();
                Dir(dir)
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    /// The instance steps the rig's plant exactly as the loop's plant process does: measure
    /// k, then advance with command k.
    #[test]
    fn an_instance_steps_the_rigs_plant_bit_for_bit() {
        let rig = hil_rig::RigConfig::Emps(Default::default());
        let (mut model, _log, _dir) = instance(rig.clone());
        let dt = 1e-3;
        let mut plant = hil_sim::build(
            &rig,
            &Layout::new(["input_disturbance_v", "load_force_n"]),
            dt,
            3,
        )
        .unwrap();
        assert_eq!(model.enter_initialization(), Status::Ok);
        assert_eq!(model.exit_initialization(), Status::Ok);
        let vr_in = model.variables.input_vr(0);
        let vr_out = model.variables.output_vr(0);
        let mut expected = [0.0; 1];
        let mut got = [0.0; 1];
        for k in 0..500u64 {
            let u = (k as f64 * 0.01).sin() * 2.0;
            plant.measure(k, &mut expected);
            assert_eq!(model.get_real(&[vr_out], &mut got), Status::Ok);
            assert_eq!(got[0].to_bits(), expected[0].to_bits(), "tick {k}");
            assert_eq!(model.set_real(&[vr_in], &[u]), Status::Ok);
            plant.advance(&[u], &[0.0, 0.0]);
            assert_eq!(model.do_step(k as f64 * dt, dt), Status::Ok);
        }
    }

    #[test]
    fn a_step_that_is_not_whole_periods_and_a_late_parameter_are_refused_by_name() {
        let (mut model, log, _dir) = instance(hil_rig::RigConfig::Emps(Default::default()));
        model.enter_initialization();
        model.exit_initialization();
        assert_eq!(model.do_step(0.0, 0.0015), Status::Error);
        assert!(
            log.lock()
                .unwrap()
                .last()
                .unwrap()
                .contains("not a whole number")
        );
        // Two periods in one step, the rounding of a difference of times allowed.
        assert_eq!(model.do_step(0.0, 0.003 - 0.001), Status::Ok);
        assert!((model.time() - 0.002).abs() < 1e-15);
        let mass = model
            .variables
            .parameters
            .iter()
            .position(|p| p.name.ends_with("mass_kg"))
            .unwrap();
        let vr = model.variables.parameter_vr(mass);
        assert_eq!(model.set_real(&[vr], &[10.0]), Status::Error);
        assert!(
            log.lock()
                .unwrap()
                .last()
                .unwrap()
                .contains("fixed parameter")
        );
    }

    #[test]
    fn a_parameter_the_rig_refuses_fails_initialisation_with_its_reason() {
        let (mut model, log, _dir) = instance(hil_rig::RigConfig::Emps(Default::default()));
        let mass = model
            .variables
            .parameters
            .iter()
            .position(|p| p.name.ends_with("mass_kg"))
            .unwrap();
        let vr = model.variables.parameter_vr(mass);
        model.enter_initialization();
        assert_eq!(model.set_real(&[vr], &[-1.0]), Status::Ok);
        assert_eq!(model.exit_initialization(), Status::Error);
        let last = log.lock().unwrap().last().unwrap().clone();
        assert!(last.contains("mass"), "{last}");
    }

    #[test]
    fn a_resource_location_is_a_uri_or_a_path() {
        assert_eq!(
            resource_dir("file:///tmp/a%20b/resources/"),
            PathBuf::from("/tmp/a b/resources/")
        );
        assert_eq!(resource_dir("file:/tmp/x"), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("/tmp/x/"), PathBuf::from("/tmp/x/"));
    }
}
