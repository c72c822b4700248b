//! An FMI 2.0 co-simulation instance (FMI 2.0 §4): the FMU's shared library loaded, its
//! functions resolved by their standard names, and the calls a fixed-step loop makes —
//! instantiate, set up the experiment, set parameters, initialise, then per step set the
//! inputs, `fmi2DoStep` and get the outputs. A call that does not return `fmi2OK` (or
//! `fmi2Warning`) is an error naming the call, the status and the model's last log message.

use std::ffi::{CString, c_char, c_int, c_uint, c_void};
use std::path::Path;

use crate::log::Log;
use crate::model_exchange::{Calls, Update};
use crate::{CoSimulation, Fmu, FmuError};

type Component = *mut c_void;
type Status = c_int;
type ValueReference = c_uint;

const OK: Status = 0;
const WARNING: Status = 1;
const MODEL_EXCHANGE: c_int = 0;
const CO_SIMULATION: c_int = 1;

fn status_name(status: Status) -> &'static str {
    match status {
        0 => "fmi2OK",
        1 => "fmi2Warning",
        2 => "fmi2Discard",
        3 => "fmi2Error",
        4 => "fmi2Fatal",
        5 => "fmi2Pending",
        _ => "an unknown status",
    }
}

/// `fmi2CallbackFunctions` (fmi2FunctionTypes.h).
#[repr(C)]
struct Callbacks {
    logger:
        unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...),
    allocate_memory: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free_memory: unsafe extern "C" fn(*mut c_void),
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    component_environment: *mut c_void,
}

unsafe extern "C" {
    /// `c/logger.c`: formats the message and calls [`hil_fmi2_log`].
    fn hil_fmi2_logger(
        environment: *mut c_void,
        instance: *const c_char,
        status: Status,
        category: *const c_char,
        message: *const c_char,
        ...
    );
}

unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc with the sizes the model asks for; it returns null or zeroed memory.
    unsafe { libc::calloc(n, size) }
}

unsafe extern "C" fn free(memory: *mut c_void) {
    // SAFETY: memory that `allocate` gave (or null).
    unsafe { libc::free(memory) }
}

/// The model's log, formatted (`c/logger.c` formats it): kept for what an error says.
///
/// # Safety
/// `environment` is the [`Log`] this module gave `fmi2Instantiate`; the strings are null or
/// NUL-terminated, as FMI 2.0 requires.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_fmi2_log(
    environment: *mut c_void,
    _instance: *const c_char,
    status: Status,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: see above.
    unsafe { Log::record(environment, status_name(status), category, message) }
}

/// `fmi2EventInfo`.
#[repr(C)]
#[derive(Debug, Default, Clone, Copy)]
struct EventInfo {
    new_discrete_states_needed: c_int,
    terminate_simulation: c_int,
    nominals_of_continuous_states_changed: c_int,
    values_of_continuous_states_changed: c_int,
    next_event_time_defined: c_int,
    next_event_time: f64,
}

/// The functions a model-exchange library adds (FMI 2.0 §3.2).
struct ModelExchangeFunctions {
    enter_event_mode: unsafe extern "C" fn(Component) -> Status,
    new_discrete_states: unsafe extern "C" fn(Component, *mut EventInfo) -> Status,
    enter_continuous_time_mode: unsafe extern "C" fn(Component) -> Status,
    completed_integrator_step:
        unsafe extern "C" fn(Component, c_int, *mut c_int, *mut c_int) -> Status,
    set_time: unsafe extern "C" fn(Component, f64) -> Status,
    set_continuous_states: unsafe extern "C" fn(Component, *const f64, usize) -> Status,
    get_derivatives: unsafe extern "C" fn(Component, *mut f64, usize) -> Status,
    get_event_indicators: unsafe extern "C" fn(Component, *mut f64, usize) -> Status,
    get_continuous_states: unsafe extern "C" fn(Component, *mut f64, usize) -> Status,
}

