//! The C ABI of the node library (`libhil_node.so`, `libhil_node.a`, header
//! `include/hil_node.h`, generated from this file by cbindgen: `node/c/header.sh`): a program
//! of the user's in C opens the loop `hil up` started it in — in the controller's place
//! (`hil_node_open_env`), the reference generator's (`hil_reference_open_env`) or the plant's
//! (`hil_plant_open_env`) — reads its signals by name, and answers every tick.
//!
//! Every call returns a [`HilStatus`]: `HIL_STATUS_OK`, `HIL_STATUS_END` when the loop has
//! ended, or a negative error whose words [`hil_last_error`] gives (per thread, until the next
//! failing call). Nothing here panics on what C passes it: a null pointer or a string that is
//! not UTF-8 is `HIL_STATUS_ERROR_ARGUMENT`.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_void};
use std::path::Path;

use hil_node::{
    ControllerNode, LoopInfo, ModelError, NodeError, PlantModel, PlantNode, ReferenceNode,
    ReferenceTick, Signal, Tick,
};

/// What a call returned.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HilStatus {
    Ok = 0,
    /// The loop has ended: no tick comes any more (not an error).
    End = 1,
    /// The process was not started by `hil up` (`HIL_LOOP_CONFIG` is not set).
    ErrorNotInLoop = -1,
    /// The loop's file or plan is wrong.
    ErrorPlan = -2,
    /// The loop broke: a peer died or fell silent, a sample broke the contract, a stop.
    ErrorLoop = -3,
    /// A command (or reference) with another number of signals than the loop's.
    ErrorCommandLength = -4,
    /// The process's report could not be written.
    ErrorReport = -5,
    /// A null pointer, a string that is not UTF-8, an index out of range.
    ErrorArgument = -6,
}

/// A stream of the loop, for its signals' names.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HilStream {
    Sensor = 0,
    Reference = 1,
    Command = 2,
}

/// Sensor k and reference k. The pointers are the node's, valid until the next
/// `hil_node_next` or `hil_node_close`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HilTick {
    /// The tick the command must name.
    pub k: u64,
    /// Loop time of tick k: k·dt [s].
    pub time_s: f64,
    pub sensor: *const f64,
    pub sensor_len: usize,
    pub reference: *const f64,
    pub reference_len: usize,
}

/// Reference k's tick, offered to the reference generator. The pointer is the node's,
/// valid until the next `hil_reference_next` or `hil_node_close`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HilReferenceTick {
    /// The tick the reference must name.
    pub k: u64,
    /// Loop time of tick k: k·dt [s].
    pub time_s: f64,
    /// The latest sensor sample seen, and its tick.
    pub sensor_tick: u64,
    pub sensor: *const f64,
    pub sensor_len: usize,
}

/// A plant model of the user's: the loop calls `measure` for sensor k, then `advance` with
/// command k (the rig's inputs) and reference k over [t_k, t_k+1). A callback returning
/// anything but 0 ends the loop, naming the call, the tick and the code.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HilPlantModel {
    /// Passed back to every callback.
    pub user: *mut c_void,
    pub measure: Option<
        unsafe extern "C" fn(user: *mut c_void, tick: u64, sensor: *mut f64, len: usize) -> i32,
    >,
    pub advance: Option<
        unsafe extern "C" fn(
            user: *mut c_void,
            tick: u64,
            command: *const f64,
            command_len: usize,
            reference: *const f64,
            reference_len: usize,
        ) -> i32,
    >,
}

/// Which place of the loop a node stands in. Boxed in its handle once, so the sizes of the
/// places do not matter.
#[allow(clippy::large_enum_variant)]
enum Place {
    Controller(ControllerNode, Option<Tick>),
    Reference(ReferenceNode, Option<ReferenceTick>),
    /// `None` once it has run.
    Plant(Option<PlantNode>),
}

impl Place {
    fn info(&self) -> Option<&LoopInfo> {
        match self {
            Place::Controller(node, _) => Some(node.info()),
            Place::Reference(node, _) => Some(node.info()),
            Place::Plant(node) => node.as_ref().map(PlantNode::info),
        }
    }

