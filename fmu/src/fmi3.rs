//! An FMI 3.0 co-simulation instance (FMI 3.0 §4): the FMU's library loaded, its functions
//! resolved by their standard names, and the calls a fixed-step loop makes — instantiate
//! (without event mode or early return), set parameters, initialise, then per step set the
//! inputs, `fmi3DoStep` and get the outputs. A call that does not return `fmi3OK` (or
//! `fmi3Warning`) is an error naming the call, the status and the model's last log message;
//! an FMU that asks to terminate or to handle an event, which a fixed-rate plant cannot, is
//! one too.

use std::ffi::{CString, c_char, c_int, c_void};

use crate::log::Log;
use crate::model_exchange::{Calls, Update};
use crate::{CoSimulation, Fmu, FmuError};

type Instance3 = *mut c_void;
type Status = c_int;
type ValueReference = u32;

const OK: Status = 0;
const WARNING: Status = 1;

fn status_name(status: Status) -> &'static str {
    match status {
        0 => "fmi3OK",
        1 => "fmi3Warning",
        2 => "fmi3Discard",
        3 => "fmi3Error",
        4 => "fmi3Fatal",
        _ => "an unknown status",
    }
}

/// `fmi3LogMessageCallback`: kept for what an error says.
unsafe extern "C" fn log_message(
    environment: *mut c_void,
    status: Status,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: the environment is the `Log` this module gave the instance; FMI strings are
    // NUL-terminated.
    unsafe { Log::record(environment, status_name(status), category, message) }
}

type LogCallback = unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char);

type InstantiateModelExchange = unsafe extern "C" fn(
    *const c_char,
    *const c_char,
    *const c_char,
    bool,
    bool,
    *mut c_void,
    Option<LogCallback>,
) -> Instance3;

/// The functions model exchange adds (FMI 3.0 §3).
struct ModelExchangeFunctions {
    instantiate: InstantiateModelExchange,
    enter_event_mode: unsafe extern "C" fn(Instance3) -> Status,
    update_discrete_states: unsafe extern "C" fn(
        Instance3,
        *mut bool,
        *mut bool,
        *mut bool,
        *mut bool,
        *mut bool,
        *mut f64,
    ) -> Status,
    enter_continuous_time_mode: unsafe extern "C" fn(Instance3) -> Status,
    completed_integrator_step:
        unsafe extern "C" fn(Instance3, bool, *mut bool, *mut bool) -> Status,
    set_time: unsafe extern "C" fn(Instance3, f64) -> Status,
    set_continuous_states: unsafe extern "C" fn(Instance3, *const f64, usize) -> Status,
    get_derivatives: unsafe extern "C" fn(Instance3, *mut f64, usize) -> Status,
    get_event_indicators: unsafe extern "C" fn(Instance3, *mut f64, usize) -> Status,
    get_continuous_states: unsafe extern "C" fn(Instance3, *mut f64, usize) -> Status,
}

/// The functions of an FMI 3.0 library that a loop calls.
struct Functions {
    instantiate: unsafe extern "C" fn(
        *const c_char,
        *const c_char,
        *const c_char,
        bool,
        bool,
        bool,
        bool,
        *const ValueReference,
        usize,
        *mut c_void,
        Option<LogCallback>,
        *const c_void,
    ) -> Instance3,
    enter_initialization_mode: unsafe extern "C" fn(Instance3, bool, f64, f64, bool, f64) -> Status,
    exit_initialization_mode: unsafe extern "C" fn(Instance3) -> Status,
    set_float64:
        unsafe extern "C" fn(Instance3, *const ValueReference, usize, *const f64, usize) -> Status,
    get_float64:
        unsafe extern "C" fn(Instance3, *const ValueReference, usize, *mut f64, usize) -> Status,
    do_step: unsafe extern "C" fn(
        Instance3,
        f64,
        f64,
        bool,
        *mut bool,
        *mut bool,
        *mut bool,
        *mut f64,
    ) -> Status,
    terminate: unsafe extern "C" fn(Instance3) -> Status,
    free_instance: unsafe extern "C" fn(Instance3),
    model_exchange: Option<ModelExchangeFunctions>,
}

/// A running FMI 3.0 instance (co-simulation, or model exchange for
/// [`crate::model_exchange`]); freed (after `fmi3Terminate`) when dropped.
pub struct Instance {
    instance: Instance3,
    functions: Functions,
    model: String,
    log: Box<Log>,
    initialised: bool,
    // Last: the library is unloaded after everything that points into it.
    _library: libloading::Library,
}

impl Instance {
    /// Loads `fmu`'s co-simulation library and instantiates it, ready for parameters.
    pub fn new(fmu: &Fmu, name: &str) -> Result<Instance, FmuError> {
        Instance::open(fmu, name, false)
    }

    /// The same for `fmu`'s model-exchange library.
    pub fn model_exchange(fmu: &Fmu, name: &str) -> Result<Instance, FmuError> {
        Instance::open(fmu, name, true)
    }