/// The functions of an FMI 2.0 library that a loop calls.
struct Functions {
    instantiate: unsafe extern "C" fn(
        *const c_char,
        c_int,
        *const c_char,
        *const c_char,
        *const Callbacks,
        c_int,
        c_int,
    ) -> Component,
    setup_experiment: unsafe extern "C" fn(Component, c_int, f64, f64, c_int, f64) -> Status,
    enter_initialization_mode: unsafe extern "C" fn(Component) -> Status,
    exit_initialization_mode: unsafe extern "C" fn(Component) -> Status,
    set_real: unsafe extern "C" fn(Component, *const ValueReference, usize, *const f64) -> Status,
    get_real: unsafe extern "C" fn(Component, *const ValueReference, usize, *mut f64) -> Status,
    terminate: unsafe extern "C" fn(Component) -> Status,
    free_instance: unsafe extern "C" fn(Component),
    /// Co-simulation's step; model exchange's functions.
    do_step: Option<unsafe extern "C" fn(Component, f64, f64, c_int) -> Status>,
    model_exchange: Option<ModelExchangeFunctions>,
}

/// A running instance (co-simulation, or model exchange for [`crate::model_exchange`]); freed
/// (after `fmi2Terminate`) when dropped. It stays on the thread that made it: FMI 2.0 does not
/// say an instance may move between threads.
pub struct Instance {
    component: Component,
    functions: Functions,
    model: String,
    log: Box<Log>,
    /// Must outlive the instance (FMI 2.0 §2.1.5).
    _callbacks: Box<Callbacks>,
    terminated: bool,
    // Last: the library is unloaded after everything that points into it.
    _library: libloading::Library,
}

impl Instance {
    /// Loads `fmu`'s co-simulation library and instantiates it (`fmi2Instantiate`, then
    /// `fmi2SetupExperiment` from t = 0), ready for parameters and initialisation.
    pub fn new(fmu: &Fmu, name: &str) -> Result<Instance, FmuError> {
        Instance::open(fmu, name, CO_SIMULATION)
    }

    /// The same for `fmu`'s model-exchange library.
    pub fn model_exchange(fmu: &Fmu, name: &str) -> Result<Instance, FmuError> {
        Instance::open(fmu, name, MODEL_EXCHANGE)
    }

    fn open(fmu: &Fmu, name: &str, kind: c_int) -> Result<Instance, FmuError> {
        let d = &fmu.description;
        let model = d.model_name.clone();
        let refuse = |message: String| FmuError::Binding {
            model: model.clone(),
            message,
        };
        let path = if kind == CO_SIMULATION {
            fmu.co_simulation_library()?
        } else {
            fmu.model_exchange_library()?
        };
        // SAFETY: loading the FMU's library runs its initialisers; an FMU is code the user
        // chose to run in the plant's place.
        let library = unsafe { libloading::Library::new(&path) }
            .map_err(|e| refuse(format!("cannot load {}: {e}", path.display())))?;
        let functions = resolve(&library, kind, &refuse)?;
        let log = Box::<Log>::default();
        let callbacks = Box::new(Callbacks {
            logger: hil_fmi2_logger,
            allocate_memory: allocate,
            free_memory: free,
            step_finished: None,
            component_environment: log.environment(),
        });
        let c = |s: &str| CString::new(s).map_err(|_| refuse(format!("`{s}` holds a NUL byte")));
        let resources = c(&resource_uri(&fmu.dir().join("resources")))?;
        let (instance_name, token) = (c(name)?, c(&d.token)?);
        // SAFETY: the arguments are NUL-terminated strings and callbacks that live as long as
        // the instance.
        let component = unsafe {
            (functions.instantiate)(
                instance_name.as_ptr(),
                kind,
                token.as_ptr(),
                resources.as_ptr(),
                &*callbacks,
                0,
                0,
            )
        };
        let mut instance = Instance {
            component,
            functions,
            model,
            log,
            _callbacks: callbacks,
            terminated: true,
            _library: library,
        };
        if component.is_null() {
            return Err(instance.failed("fmi2Instantiate", None));
        }
        instance.terminated = false;
        // SAFETY: a live component.
        let status =
            unsafe { (instance.functions.setup_experiment)(component, 0, 0.0, 0.0, 0, 0.0) };
        instance.check("fmi2SetupExperiment", status)?;
        Ok(instance)
    }

    fn check(&self, call: &'static str, status: Status) -> Result<(), FmuError> {
        self.check_at(call, status, f64::NAN)
    }

    fn check_at(&self, call: &'static str, status: Status, t: f64) -> Result<(), FmuError> {
        if status == OK || status == WARNING {
            Ok(())
        } else {
            Err(self.failed(call, Some((status, t))))
        }
    }

