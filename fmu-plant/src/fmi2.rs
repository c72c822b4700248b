//! FMI 2.0 co-simulation (FMI 2.0.4 §2 and §4): every function of `fmi2Functions.h` that a
//! co-simulation FMU exports, as importers resolve them all when they load the library. What
//! this FMU does not offer (FMU state, directional derivatives, input derivatives, cancelling
//! a step — its description says so) returns `fmi2Error` with a log line naming the call.

use std::ffi::{CString, c_char, c_int, c_uint, c_void};

use crate::ffi::{clean, slice, slice_mut, text, with};
use crate::{Logger, Model, Status};

type Component = *mut c_void;
type Fmi2Status = c_int;
type ValueReference = c_uint;
type Fmi2Boolean = c_int;

const CO_SIMULATION: c_int = 1;
/// `fmi2StatusKind::fmi2LastSuccessfulTime`.
const LAST_SUCCESSFUL_TIME: c_int = 2;

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Callbacks {
    logger: Option<
        unsafe extern "C" fn(
            *mut c_void,
            *const c_char,
            Fmi2Status,
            *const c_char,
            *const c_char,
            ...
        ),
    >,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    component_environment: *mut c_void,
}

/// The importer's logger, with the instance's name it is called with.
struct Fmi2Logger {
    callbacks: Callbacks,
    instance: CString,
}