    fn parameter(&self, index: usize) -> Option<f64> {
        match self {
            Place::Controller(node, _) => node.parameter(index),
            Place::Reference(node, _) => node.parameter(index),
            Place::Plant(_) => None,
        }
    }
}

/// A process in a place of a loop (opaque).
pub struct HilNode {
    place: Place,
    /// The signals' names and units as C strings, per stream.
    names: [Vec<CString>; 3],
    units: [Vec<CString>; 3],
    loop_name: CString,
    dt_s: f64,
    rate_hz: f64,
    ticks: u64,
    realtime: bool,
    rig_parameters: Vec<(String, f64)>,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn fail(status: HilStatus, message: String) -> HilStatus {
    let message = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|last| *last.borrow_mut() = message);
    status
}

fn node_error(e: NodeError) -> HilStatus {
    let status = match &e {
        NodeError::NotInALoop | NodeError::Environment { .. } => HilStatus::ErrorNotInLoop,
        NodeError::Plan(_) => HilStatus::ErrorPlan,
        NodeError::Length { .. } => HilStatus::ErrorCommandLength,
        NodeError::Report { .. } => HilStatus::ErrorReport,
        NodeError::Ipc(_) | NodeError::Signals(_) | NodeError::Loop(_) => HilStatus::ErrorLoop,
    };
    fail(status, e.to_string())
}

fn c_strings(signals: &[Signal], of: impl Fn(&Signal) -> &str) -> Vec<CString> {
    signals
        .iter()
        .map(|s| CString::new(of(s)).unwrap_or_default())
        .collect()
}

fn wrap(place: Place, out: *mut *mut HilNode) -> HilStatus {
    let Some(info) = place.info() else {
        return fail(HilStatus::ErrorArgument, "a node that has run".into());
    };
    let streams = [&info.sensor, &info.reference, &info.command];
    let handle = HilNode {
        names: streams.map(|s| c_strings(s, |s| &s.name)),
        units: streams.map(|s| c_strings(s, |s| &s.unit)),
        loop_name: CString::new(info.name.as_str()).unwrap_or_default(),
        dt_s: info.dt_s,
        rate_hz: info.rate_hz,
        ticks: info.ticks,
        realtime: info.realtime,
        rig_parameters: info.rig_parameters.clone(),
        place,
    };
    // SAFETY: `out` was checked non-null by the caller of `wrap`.
    unsafe { *out = Box::into_raw(Box::new(handle)) };
    HilStatus::Ok
}

/// Opens a node from the environment (`loop_file` NULL) or from a loop file, in the place
/// `open` makes; `call` names the C function in messages.
///
/// # Safety
/// `loop_file` is NULL or a NUL-terminated string; `out` is NULL or writable.
unsafe fn open_in(
    call: &str,
    loop_file: *const c_char,
    out: *mut *mut HilNode,
    open: impl FnOnce(Option<&Path>) -> Result<Place, NodeError>,
) -> HilStatus {
    if out.is_null() {
        return fail(HilStatus::ErrorArgument, format!("{call}: out is NULL"));
    }
    let path = if loop_file.is_null() {
        None
    } else {
        // SAFETY: the caller passes a NUL-terminated string.
        match unsafe { CStr::from_ptr(loop_file) }.to_str() {
            Ok(path) => Some(Path::new(path)),
            Err(_) => {
                return fail(
                    HilStatus::ErrorArgument,
                    format!("{call}: loop_file is not UTF-8"),
                );
            }
        }
    };
    match open(path) {
        Ok(place) => wrap(place, out),
        Err(e) => node_error(e),
    }
}

fn controller(path: Option<&Path>) -> Result<Place, NodeError> {
    let node = match path {
        Some(path) => ControllerNode::open(path)?,
        None => ControllerNode::from_env()?,
    };
    Ok(Place::Controller(node, None))
}

/// Opens the loop `hil up` started this process in (its environment says which), in the
/// controller's place.
///
/// # Safety
/// `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_open_env(out: *mut *mut HilNode) -> HilStatus {
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_node_open_env", std::ptr::null(), out, controller) }
}