    fn me(&self) -> Result<&ModelExchangeFunctions, FmuError> {
        self.functions
            .model_exchange
            .as_ref()
            .ok_or_else(|| FmuError::Binding {
                model: self.model.clone(),
                message: "a model-exchange call on a co-simulation instance".into(),
            })
    }

    pub(crate) fn refuse(&self, message: String) -> FmuError {
        FmuError::Binding {
            model: self.model.clone(),
            message,
        }
    }

    fn failed(&self, call: &'static str, status: Option<(Status, f64)>) -> FmuError {
        self.log
            .failure(&self.model, call, status.map(|(s, t)| (status_name(s), t)))
    }
}

impl Calls for Instance {
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        CoSimulation::set_real(self, refs, values)
    }

    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError> {
        CoSimulation::get_real(self, refs, values)
    }

    /// `fmi2EnterInitializationMode` alone (model exchange's event iteration follows it).
    fn enter_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live component.
        let status = unsafe { (self.functions.enter_initialization_mode)(self.component) };
        self.check("fmi2EnterInitializationMode", status)
    }

    fn exit_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live component.
        let status = unsafe { (self.functions.exit_initialization_mode)(self.component) };
        self.check("fmi2ExitInitializationMode", status)
    }

    fn enter_event_mode(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.enter_event_mode;
        // SAFETY: a live component.
        let status = unsafe { f(self.component) };
        self.check_at("fmi2EnterEventMode", status, t)
    }

    fn update_discrete_states(&mut self, t: f64) -> Result<Update, FmuError> {
        let f = self.me()?.new_discrete_states;
        let mut info = EventInfo::default();
        // SAFETY: a live component and room for the event info.
        let status = unsafe { f(self.component, &mut info) };
        self.check_at("fmi2NewDiscreteStates", status, t)?;
        Ok(Update {
            needed: info.new_discrete_states_needed != 0,
            terminate: info.terminate_simulation != 0,
            next_time_event: (info.next_event_time_defined != 0).then_some(info.next_event_time),
        })
    }

    fn enter_continuous_time_mode(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.enter_continuous_time_mode;
        // SAFETY: a live component.
        let status = unsafe { f(self.component) };
        self.check_at("fmi2EnterContinuousTimeMode", status, t)
    }

    /// `fmi2CompletedIntegratorStep`: whether the model asks for event mode, or to terminate.
    fn completed_integrator_step(&mut self, t: f64) -> Result<(bool, bool), FmuError> {
        let f = self.me()?.completed_integrator_step;
        let (mut event, mut terminate) = (0, 0);
        // SAFETY: a live component and room for both flags.
        let status = unsafe { f(self.component, 1, &mut event, &mut terminate) };
        self.check_at("fmi2CompletedIntegratorStep", status, t)?;
        Ok((event != 0, terminate != 0))
    }

    fn set_time(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.set_time;
        // SAFETY: a live component.
        let status = unsafe { f(self.component, t) };
        self.check_at("fmi2SetTime", status, t)
    }

    fn set_continuous_states(&mut self, x: &[f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.set_continuous_states;
        // SAFETY: `x.len()` states.
        let status = unsafe { f(self.component, x.as_ptr(), x.len()) };
        self.check_at("fmi2SetContinuousStates", status, t)
    }

    fn get_continuous_states(&mut self, x: &mut [f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.get_continuous_states;
        // SAFETY: room for `x.len()` states.
        let status = unsafe { f(self.component, x.as_mut_ptr(), x.len()) };
        self.check_at("fmi2GetContinuousStates", status, t)
    }

    fn get_derivatives(&mut self, dx: &mut [f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.get_derivatives;
        // SAFETY: room for `dx.len()` derivatives.
        let status = unsafe { f(self.component, dx.as_mut_ptr(), dx.len()) };
        self.check_at("fmi2GetDerivatives", status, t)
    }

    fn get_event_indicators(&mut self, z: &mut [f64], t: f64) -> Result<(), FmuError> {
        if z.is_empty() {
            return Ok(());
        }
        let f = self.me()?.get_event_indicators;
        // SAFETY: room for `z.len()` indicators.
        let status = unsafe { f(self.component, z.as_mut_ptr(), z.len()) };
        self.check_at("fmi2GetEventIndicators", status, t)
    }

    fn refuse(&self, message: String) -> FmuError {
        Instance::refuse(self, message)
    }
}

impl CoSimulation for Instance {
    /// `fmi2SetReal` (parameters before initialisation, inputs before each step).
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        let n = refs.len().min(values.len());
        // SAFETY: `n` value references and values.
        let status =
            unsafe { (self.functions.set_real)(self.component, refs.as_ptr(), n, values.as_ptr()) };
        self.check("fmi2SetReal", status)
    }

    /// `fmi2GetReal` into `values`.
    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError> {
        let n = refs.len().min(values.len());
        // SAFETY: room for `n` values.
        let status = unsafe {
            (self.functions.get_real)(self.component, refs.as_ptr(), n, values.as_mut_ptr())
        };
        self.check("fmi2GetReal", status)
    }

    /// `fmi2EnterInitializationMode` and `fmi2ExitInitializationMode`.
    fn initialize(&mut self) -> Result<(), FmuError> {
        Calls::enter_initialization(self)?;
        Calls::exit_initialization(self)
    }

    /// One communication step `[t, t + h)`.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let Some(do_step) = self.functions.do_step else {
            return Err(self.refuse("fmi2DoStep on a model-exchange instance".into()));
        };
        // SAFETY: a live component.
        let status = unsafe { do_step(self.component, t, h, 1) };
        if status == OK || status == WARNING {
            return Ok(());
        }
        Err(self.failed("fmi2DoStep", Some((status, t))))
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.component.is_null() {
            return;
        }
        // SAFETY: a live component, terminated once and freed once.
        unsafe {
            if !self.terminated {
                (self.functions.terminate)(self.component);
            }
            (self.functions.free_instance)(self.component);
        }
    }
}