    fn open(fmu: &Fmu, name: &str, model_exchange: bool) -> Result<Instance, FmuError> {
        let d = &fmu.description;
        let model = d.model_name.clone();
        let refuse = |message: String| FmuError::Binding {
            model: model.clone(),
            message,
        };
        let path = if model_exchange {
            fmu.model_exchange_library()?
        } else {
            fmu.co_simulation_library()?
        };
        // SAFETY: loading the FMU's library runs its initialisers; an FMU is code the user
        // chose to run in the plant's place.
        let library = unsafe { libloading::Library::new(&path) }
            .map_err(|e| refuse(format!("cannot load {}: {e}", path.display())))?;
        let functions = resolve(&library, model_exchange, &refuse)?;
        let log = Box::<Log>::default();
        let c = |s: &str| CString::new(s).map_err(|_| refuse(format!("`{s}` holds a NUL byte")));
        // FMI 3.0 §2.3.1: an absolute path with a trailing separator.
        let resources = format!("{}/", fmu.dir().join("resources").display());
        let (instance_name, token, resources) = (c(name)?, c(&d.token)?, c(&resources)?);
        // SAFETY: NUL-terminated strings, and a log environment that lives as long as the
        // instance (it is freed before `log` is dropped).
        let instance = unsafe {
            match &functions.model_exchange {
                Some(me) => (me.instantiate)(
                    instance_name.as_ptr(),
                    token.as_ptr(),
                    resources.as_ptr(),
                    false,
                    false,
                    log.environment(),
                    Some(log_message),
                ),
                None => (functions.instantiate)(
                    instance_name.as_ptr(),
                    token.as_ptr(),
                    resources.as_ptr(),
                    false,
                    false,
                    false,
                    false,
                    std::ptr::null(),
                    0,
                    log.environment(),
                    Some(log_message),
                    std::ptr::null(),
                ),
            }
        };
        let instance = Instance {
            instance,
            functions,
            model,
            log,
            initialised: false,
            _library: library,
        };
        if instance.instance.is_null() {
            return Err(instance.failed(
                if model_exchange {
                    "fmi3InstantiateModelExchange"
                } else {
                    "fmi3InstantiateCoSimulation"
                },
                None,
            ));
        }
        Ok(instance)
    }

    fn check(&self, call: &'static str, status: Status, t: f64) -> Result<(), FmuError> {
        if status == OK || status == WARNING {
            Ok(())
        } else {
            Err(self.failed(call, Some((status, t))))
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

    fn enter_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let status = unsafe {
            (self.functions.enter_initialization_mode)(self.instance, false, 0.0, 0.0, false, 0.0)
        };
        self.check("fmi3EnterInitializationMode", status, f64::NAN)?;
        self.initialised = true;
        Ok(())
    }

    fn exit_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let status = unsafe { (self.functions.exit_initialization_mode)(self.instance) };
        self.check("fmi3ExitInitializationMode", status, f64::NAN)
    }

    fn enter_event_mode(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.enter_event_mode;
        // SAFETY: a live instance.
        let status = unsafe { f(self.instance) };
        self.check("fmi3EnterEventMode", status, t)
    }

    fn update_discrete_states(&mut self, t: f64) -> Result<Update, FmuError> {
        let f = self.me()?.update_discrete_states;
        let (mut needed, mut terminate, mut nominals, mut values, mut defined) =
            (false, false, false, false, false);
        let mut next = 0.0;
        // SAFETY: a live instance and one value at each output.
        let status = unsafe {
            f(
                self.instance,
                &mut needed,
                &mut terminate,
                &mut nominals,
                &mut values,
                &mut defined,
                &mut next,
            )
        };
        self.check("fmi3UpdateDiscreteStates", status, t)?;
        Ok(Update {
            needed,
            terminate,
            next_time_event: defined.then_some(next),
        })
    }

    fn enter_continuous_time_mode(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.enter_continuous_time_mode;
        // SAFETY: a live instance.
        let status = unsafe { f(self.instance) };
        self.check("fmi3EnterContinuousTimeMode", status, t)
    }

    fn completed_integrator_step(&mut self, t: f64) -> Result<(bool, bool), FmuError> {
        let f = self.me()?.completed_integrator_step;
        let (mut event, mut terminate) = (false, false);
        // SAFETY: a live instance and room for both flags.
        let status = unsafe { f(self.instance, true, &mut event, &mut terminate) };
        self.check("fmi3CompletedIntegratorStep", status, t)?;
        Ok((event, terminate))
    }

    fn set_time(&mut self, t: f64) -> Result<(), FmuError> {
        let f = self.me()?.set_time;
        // SAFETY: a live instance.
        let status = unsafe { f(self.instance, t) };
        self.check("fmi3SetTime", status, t)
    }