/// Opens the loop of the loop file `loop_file` in the controller's place, for a process
/// started by hand.
///
/// # Safety
/// `loop_file` is a NUL-terminated string; `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_open(
    loop_file: *const c_char,
    out: *mut *mut HilNode,
) -> HilStatus {
    if loop_file.is_null() {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_open: loop_file is NULL".into(),
        );
    }
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_node_open", loop_file, out, controller) }
}

fn misplaced(call: &str, wanted: &str) -> HilStatus {
    fail(
        HilStatus::ErrorArgument,
        format!("{call}: the node was not opened in the {wanted}'s place"),
    )
}

/// Blocks until sensor k and reference k are there and fills `tick`; `HIL_STATUS_END` when the
/// loop has ended.
///
/// # Safety
/// `node` comes from `hil_node_open*` and is not closed; `tick` points to a `HilTick`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_next(node: *mut HilNode, tick: *mut HilTick) -> HilStatus {
    // SAFETY: the caller passes a live node.
    let (Some(handle), false) = (unsafe { node.as_mut() }, tick.is_null()) else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_next: a NULL argument".into(),
        );
    };
    let Place::Controller(node, kept) = &mut handle.place else {
        return misplaced("hil_node_next", "controller");
    };
    match node.next() {
        Ok(Some(t)) => {
            let kept = kept.insert(t);
            let (sensor, reference) = (kept.sensor(), kept.reference());
            // SAFETY: checked non-null; the pointers stay valid until the next call.
            unsafe {
                *tick = HilTick {
                    k: kept.k,
                    time_s: kept.time_s,
                    sensor: sensor.as_ptr(),
                    sensor_len: sensor.len(),
                    reference: reference.as_ptr(),
                    reference_len: reference.len(),
                }
            };
            HilStatus::Ok
        }
        Ok(None) => HilStatus::End,
        Err(e) => node_error(e),
    }
}

/// Command `tick`: `len` values in the order of the command's signals.
///
/// # Safety
/// `node` is live; `command` points to `len` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_send(
    node: *mut HilNode,
    tick: u64,
    command: *const f64,
    len: usize,
) -> HilStatus {
    // SAFETY: the caller passes a live node.
    let (Some(handle), false) = (unsafe { node.as_mut() }, command.is_null()) else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_send: a NULL argument".into(),
        );
    };
    // SAFETY: the caller passes `len` doubles.
    let values = unsafe { std::slice::from_raw_parts(command, len) };
    let Place::Controller(node, _) = &mut handle.place else {
        return misplaced("hil_node_send", "controller");
    };
    match node.send(tick, values) {
        Ok(()) => HilStatus::Ok,
        Err(e) => node_error(e),
    }
}

/// Writes the process's report and frees the node (of any place). Closing before the loop's
/// end ends the node's stream, saying so. `NULL` is a no-op.
///
/// # Safety
/// `node` comes from `hil_node_open*` and is not used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_close(node: *mut HilNode) -> HilStatus {
    if node.is_null() {
        return HilStatus::Ok;
    }
    // SAFETY: the caller hands the node back once.
    let handle = unsafe { Box::from_raw(node) };
    let finished = match handle.place {
        Place::Controller(node, _) => node.finish(),
        Place::Reference(node, _) => node.finish(),
        Place::Plant(_) => Ok(()),
    };
    match finished {
        Ok(()) => HilStatus::Ok,
        Err(e) => node_error(e),
    }
}

/// The number of signals of `stream` (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_signal_count(node: *const HilNode, stream: HilStream) -> usize {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0, |h| h.names[stream as usize].len())
}

/// The name of signal `index` of `stream`, or NULL.
///
/// # Safety
/// `node` is live or NULL; the string lives as long as the node.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_signal_name(
    node: *const HilNode,
    stream: HilStream,
    index: usize,
) -> *const c_char {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }
        .and_then(|h| h.names[stream as usize].get(index))
        .map_or(std::ptr::null(), |s| s.as_ptr())
}

