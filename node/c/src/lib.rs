//! The C ABI of the node library (`libhil_node.so`, `libhil_node.a`, header
//! `include/hil_node.h`, generated from this file by cbindgen: `node/c/header.sh`): a controller of the user's in C
//! opens the loop `hil up` started it in, reads its signals by name, and answers every tick.
//!
//! Every call returns a [`HilStatus`]: `HIL_STATUS_OK`, `HIL_STATUS_END` when the loop has
//! ended, or a negative error whose words [`hil_last_error`] gives (per thread, until the next
//! failing call). Nothing here panics on what C passes it: a null pointer or a string that is
//! not UTF-8 is `HIL_STATUS_ERROR_ARGUMENT`.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::path::Path;

use hil_node::{ControllerNode, NodeError, Signal, Tick};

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
    /// A command with another number of signals than the loop's command.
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

/// A process in the controller's place of a loop (opaque).
pub struct HilNode {
    node: ControllerNode,
    /// The signals' names and units as C strings, per stream.
    names: [Vec<CString>; 3],
    units: [Vec<CString>; 3],
    loop_name: CString,
    tick: Option<Tick>,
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
        NodeError::CommandLength { .. } => HilStatus::ErrorCommandLength,
        NodeError::Report { .. } => HilStatus::ErrorReport,
        NodeError::Ipc(_) | NodeError::Signals(_) => HilStatus::ErrorLoop,
    };
    fail(status, e.to_string())
}

fn c_strings(signals: &[Signal], of: impl Fn(&Signal) -> &str) -> Vec<CString> {
    signals
        .iter()
        .map(|s| CString::new(of(s)).unwrap_or_default())
        .collect()
}

fn wrap(node: ControllerNode, out: *mut *mut HilNode) -> HilStatus {
    let info = node.info();
    let streams = [&info.sensor, &info.reference, &info.command];
    let handle = HilNode {
        names: streams.map(|s| c_strings(s, |s| &s.name)),
        units: streams.map(|s| c_strings(s, |s| &s.unit)),
        loop_name: CString::new(info.name.as_str()).unwrap_or_default(),
        node,
        tick: None,
    };
    // SAFETY: `out` was checked non-null by the caller of `wrap`.
    unsafe { *out = Box::into_raw(Box::new(handle)) };
    HilStatus::Ok
}

/// Opens the loop `hil up` started this process in (its environment says which).
///
/// # Safety
/// `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_open_env(out: *mut *mut HilNode) -> HilStatus {
    if out.is_null() {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_open_env: out is NULL".into(),
        );
    }
    match ControllerNode::from_env() {
        Ok(node) => wrap(node, out),
        Err(e) => node_error(e),
    }
}

/// Opens the loop of the loop file `loop_file`, for a process started by hand.
///
/// # Safety
/// `loop_file` is a NUL-terminated string; `out` points to writable storage for one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_open(
    loop_file: *const c_char,
    out: *mut *mut HilNode,
) -> HilStatus {
    if out.is_null() || loop_file.is_null() {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_open: a NULL argument".into(),
        );
    }
    // SAFETY: the caller passes a NUL-terminated string.
    let Ok(path) = unsafe { CStr::from_ptr(loop_file) }.to_str() else {
        return fail(
            HilStatus::ErrorArgument,
            "hil_node_open: loop_file is not UTF-8".into(),
        );
    };
    match ControllerNode::open(Path::new(path)) {
        Ok(node) => wrap(node, out),
        Err(e) => node_error(e),
    }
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
    match handle.node.next() {
        Ok(Some(t)) => {
            let kept = handle.tick.insert(t);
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
    match handle.node.send(tick, values) {
        Ok(()) => HilStatus::Ok,
        Err(e) => node_error(e),
    }
}

/// Writes the process's report and frees the node. Closing before the loop's end ends the
/// command stream, saying so. `NULL` is a no-op.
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
    match handle.node.finish() {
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
    let node = &handle.node;
    match node
        .info()
        .parameter_index(name)
        .and_then(|i| node.parameter(i))
    {
        Some(v) => {
            // SAFETY: checked non-null.
            unsafe { *value = v };
            HilStatus::Ok
        }
        None => fail(
            HilStatus::ErrorArgument,
            format!("the loop file declares no parameter `{name}` for this controller"),
        ),
    }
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
    unsafe { node.as_ref() }.map_or(0.0, |h| h.node.info().dt_s)
}

/// The loop's tick rate [Hz] (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_rate_hz(node: *const HilNode) -> f64 {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0.0, |h| h.node.info().rate_hz)
}

/// The ticks the loop runs (0 for a NULL node).
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_ticks(node: *const HilNode) -> u64 {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.map_or(0, |h| h.node.info().ticks)
}

/// Whether the loop runs in real time (a late command is a miss) rather than lockstep.
///
/// # Safety
/// `node` is live or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_node_realtime(node: *const HilNode) -> bool {
    // SAFETY: live or NULL.
    unsafe { node.as_ref() }.is_some_and(|h| h.node.info().realtime)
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
        }
    }
}