    fn set_continuous_states(&mut self, x: &[f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.set_continuous_states;
        // SAFETY: `x.len()` states.
        let status = unsafe { f(self.instance, x.as_ptr(), x.len()) };
        self.check("fmi3SetContinuousStates", status, t)
    }

    fn get_continuous_states(&mut self, x: &mut [f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.get_continuous_states;
        // SAFETY: room for `x.len()` states.
        let status = unsafe { f(self.instance, x.as_mut_ptr(), x.len()) };
        self.check("fmi3GetContinuousStates", status, t)
    }

    fn get_derivatives(&mut self, dx: &mut [f64], t: f64) -> Result<(), FmuError> {
        let f = self.me()?.get_derivatives;
        // SAFETY: room for `dx.len()` derivatives.
        let status = unsafe { f(self.instance, dx.as_mut_ptr(), dx.len()) };
        self.check("fmi3GetContinuousStateDerivatives", status, t)
    }

    fn get_event_indicators(&mut self, z: &mut [f64], t: f64) -> Result<(), FmuError> {
        if z.is_empty() {
            return Ok(());
        }
        let f = self.me()?.get_event_indicators;
        // SAFETY: room for `z.len()` indicators.
        let status = unsafe { f(self.instance, z.as_mut_ptr(), z.len()) };
        self.check("fmi3GetEventIndicators", status, t)
    }

    fn refuse(&self, message: String) -> FmuError {
        FmuError::Binding {
            model: self.model.clone(),
            message,
        }
    }
}

impl Instance {
    fn me(&self) -> Result<&ModelExchangeFunctions, FmuError> {
        self.functions
            .model_exchange
            .as_ref()
            .ok_or_else(|| FmuError::Binding {
                model: self.model.clone(),
                message: "a model-exchange call on a co-simulation instance".into(),
            })
    }
}

impl CoSimulation for Instance {
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        let n = refs.len().min(values.len());
        // SAFETY: `n` value references and values.
        let status = unsafe {
            (self.functions.set_float64)(self.instance, refs.as_ptr(), n, values.as_ptr(), n)
        };
        self.check("fmi3SetFloat64", status, f64::NAN)
    }

    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError> {
        let n = refs.len().min(values.len());
        // SAFETY: room for `n` values.
        let status = unsafe {
            (self.functions.get_float64)(self.instance, refs.as_ptr(), n, values.as_mut_ptr(), n)
        };
        self.check("fmi3GetFloat64", status, f64::NAN)
    }

    fn initialize(&mut self) -> Result<(), FmuError> {
        Calls::enter_initialization(self)?;
        Calls::exit_initialization(self)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let (mut event, mut terminate, mut early) = (false, false, false);
        let mut last = f64::NAN;
        // SAFETY: a live instance and one value at each output.
        let status = unsafe {
            (self.functions.do_step)(
                self.instance,
                t,
                h,
                true,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last,
            )
        };
        self.check("fmi3DoStep", status, t)?;
        let refuse = |message: String| FmuError::Binding {
            model: self.model.clone(),
            message,
        };
        if terminate {
            return Err(refuse(format!(
                "fmi3DoStep at t = {t} s asked to terminate the simulation"
            )));
        }
        if early || event {
            return Err(refuse(format!(
                "fmi3DoStep at t = {t} s returned early or asked for event handling, which it was instantiated without"
            )));
        }
        Ok(())
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.instance.is_null() {
            return;
        }
        // SAFETY: a live instance, terminated once and freed once.
        unsafe {
            if self.initialised {
                (self.functions.terminate)(self.instance);
            }
            (self.functions.free_instance)(self.instance);
        }
    }
}

/// The library's functions by their standard names (a binary FMU exports them unprefixed).
fn resolve(
    library: &libloading::Library,
    model_exchange: bool,
    refuse: &impl Fn(String) -> FmuError,
) -> Result<Functions, FmuError> {
    macro_rules! get {
        ($name:literal) => {{
            // SAFETY: the symbol has the type FMI 3.0 gives the function of that name.
            let symbol = unsafe { library.get(concat!($name, "\0").as_bytes()) }
                .map_err(|e| refuse(format!("its library has no {}: {e}", $name)))?;
            *symbol
        }};
    }
    Ok(Functions {
        instantiate: get!("fmi3InstantiateCoSimulation"),
        enter_initialization_mode: get!("fmi3EnterInitializationMode"),
        exit_initialization_mode: get!("fmi3ExitInitializationMode"),
        set_float64: get!("fmi3SetFloat64"),
        get_float64: get!("fmi3GetFloat64"),
        do_step: get!("fmi3DoStep"),
        terminate: get!("fmi3Terminate"),
        free_instance: get!("fmi3FreeInstance"),
        model_exchange: if model_exchange {
            Some(ModelExchangeFunctions {
                instantiate: get!("fmi3InstantiateModelExchange"),
                enter_event_mode: get!("fmi3EnterEventMode"),
                update_discrete_states: get!("fmi3UpdateDiscreteStates"),
                enter_continuous_time_mode: get!("fmi3EnterContinuousTimeMode"),
                completed_integrator_step: get!("fmi3CompletedIntegratorStep"),
                set_time: get!("fmi3SetTime"),
                set_continuous_states: get!("fmi3SetContinuousStates"),
                get_derivatives: get!("fmi3GetContinuousStateDerivatives"),
                get_event_indicators: get!("fmi3GetEventIndicators"),
                get_continuous_states: get!("fmi3GetContinuousStates"),
            })
        } else {
            None
        },
    })
}