/// The unit of signal `index` of `stream` ("" when it has none), or NULL.
///
/// # Safety
/// `node` is live or NULL; the string lives as long as the node.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_signal_unit(
    node: *const HilNode,
    stream: HilStream,
    index: usize,
) -> *const c_char {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }
        .and_then(|h| h.units[stream as usize].get(index))
        .map_or(std::ptr::null(), |s| s.as_ptr())
}

/// The index of the signal named `name` in `stream`, or -1 when it has none.
///
/// # Safety
/// `node` is live or NULL; `name` is a NUL-terminated string or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_signal_index(
    node: *const HilNode,
    stream: HilStream,
    name: *const c_char,
) -> i64 {
    // SAFETY: live or NULL.
    let Some(handle) = (unsafe { node.as_ref() }) else {
        return -1;
    };
    if name.is_null() {
        return -1;
    }
    // SAFETY: NUL-terminated.
    let name = unsafe { CStr::from_ptr(name) };
    handle.names[stream as usize]
        .iter()
        .position(|n| n.as_c_str() == name)
        .map_or(-1, |i| i as i64)
}

/// The value of the declared parameter `name` at the current tick, into `value`;
/// `HIL_STATUS_ERROR_ARGUMENT` for a name the loop file does not declare.
///
/// # Safety
/// `node` is live; `name` is a NUL-terminated string; `value` points to a double.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_parameter(
    node: *const HilNode,
    name: *const c_char,
    value: *mut f64,
) -> HilStatus {
    // SAFETY: live or NULL.
    let (Some(handle), false, false) = (unsafe { node.as_ref() }, name.is_null(), value.is_null())
    else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_parameter: a NULL argument".into(),
        );
    };
    // SAFETY: NUL-terminated.
    let Ok(name) = unsafe { CStr::from_ptr(name) }.to_str() else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_parameter: name is not UTF-8".into(),
        );
    };
    let place = &handle.place;
    match place
        .info()
        .and_then(|info| info.parameter_index(name))
        .and_then(|i| place.parameter(i))
    {
        Some(v) => {
            // SAFETY: checked non-null.
            unsafe { *value = v };
            HilStatus::Ok
        }
        None => fail(
            HilStatus::ErrorArgument,
            format!("the loop file declares no parameter `{name}` for this process"),
        ),
    }
}

/// The rig's number at `path`, its key in the loop file's `[rig]` section (`mass_kg`), into
/// `value`; `HIL_STATUS_ERROR_ARGUMENT` for a path the rig has no number at.
///
/// # Safety
/// `node` is live; `path` is a NUL-terminated string; `value` points to a double.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_rig_parameter(
    node: *const HilNode,
    path: *const c_char,
    value: *mut f64,
) -> HilStatus {
    // SAFETY: live or NULL.
    let (Some(handle), false, false) = (unsafe { node.as_ref() }, path.is_null(), value.is_null())
    else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_rig_parameter: a NULL argument".into(),
        );
    };
    // SAFETY: NUL-terminated.
    let Ok(path) = unsafe { CStr::from_ptr(path) }.to_str() else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_rig_parameter: path is not UTF-8".into(),
        );
    };
    match handle.rig_parameters.iter().find(|(p, _)| p == path) {
        Some((_, v)) => {
            // SAFETY: checked non-null.
            unsafe { *value = *v };
            HilStatus::Ok
        }
        None => fail(
            HilStatus::ErrorArgument,
            format!("the rig has no number at `{path}`"),
        ),
    }
}

/// How many of the rig's numbers have a path starting with `prefix` (`"effects."`: whether
/// the rig file lists effects); 0 for a NULL argument.
///
/// # Safety
/// `node` is live or NULL; `prefix` is a NUL-terminated string or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_rig_parameter_count(
    node: *const HilNode,
    prefix: *const c_char,
) -> usize {
    // SAFETY: live or NULL.
    let Some(handle) = (unsafe { node.as_ref() }) else {
        return 0;
    };
    if prefix.is_null() {
        return 0;
    }
    // SAFETY: NUL-terminated.
    let prefix = unsafe { CStr::from_ptr(prefix) }.to_bytes();
    handle
        .rig_parameters
        .iter()
        .filter(|(p, _)| p.as_bytes().starts_with(prefix))
        .count()
}

