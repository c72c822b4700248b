//! What both FMI versions' functions share at the C boundary: the model behind a handle, a
//! panic kept from unwinding into the importer, slices and strings from C pointers.

use std::ffi::{CStr, CString, c_char, c_int, c_void};

use crate::{Model, Status};

/// Runs an FMI call, turning a panic (a bug here) into `Fatal` instead of unwinding into the
/// importer's C code.
fn guarded(call: impl FnOnce() -> Status) -> std::os::raw::c_int {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(call)) {
        Ok(status) => status as std::os::raw::c_int,
        Err(_) => Status::Fatal as std::os::raw::c_int,
    }
}

/// Runs `call` on the model behind `handle` (what the instantiate function returned and the
/// free function has not freed); a null handle is an error.
pub(crate) fn with(handle: *mut c_void, call: impl FnOnce(&mut Model) -> Status) -> c_int {
    guarded(|| {
        // SAFETY: the importer passes the handle it got, not yet freed (FMI 2.0 §2.1.5,
        // FMI 3.0 §2.3.1).
        match unsafe { handle.cast::<Model>().as_mut() } {
            Some(m) => call(m),
            None => Status::Error,
        }
    })
}

/// # Safety
/// `n` elements at `p` (or `n == 0`).
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> &'a [T] {
    if n == 0 || p.is_null() {
        &[]
    } else {
        // SAFETY: see above.
        unsafe { std::slice::from_raw_parts(p, n) }
    }
}

/// # Safety
/// Room for `n` elements at `p` (or `n == 0`).
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> &'a mut [T] {
    if n == 0 || p.is_null() {
        &mut []
    } else {
        // SAFETY: see above.
        unsafe { std::slice::from_raw_parts_mut(p, n) }
    }
}

/// An FMI string (NUL-terminated, or null for none).
pub(crate) fn text(p: *const c_char) -> String {
    if p.is_null() {
        return String::new();
    }
    // SAFETY: FMI strings are NUL-terminated.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

/// A message for the importer's logger, a NUL inside it made a space.
pub(crate) fn clean(text: &str) -> CString {
    CString::new(text.replace('\0', " ")).unwrap_or_default()
}
