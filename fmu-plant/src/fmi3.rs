//! FMI 3.0 co-simulation (FMI 3.0.2 §2 and §4): every function of `fmi3Functions.h`, as
//! importers resolve them all when they load the library. The rig's numbers are `Float64` and
//! `Int64`; a call on another type naming no variable succeeds, one naming a variable fails.
//! Model exchange, scheduled execution, event mode, clocks, FMU state and derivatives are not
//! offered (the description says so): each returns `fmi3Error` with a log line naming it.

use std::ffi::{c_char, c_int, c_void};

use crate::ffi::{clean, slice, slice_mut, text, with};
use crate::{Logger, Model, Status};

type Instance = *mut c_void;
type Fmi3Status = c_int;
type ValueReference = u32;

type LogMessage =
    Option<unsafe extern "C" fn(*mut c_void, Fmi3Status, *const c_char, *const c_char)>;

struct Fmi3Logger {
    environment: *mut c_void,
    log: LogMessage,
}

impl Logger for Fmi3Logger {
    fn log(&self, status: Status, category: &str, message: &str) {
        let Some(log) = self.log else {
            return;
        };
        let (category, message) = (clean(category), clean(message));
        // SAFETY: the importer's callback with the environment it gave.
        unsafe {
            log(
                self.environment,
                status as Fmi3Status,
                category.as_ptr(),
                message.as_ptr(),
            )
        };
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetDebugLogging(
    instance: Instance,
    logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi3Status {
    with(instance, |m| {
        m.set_logging(logging_on);
        Status::Ok
    })
}

#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const ValueReference,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: LogMessage,
    _intermediate_update: *const c_void,
) -> Instance {
    let _ = instance_name;
    std::panic::catch_unwind(|| {
        let logger = Box::new(Fmi3Logger {
            environment: instance_environment,
            log: log_message,
        });
        if event_mode_used {
            logger.log(
                Status::Error,
                "logStatusError",
                "this FMU has no events: instantiate it with eventModeUsed = false",
            );
            return std::ptr::null_mut();
        }
        let resources = crate::resource_dir(&text(resource_path));
        match Model::new(&resources, &text(instantiation_token), logger, logging_on) {
            Ok(model) => Box::into_raw(Box::new(model)).cast(),
            Err((logger, fault)) => {
                logger.log(Status::Error, "logStatusError", &fault);
                std::ptr::null_mut()
            }
        }
    })
    .unwrap_or(std::ptr::null_mut())
}

/// Instantiating this FMU as what it is not: null, and a log line saying why.
fn not_this_interface(environment: *mut c_void, log: LogMessage, what: &str) -> Instance {
    let logger = Fmi3Logger { environment, log };
    logger.log(
        Status::Error,
        "logStatusError",
        &format!("this FMU is co-simulation only: {what} is not offered"),
    );
    std::ptr::null_mut()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogMessage,
) -> Instance {
    not_this_interface(instance_environment, log_message, "model exchange")
}

#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: LogMessage,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> Instance {
    not_this_interface(instance_environment, log_message, "scheduled execution")
}

/// # Safety
/// `instance` from `fmi3InstantiateCoSimulation`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(instance: Instance) {
    if !instance.is_null() {
        // SAFETY: the box `fmi3InstantiateCoSimulation` made.
        drop(unsafe { Box::from_raw(instance.cast::<Model>()) });
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Fmi3Status {
    with(instance, |m| match m.set_start_time(start_time) {
        Status::Ok => m.enter_initialization(),
        failed => failed,
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3ExitInitializationMode(instance: Instance) -> Fmi3Status {
    with(instance, Model::exit_initialization)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterStepMode(instance: Instance) -> Fmi3Status {
    // Without event mode the instance is in step mode once initialised (FMI 3.0 §4.2).
    with(instance, |_| Status::Ok)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3Terminate(instance: Instance) -> Fmi3Status {
    with(instance, Model::terminate)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3Reset(instance: Instance) -> Fmi3Status {
    with(instance, Model::reset)
}

/// # Safety
/// `nvr` value references; room for `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: Instance,
    vr: *const ValueReference,
    nvr: usize,
    values: *mut f64,
    n_values: usize,
) -> Fmi3Status {
    // SAFETY: see above.
    with(instance, |m| {
        m.get_real(unsafe { slice(vr, nvr) }, unsafe {
            slice_mut(values, n_values)
        })
    })
}

/// # Safety
/// `nvr` value references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: Instance,
    vr: *const ValueReference,
    nvr: usize,
    values: *const f64,
    n_values: usize,
) -> Fmi3Status {
    // SAFETY: see above.
    with(instance, |m| {
        m.set_real(unsafe { slice(vr, nvr) }, unsafe {
            slice(values, n_values)
        })
    })
}

/// # Safety
/// `nvr` value references; room for `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt64(
    instance: Instance,
    vr: *const ValueReference,
    nvr: usize,
    values: *mut i64,
    n_values: usize,
) -> Fmi3Status {
    // SAFETY: see above.
    with(instance, |m| {
        m.get_integer(unsafe { slice(vr, nvr) }, unsafe {
            slice_mut(values, n_values)
        })
    })
}

/// # Safety
/// `nvr` value references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt64(
    instance: Instance,
    vr: *const ValueReference,
    nvr: usize,
    values: *const i64,
    n_values: usize,
) -> Fmi3Status {
    // SAFETY: see above.
    with(instance, |m| {
        m.set_integer(unsafe { slice(vr, nvr) }, unsafe {
            slice(values, n_values)
        })
    })
}

/// The typed getters and setters of types this FMU has no variable of.
macro_rules! none_of_type {
    ($($get:ident, $set:ident: $ty:ty;)*) => {$(
        #[unsafe(no_mangle)]
        pub extern "C" fn $get(
            instance: Instance,
            _vr: *const ValueReference,
            nvr: usize,
            _values: *mut $ty,
            _n_values: usize,
        ) -> Fmi3Status {
            with(instance, |m| m.none_of(stringify!($get), nvr))
        }

        #[unsafe(no_mangle)]
        pub extern "C" fn $set(
            instance: Instance,
            _vr: *const ValueReference,
            nvr: usize,
            _values: *const $ty,
            _n_values: usize,
        ) -> Fmi3Status {
            with(instance, |m| m.none_of(stringify!($set), nvr))
        }
    )*};
}

none_of_type! {
    fmi3GetFloat32, fmi3SetFloat32: f32;
    fmi3GetInt8, fmi3SetInt8: i8;
    fmi3GetUInt8, fmi3SetUInt8: u8;
    fmi3GetInt16, fmi3SetInt16: i16;
    fmi3GetUInt16, fmi3SetUInt16: u16;
    fmi3GetInt32, fmi3SetInt32: i32;
    fmi3GetUInt32, fmi3SetUInt32: u32;
    fmi3GetUInt64, fmi3SetUInt64: u64;
    fmi3GetBoolean, fmi3SetBoolean: bool;
    fmi3GetString, fmi3SetString: *const c_char;
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetBinary(
    instance: Instance,
    _vr: *const ValueReference,
    nvr: usize,
    _value_sizes: *mut usize,
    _values: *mut *const u8,
    _n_values: usize,
) -> Fmi3Status {
    with(instance, |m| m.none_of("fmi3GetBinary", nvr))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetBinary(
    instance: Instance,
    _vr: *const ValueReference,
    nvr: usize,
    _value_sizes: *const usize,
    _values: *const *const u8,
    _n_values: usize,
) -> Fmi3Status {
    with(instance, |m| m.none_of("fmi3SetBinary", nvr))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetClock(
    instance: Instance,
    _vr: *const ValueReference,
    nvr: usize,
    _values: *mut bool,
) -> Fmi3Status {
    with(instance, |m| m.none_of("fmi3GetClock", nvr))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetClock(
    instance: Instance,
    _vr: *const ValueReference,
    nvr: usize,
    _values: *const bool,
) -> Fmi3Status {
    with(instance, |m| m.none_of("fmi3SetClock", nvr))
}

/// # Safety
/// As FMI 3.0 defines the call: the outputs point to one value each.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn fmi3DoStep(
    instance: Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Fmi3Status {
    with(instance, |m| {
        let status = m.do_step(current_communication_point, communication_step_size);
        // SAFETY: see above; each may be null from a careless importer.
        unsafe {
            for flag in [event_handling_needed, terminate_simulation, early_return] {
                if let Some(flag) = flag.as_mut() {
                    *flag = false;
                }
            }
            if let Some(time) = last_successful_time.as_mut() {
                *time = m.time();
            }
        }
        status
    })
}

/// Functions this FMU does not offer, each with its full signature: an error naming the call.
macro_rules! not_offered {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[unsafe(no_mangle)]
        #[allow(clippy::too_many_arguments)]
        pub extern "C" fn $name(instance: Instance, $($arg: $ty),*) -> Fmi3Status {
            $(let _ = $arg;)*
            with(instance, |m| m.unsupported(stringify!($name)))
        }
    )*};
}

not_offered! {
    fmi3EnterEventMode();
    fmi3GetNumberOfVariableDependencies(vr: ValueReference, n: *mut usize);
    fmi3GetVariableDependencies(dependent: ValueReference, element_indices_of_dependent: *mut usize, independents: *mut ValueReference, element_indices_of_independents: *mut usize, dependency_kinds: *mut c_int, n_dependencies: usize);
    fmi3GetFMUState(state: *mut *mut c_void);
    fmi3SetFMUState(state: *mut c_void);
    fmi3FreeFMUState(state: *mut *mut c_void);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(unknowns: *const ValueReference, n_unknowns: usize, knowns: *const ValueReference, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3GetAdjointDerivative(unknowns: *const ValueReference, n_unknowns: usize, knowns: *const ValueReference, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3GetIntervalDecimal(vr: *const ValueReference, nvr: usize, intervals: *mut f64, qualifiers: *mut c_int);
    fmi3GetIntervalFraction(vr: *const ValueReference, nvr: usize, counters: *mut u64, resolutions: *mut u64, qualifiers: *mut c_int);
    fmi3GetShiftDecimal(vr: *const ValueReference, nvr: usize, shifts: *mut f64);
    fmi3GetShiftFraction(vr: *const ValueReference, nvr: usize, counters: *mut u64, resolutions: *mut u64);
    fmi3SetIntervalDecimal(vr: *const ValueReference, nvr: usize, intervals: *const f64);
    fmi3SetIntervalFraction(vr: *const ValueReference, nvr: usize, counters: *const u64, resolutions: *const u64);
    fmi3SetShiftDecimal(vr: *const ValueReference, nvr: usize, shifts: *const f64);
    fmi3SetShiftFraction(vr: *const ValueReference, nvr: usize, counters: *const u64, resolutions: *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(discrete_states_need_update: *mut bool, terminate_simulation: *mut bool, nominals_changed: *mut bool, values_changed: *mut bool, next_event_time_defined: *mut bool, next_event_time: *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_set_fmu_state_prior: bool, enter_event_mode: *mut bool, terminate_simulation: *mut bool);
    fmi3SetTime(time: f64);
    fmi3SetContinuousStates(states: *const f64, n: usize);
    fmi3GetContinuousStateDerivatives(derivatives: *mut f64, n: usize);
    fmi3GetEventIndicators(indicators: *mut f64, n: usize);
    fmi3GetContinuousStates(states: *mut f64, n: usize);
    fmi3GetNominalsOfContinuousStates(nominals: *mut f64, n: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3GetOutputDerivatives(vr: *const ValueReference, nvr: usize, orders: *const i32, values: *mut f64, n_values: usize);
    fmi3ActivateModelPartition(clock_reference: ValueReference, activation_time: f64);
}