/// The loop's name.
///
/// # Safety
/// `node` is live or NULL; the string lives as long as the node.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_loop_name(node: *const HilNode) -> *const c_char {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(std::ptr::null(), |h| h.loop_name.as_ptr())
}

/// The loop's tick period [s] (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_dt_s(node: *const HilNode) -> f64 {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0.0, |h| h.dt_s)
}

/// The loop's tick rate [Hz] (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_rate_hz(node: *const HilNode) -> f64 {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0.0, |h| h.rate_hz)
}

/// The ticks the loop runs (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_ticks(node: *const HilNode) -> u64 {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0, |h| h.ticks)
}

/// Whether the loop runs in real time (a late command is a miss) rather than lockstep.
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_realtime(node: *const HilNode) -> bool {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.is_some_and(|h| h.realtime)
}

fn reference(path: Option<&Path>) -> Result<Place, NodeError> {
    let node = match path {
        Some(path) => ReferenceNode::open(path)?,
        None => ReferenceNode::from_env()?,
    };
    Ok(Place::Reference(node, None))
}

/// Opens the loop `hil up` started this process in, in the reference generator's place.
///
/// # Safety
/// `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_reference_open_env(out: *mut *mut HilNode) -> HilStatus {
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_reference_open_env", std::ptr::null(), out, reference) }
}

/// Opens the loop of `loop_file` in the reference generator's place, for a process started
/// by hand.
///
/// # Safety
/// `loop_file` is a NUL-terminated string; `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_reference_open(
    loop_file: *const c_char,
    out: *mut *mut HilNode,
) -> HilStatus {
    if loop_file.is_null() {
        return fail(
            HilStatus::ErrorArgument,
            "hil_reference_open: loop_file is NULL".into(),
        );
    }
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_reference_open", loop_file, out, reference) }
}

/// Blocks until the loop lets reference k be published and fills `tick`; `HIL_STATUS_END`
/// when the loop has ended.
///
/// # Safety
/// `node` comes from `hil_reference_open*` and is not closed; `tick` points to a
/// `HilReferenceTick`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_reference_next(
    node: *mut HilNode,
    tick: *mut HilReferenceTick,
) -> HilStatus {
    // SAFETY: the caller passes a live node.
    let (Some(handle), false) = (unsafe { node.as_mut() }, tick.is_null()) else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_reference_next: a NULL argument".into(),
        );
    };
    let Place::Reference(node, kept) = &mut handle.place else {
        return misplaced("hil_reference_next", "reference generator");
    };
    match node.next() {
        Ok(Some(t)) => {
            let kept = kept.insert(t);
            let sensor = kept.sensor();
            // SAFETY: checked non-null; the pointer stays valid until the next call.
            unsafe {
                *tick = HilReferenceTick {
                    k: kept.k,
                    time_s: kept.time_s,
                    sensor_tick: kept.sensor_tick(),
                    sensor: sensor.as_ptr(),
                    sensor_len: sensor.len(),
                }
            };
            HilStatus::Ok
        }
        Ok(None) => HilStatus::End,
        Err(e) => node_error(e),
    }
}

/// Reference `tick`: `len` values in the order of the reference's signals.
///
/// # Safety
/// `node` is live; `reference` points to `len` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_reference_send(
    node: *mut HilNode,
    tick: u64,
    reference: *const f64,
    len: usize,
) -> HilStatus {
    // SAFETY: the caller passes a live node.
    let (Some(handle), false) = (unsafe { node.as_mut() }, reference.is_null()) else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_reference_send: a NULL argument".into(),
        );
    };
    let Place::Reference(node, _) = &mut handle.place else {
        return misplaced("hil_reference_send", "reference generator");
    };
    // SAFETY: the caller passes `len` doubles.
    let values = unsafe { std::slice::from_raw_parts(reference, len) };
    match node.send(tick, values) {
        Ok(()) => HilStatus::Ok,
        Err(e) => node_error(e),
    }
}