/// The library's functions by their standard names (a binary FMU exports them unprefixed).
fn resolve(
    library: &libloading::Library,
    kind: c_int,
    refuse: &impl Fn(String) -> FmuError,
) -> Result<Functions, FmuError> {
    macro_rules! get {
        ($name:literal) => {{
            // SAFETY: the symbol has the type FMI 2.0 gives the function of that name.
            let symbol = unsafe { library.get(concat!($name, "\0").as_bytes()) }
                .map_err(|e| refuse(format!("its library has no {}: {e}", $name)))?;
            *symbol
        }};
    }
    Ok(Functions {
        instantiate: get!("fmi2Instantiate"),
        setup_experiment: get!("fmi2SetupExperiment"),
        enter_initialization_mode: get!("fmi2EnterInitializationMode"),
        exit_initialization_mode: get!("fmi2ExitInitializationMode"),
        set_real: get!("fmi2SetReal"),
        get_real: get!("fmi2GetReal"),
        terminate: get!("fmi2Terminate"),
        free_instance: get!("fmi2FreeInstance"),
        do_step: if kind == CO_SIMULATION {
            Some(get!("fmi2DoStep"))
        } else {
            None
        },
        model_exchange: if kind == MODEL_EXCHANGE {
            Some(ModelExchangeFunctions {
                enter_event_mode: get!("fmi2EnterEventMode"),
                new_discrete_states: get!("fmi2NewDiscreteStates"),
                enter_continuous_time_mode: get!("fmi2EnterContinuousTimeMode"),
                completed_integrator_step: get!("fmi2CompletedIntegratorStep"),
                set_time: get!("fmi2SetTime"),
                set_continuous_states: get!("fmi2SetContinuousStates"),
                get_derivatives: get!("fmi2GetDerivatives"),
                get_event_indicators: get!("fmi2GetEventIndicators"),
                get_continuous_states: get!("fmi2GetContinuousStates"),
            })
        } else {
            None
        },
    })
}

/// `file:///…` of a directory, as `fmi2Instantiate` takes the FMU's resources.
fn resource_uri(dir: &Path) -> String {
    let mut uri = String::from("file://");
    for b in dir.to_string_lossy().bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' | b'~' => {
                uri.push(b as char)
            }
            _ => uri.push_str(&format!("%{b:02X}")),
        }
    }
    uri
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_resource_directory_is_a_file_uri() {
        assert_eq!(
            super::resource_uri(std::path::Path::new("/tmp/hil fmu/resources")),
            "file:///tmp/hil%20fmu/resources"
        );
    }
}