impl Logger for Fmi2Logger {
    fn log(&self, status: Status, category: &str, message: &str) {
        let Some(logger) = self.callbacks.logger else {
            return;
        };
        let (category, message) = (clean(category), clean(message));
        // SAFETY: the importer's logger, called as FMI 2.0 defines it: a printf-like format
        // ("%s", so that a `%` in the message is printed, not read) and its one argument.
        unsafe {
            logger(
                self.callbacks.component_environment,
                self.instance.as_ptr(),
                status as Fmi2Status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            );
        }
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// As FMI 2.0 defines the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const Callbacks,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Component {
    let Ok(component) = std::panic::catch_unwind(|| {
        // SAFETY: the importer's callbacks, copied (FMI 2.0 does not say they outlive the call).
        let Some(callbacks) = (unsafe { functions.as_ref() }).copied() else {
            return std::ptr::null_mut();
        };
        let logger = Box::new(Fmi2Logger {
            callbacks,
            instance: CString::new(text(instance_name)).unwrap_or_default(),
        });
        if fmu_type != CO_SIMULATION {
            logger.log(
                Status::Error,
                "logStatusError",
                "this FMU is co-simulation only: model exchange is not offered",
            );
            return std::ptr::null_mut();
        }
        let resources = crate::resource_dir(&text(resource_location));
        match Model::new(&resources, &text(guid), logger, logging_on != 0) {
            Ok(model) => Box::into_raw(Box::new(model)).cast(),
            Err((logger, fault)) => {
                logger.log(Status::Error, "logStatusError", &fault);
                std::ptr::null_mut()
            }
        }
    }) else {
        return std::ptr::null_mut();
    };
    component
}

/// # Safety
/// `c` from `fmi2Instantiate`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    if !c.is_null() {
        // SAFETY: the box `fmi2Instantiate` made.
        drop(unsafe { Box::from_raw(c.cast::<Model>()) });
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetDebugLogging(
    c: Component,
    logging_on: Fmi2Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    with(c, |m| {
        m.set_logging(logging_on != 0);
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: Fmi2Boolean,
    _stop_time: f64,
) -> Fmi2Status {
    with(c, |m| m.set_start_time(start_time))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2EnterInitializationMode(c: Component) -> Fmi2Status {
    with(c, Model::enter_initialization)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2ExitInitializationMode(c: Component) -> Fmi2Status {
    with(c, Model::exit_initialization)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2Terminate(c: Component) -> Fmi2Status {
    with(c, Model::terminate)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2Reset(c: Component) -> Fmi2Status {
    with(c, Model::reset)
}

/// # Safety
/// `n` value references and room for `n` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: Component,
    vr: *const ValueReference,
    n: usize,
    values: *mut f64,
) -> Fmi2Status {
    // SAFETY: see above.
    with(c, |m| {
        m.get_real(unsafe { slice(vr, n) }, unsafe { slice_mut(values, n) })
    })
}

/// # Safety
/// `n` value references and `n` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: Component,
    vr: *const ValueReference,
    n: usize,
    values: *const f64,
) -> Fmi2Status {
    // SAFETY: see above.
    with(c, |m| {
        m.set_real(unsafe { slice(vr, n) }, unsafe { slice(values, n) })
    })
}

/// # Safety
/// `n` value references and room for `n` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Component,
    vr: *const ValueReference,
    n: usize,
    values: *mut c_int,
) -> Fmi2Status {
    with(c, |m| {
        let mut wide = vec![0i64; n];
        // SAFETY: see above.
        let status = m.get_integer(unsafe { slice(vr, n) }, &mut wide);
        // SAFETY: see above.
        for (out, v) in unsafe { slice_mut(values, n) }.iter_mut().zip(&wide) {
            *out = (*v).clamp(i64::from(c_int::MIN), i64::from(c_int::MAX)) as c_int;
        }
        status
    })
}

/// # Safety
/// `n` value references and `n` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Component,
    vr: *const ValueReference,
    n: usize,
    values: *const c_int,
) -> Fmi2Status {
    with(c, |m| {
        // SAFETY: see above.
        let wide: Vec<i64> = unsafe { slice(values, n) }
            .iter()
            .map(|v| i64::from(*v))
            .collect();
        // SAFETY: see above.
        m.set_integer(unsafe { slice(vr, n) }, &wide)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBoolean(
    c: Component,
    _vr: *const ValueReference,
    n: usize,
    _values: *mut Fmi2Boolean,
) -> Fmi2Status {
    with(c, |m| m.none_of("fmi2GetBoolean", n))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetBoolean(
    c: Component,
    _vr: *const ValueReference,
    n: usize,
    _values: *const Fmi2Boolean,
) -> Fmi2Status {
    with(c, |m| m.none_of("fmi2SetBoolean", n))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetString(
    c: Component,
    _vr: *const ValueReference,
    n: usize,
    _values: *mut *const c_char,
) -> Fmi2Status {
    with(c, |m| m.none_of("fmi2GetString", n))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetString(
    c: Component,
    _vr: *const ValueReference,
    n: usize,
    _values: *const *const c_char,
) -> Fmi2Status {
    with(c, |m| m.none_of("fmi2SetString", n))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2DoStep(
    c: Component,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: Fmi2Boolean,
) -> Fmi2Status {
    with(c, |m| {
        m.do_step(current_communication_point, communication_step_size)
    })
}

/// # Safety
/// Room for one value at `value`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Component,
    kind: c_int,
    value: *mut f64,
) -> Fmi2Status {
    with(c, |m| {
        if kind != LAST_SUCCESSFUL_TIME || value.is_null() {
            return Status::Discard;
        }
        // SAFETY: see above.
        unsafe { *value = m.time() };
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStatus(_c: Component, _kind: c_int, _value: *mut c_int) -> Fmi2Status {
    // No asynchronous step: nothing to report (FMI 2.0 §4.2.3 allows fmi2Discard).
    Status::Discard as Fmi2Status
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetIntegerStatus(
    _c: Component,
    _kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    Status::Discard as Fmi2Status
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBooleanStatus(
    _c: Component,
    _kind: c_int,
    _value: *mut Fmi2Boolean,
) -> Fmi2Status {
    Status::Discard as Fmi2Status
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStringStatus(
    _c: Component,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Fmi2Status {
    Status::Discard as Fmi2Status
}

/// Functions this FMU does not offer, each with its full signature (an importer calls them
/// with their arguments): an error naming the call.
macro_rules! not_offered {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[unsafe(no_mangle)]
        pub extern "C" fn $name(c: Component, $($arg: $ty),*) -> Fmi2Status {
            $(let _ = $arg;)*
            with(c, |m| m.unsupported(stringify!($name)))
        }
    )*};
}

not_offered! {
    fmi2GetFMUstate(state: *mut *mut c_void);
    fmi2SetFMUstate(state: *mut c_void);
    fmi2FreeFMUstate(state: *mut *mut c_void);
    fmi2SerializedFMUstateSize(state: *mut c_void, size: *mut usize);
    fmi2SerializeFMUstate(state: *mut c_void, bytes: *mut c_char, size: usize);
    fmi2DeSerializeFMUstate(bytes: *const c_char, size: usize, state: *mut *mut c_void);
    fmi2GetDirectionalDerivative(unknowns: *const ValueReference, n_unknowns: usize, knowns: *const ValueReference, n_knowns: usize, seed: *const f64, sensitivity: *mut f64);
    fmi2SetRealInputDerivatives(vr: *const ValueReference, n: usize, order: *const c_int, values: *const f64);
    fmi2GetRealOutputDerivatives(vr: *const ValueReference, n: usize, order: *const c_int, values: *mut f64);
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2CancelStep(c: Component) -> Fmi2Status {
    with(c, |m| m.unsupported("fmi2CancelStep"))
}
