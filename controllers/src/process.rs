//! `[controller] kind = "process"`: a program of the user's in the controller's place — the
//! device under test, in any language, joining the loop through the node library
//! (`hil-node`, its C ABI, or the Python package). The loop knows it by what it commands: its
//! signals, the rig's inputs first, as for any controller; `hil up` builds, starts and
//! supervises it.

use std::collections::BTreeMap;

use hil_contract::{Layout, MAX_SIGNALS};
use serde::{Deserialize, Serialize};

use crate::ControllerError;

/// A program of the user's, as the loop file gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserProcess {
    /// The program and its arguments. A program given as a path (with a `/`) is found from
    /// `cwd`; a bare name on `PATH`.
    pub command: Vec<String>,
    /// Run once in `cwd` before the loop starts, without a time limit (e.g.
    /// `["cargo", "build", "--release"]`); its output goes to the run directory.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub build: Vec<String>,
    /// Working directory; relative to the loop file's directory, which is the default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cwd: Option<String>,
    /// Environment beside the one `hil up` runs in.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub env: BTreeMap<String, String>,
    /// What the process commands, in order: the rig's inputs first, then its own signals
    /// (estimates, errors), which are recorded like any other. Units are the names' suffixes
    /// (`_v`: V, `_m`: m, …).
    pub signals: Vec<String>,
    /// How long the loop waits for the process to connect, once it has started.
    #[serde(default = "default_connect_timeout_s")]
    pub connect_timeout_s: f64,
}

fn default_connect_timeout_s() -> f64 {
    30.0
}

impl UserProcess {
    pub fn validate(&self) -> Result<(), ControllerError> {
        let bad = |what: String| Err(ControllerError(what));
        if self.command.is_empty() || self.command[0].is_empty() {
            return bad("kind `process` needs `command`, the program and its arguments".into());
        }
        if self.signals.is_empty() {
            return bad(
                "kind `process` needs `signals`, the names of what it commands (the rig's inputs first)"
                    .into(),
            );
        }
        if self.signals.len() > MAX_SIGNALS {
            return bad(format!(
                "`signals` names {} signals, a sample carries at most {MAX_SIGNALS}",
                self.signals.len()
            ));
        }
        for (i, name) in self.signals.iter().enumerate() {
            if name.is_empty() || self.signals[..i].contains(name) {
                return bad(format!("`signals`: `{name}` is empty or named twice"));
            }
        }
        if !(self.connect_timeout_s.is_finite() && self.connect_timeout_s > 0.0) {
            return bad(format!(
                "connect_timeout_s = {}: must be positive",
                self.connect_timeout_s
            ));
        }
        Ok(())
    }

    pub fn command_layout(&self) -> Layout {
        Layout::new(self.signals.iter().cloned())
    }

    /// The program as the user would type it, for messages: `python3 my_ctrl.py`.
    pub fn shown(&self) -> String {
        self.command.join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn process(toml_signals: &[&str]) -> UserProcess {
        UserProcess {
            command: vec!["python3".into(), "ctrl.py".into()],
            build: Vec::new(),
            cwd: None,
            env: BTreeMap::new(),
            signals: toml_signals.iter().map(|s| s.to_string()).collect(),
            connect_timeout_s: default_connect_timeout_s(),
        }
    }

    #[test]
    fn a_process_names_what_it_commands_once_each() {
        assert!(process(&["vir_v", "nu_v"]).validate().is_ok());
        let twice = process(&["vir_v", "vir_v"]).validate().unwrap_err();
        assert!(
            twice.0.contains("`vir_v` is empty or named twice"),
            "{twice}"
        );
        let none = process(&[]).validate().unwrap_err();
        assert!(none.0.contains("needs `signals`"), "{none}");
        let mut silent = process(&["vir_v"]);
        silent.command.clear();
        assert!(silent.validate().unwrap_err().0.contains("needs `command`"));
    }

    #[test]
    fn its_command_layout_takes_units_from_the_names() {
        let layout = process(&["vir_v", "position_error_m", "gain"]).command_layout();
        assert_eq!(layout.names(), ["vir_v", "position_error_m", "gain"]);
        assert_eq!(
            (layout.unit(0), layout.unit(1), layout.unit(2)),
            ("V", "m", "")
        );
    }
}
