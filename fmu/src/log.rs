//! What a model logs through its importer's callback (FMI 2.0's and 3.0's alike), the newest
//! lines kept, for the error that names the call that failed.

use std::ffi::{CStr, c_char, c_void};
use std::sync::Mutex;

use crate::FmuError;

/// How many of the newest lines are kept.
const KEPT: usize = 32;

#[derive(Default)]
pub(crate) struct Log(Mutex<Vec<String>>);

impl Log {
    /// The pointer the model is given as its logger's environment.
    pub(crate) fn environment(&self) -> *mut c_void {
        (self as *const Log).cast_mut().cast()
    }

    /// A line the model logged with `status` (its version's name of it).
    ///
    /// # Safety
    /// `environment` is null or what [`Log::environment`] gave, of a `Log` still alive; the
    /// strings are null or NUL-terminated, as FMI requires.
    pub(crate) unsafe fn record(
        environment: *mut c_void,
        status: &str,
        category: *const c_char,
        message: *const c_char,
    ) {
        if environment.is_null() {
            return;
        }
        let text = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: see above.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        // SAFETY: see above.
        let log = unsafe { &*(environment as *const Log) };
        if let Ok(mut lines) = log.0.lock() {
            if lines.len() == KEPT {
                lines.remove(0);
            }
            lines.push(format!("[{status} {}] {}", text(category), text(message)));
        }
    }

    /// The error of `call` of `model` that returned `status` at time `t` (no status: it
    /// returned no instance), with the model's last words.
    pub(crate) fn failure(&self, model: &str, call: &str, status: Option<(&str, f64)>) -> FmuError {
        let last = self
            .0
            .lock()
            .ok()
            .and_then(|l| l.last().cloned())
            .map(|m| format!(": {m}"))
            .unwrap_or_default();
        let what = match status {
            None => "returned no instance".to_string(),
            Some((s, t)) if t.is_finite() => format!("at t = {t} s returned {s}"),
            Some((s, _)) => format!("returned {s}"),
        };
        FmuError::Binding {
            model: model.to_string(),
            message: format!("{call} {what}{last}"),
        }
    }
}