fn plant(path: Option<&Path>) -> Result<Place, NodeError> {
    let node = match path {
        Some(path) => PlantNode::open(path)?,
        None => PlantNode::from_env()?,
    };
    Ok(Place::Plant(Some(node)))
}

/// Opens the loop `hil up` started this process in, in the plant's place.
///
/// # Safety
/// `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_plant_open_env(out: *mut *mut HilNode) -> HilStatus {
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_plant_open_env", std::ptr::null(), out, plant) }
}

/// Opens the loop of `loop_file` in the plant's place, for a process started by hand (the
/// clock master's default flags: a logger takes part).
///
/// # Safety
/// `loop_file` is a NUL-terminated string; `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_plant_open(
    loop_file: *const c_char,
    out: *mut *mut HilNode,
) -> HilStatus {
    if loop_file.is_null() {
        return fail(
            HilStatus::ErrorArgument,
            "hil_plant_open: loop_file is NULL".into(),
        );
    }
    // SAFETY: as the caller promises.
    unsafe { open_in("hil_plant_open", loop_file, out, plant) }
}

/// A C plant model as the loop drives it.
struct CModel(HilPlantModel);

impl PlantModel for CModel {
    fn measure(&mut self, tick: u64, out: &mut [f64]) -> Result<(), ModelError> {
        let measure = self.0.measure.ok_or("HilPlantModel.measure is NULL")?;
        // SAFETY: the C model was handed over with its callbacks and `user` valid for the run.
        match unsafe { measure(self.0.user, tick, out.as_mut_ptr(), out.len()) } {
            0 => Ok(()),
            code => Err(format!("measure returned {code}").into()),
        }
    }

    fn advance(&mut self, tick: u64, command: &[f64], reference: &[f64]) -> Result<(), ModelError> {
        let advance = self.0.advance.ok_or("HilPlantModel.advance is NULL")?;
        // SAFETY: as for `measure`; the slices outlive the call.
        let code = unsafe {
            advance(
                self.0.user,
                tick,
                command.as_ptr(),
                command.len(),
                reference.as_ptr(),
                reference.len(),
            )
        };
        match code {
            0 => Ok(()),
            code => Err(format!("advance returned {code}").into()),
        }
    }
}

/// Runs the loop with `model` in the plant's place, to its end (`HIL_STATUS_OK`) or to the
/// fault that ended it (`HIL_STATUS_ERROR_LOOP`, in words by `hil_last_error`). A node runs
/// once; close it after.
///
/// # Safety
/// `node` comes from `hil_plant_open*`; `model` points to a `HilPlantModel` whose callbacks
/// and `user` stay valid during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_plant_run(
    node: *mut HilNode,
    model: *const HilPlantModel,
) -> HilStatus {
    // SAFETY: the caller passes a live node and a model, or NULL.
    let (Some(handle), Some(model)) = (unsafe { node.as_mut() }, unsafe { model.as_ref() }) else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_plant_run: a NULL argument".into(),
        );
    };
    let Place::Plant(plant) = &mut handle.place else {
        return misplaced("hil_plant_run", "plant");
    };
    let Some(plant) = plant.take() else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_plant_run: this node has run its loop".into(),
        );
    };
    match plant.run(&mut CModel(*model)) {
        Ok(()) => HilStatus::Ok,
        Err(e) => node_error(e),
    }
}

/// The words of this thread's last failed call ("" when none failed).
#[unsafe(no_mangle)]
pub extern "C" fn hil_last_error() -> *const c_char {
    // The string stays in its thread-local slot until this thread's next failing call.
    LAST_ERROR.with(|last| last.borrow().as_ptr())
}

/// The name of a status, for messages: "HIL_STATUS_END".
#[unsafe(no_mangle)]
pub extern "C" fn hil_status_name(status: HilStatus) -> *const c_char {
    let name: &'static CStr = match status {
        HilStatus::Ok => c"HIL_STATUS_OK",
        HilStatus::End => c"HIL_STATUS_END",
        HilStatus::ErrorNotInLoop => c"HIL_STATUS_ERROR_NOT_IN_LOOP",
        HilStatus::ErrorPlan => c"HIL_STATUS_ERROR_PLAN",
        HilStatus::ErrorLoop => c"HIL_STATUS_ERROR_LOOP",
        HilStatus::ErrorCommandLength => c"HIL_STATUS_ERROR_COMMAND_LENGTH",
        HilStatus::ErrorReport => c"HIL_STATUS_ERROR_REPORT",
        HilStatus::ErrorArgument => c"HIL_STATUS_ERROR_ARGUMENT",
    };
    name.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_not_started_by_hil_up_is_told_so_in_words() {
        // SAFETY: plain C calls with valid pointers.
        unsafe {
            let mut node = std::ptr::null_mut();
            if std::env::var_os(hil_node::env::LOOP_CONFIG).is_none() {
                assert_eq!(hil_node_open_env(&mut node), HilStatus::ErrorNotInLoop);
                let said = CStr::from_ptr(hil_last_error()).to_str().unwrap();
                assert!(said.contains("HIL_LOOP_CONFIG is not set"), "{said}");
            }
            assert_eq!(
                hil_node_open_env(std::ptr::null_mut()),
                HilStatus::ErrorArgument
            );
            assert!(hil_node_signal_name(std::ptr::null(), HilStream::Sensor, 0).is_null());
            assert_eq!(hil_node_close(std::ptr::null_mut()), HilStatus::Ok);
            let missing = c"/nonexistent/loop.toml";
            assert_eq!(
                hil_node_open(missing.as_ptr(), &mut node),
                HilStatus::ErrorPlan
            );
            let said = CStr::from_ptr(hil_last_error()).to_str().unwrap();
            assert!(said.contains("/nonexistent/loop.toml"), "{said}");
            for open in [hil_reference_open, hil_plant_open] {
                assert_eq!(open(missing.as_ptr(), &mut node), HilStatus::ErrorPlan);
                assert_eq!(open(std::ptr::null(), &mut node), HilStatus::ErrorArgument);
            }
            assert_eq!(
                hil_plant_run(std::ptr::null_mut(), std::ptr::null()),
                HilStatus::ErrorArgument
            );
        }
    }

    /// A node opened in one place refuses the calls of another, in words.
    #[test]
    fn a_node_refuses_the_calls_of_another_place() {
        let dir = std::env::temp_dir().join(format!("hil-node-c-place-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("loop.toml");
        std::fs::write(&file, "[loop]\nname = \"c-place\"\n").unwrap();
        let path = CString::new(file.to_str().unwrap()).unwrap();
        // SAFETY: plain C calls with valid pointers; the node is closed once.
        unsafe {
            let mut node = std::ptr::null_mut();
            assert_eq!(hil_plant_open(path.as_ptr(), &mut node), HilStatus::Ok);
            let mut tick = std::mem::zeroed::<HilTick>();
            assert_eq!(hil_node_next(node, &mut tick), HilStatus::ErrorArgument);
            let said = CStr::from_ptr(hil_last_error()).to_str().unwrap();
            assert!(
                said.contains("not opened in the controller's place"),
                "{said}"
            );
            let mut mass = 0.0;
            assert_eq!(
                hil_node_rig_parameter(node, c"mass_kg".as_ptr(), &mut mass),
                HilStatus::Ok
            );
            assert_eq!(mass, 95.1089);
            assert_eq!(
                hil_node_rig_parameter(node, c"nothing".as_ptr(), &mut mass),
                HilStatus::ErrorArgument
            );
            assert_eq!(hil_node_rig_parameter_count(node, c"effects.".as_ptr()), 0);
            assert!(hil_node_rig_parameter_count(node, c"".as_ptr()) >= 7);
            assert_eq!(hil_node_signal_count(node, HilStream::Sensor), 1);
            assert_eq!(hil_node_close(node), HilStatus::Ok);
        }
    }
}
