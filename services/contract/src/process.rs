//! `kind = "process"`: a program of the user's in a place of the loop — the controller under
//! test (`[controller]`), the reference generator (`[scenario]`) or the plant (`[plant]`) — in
//! any language, joining the loop through the node library (`hil-node`, its C ABI, or the
//! Python package). `hil up` builds, starts and supervises it like its own processes. The
//! loop knows a controller by what it commands and a reference generator by what it
//! publishes (`signals`); a plant publishes the rig's sensor signals, which the rig names.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::tunable::{self, ParameterError, ParameterSpec};
use crate::{Layout, MAX_SIGNALS};

/// What is wrong with a program of the user's as the loop file gives it.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ProcessError(pub String);

/// A program of the user's, as the loop file gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserProcess {
    /// The program and its arguments. A program given as a path (with a `/`) is found from
    /// `cwd`; a bare name on `PATH`. `${NAME}` is the environment's `NAME` (`hil up` sets
    /// `CARGO_TARGET_DIR` to its own build directory when it is not set).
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
    /// What the process publishes, in order. A controller: what it commands, the rig's inputs
    /// first, then its own signals (estimates, errors), recorded like any other. A reference
    /// generator: its reference signals (the rig's tracked one among them). A plant: none, the
    /// rig names its sensor signals. Units are the names' suffixes (`_v`: V, `_m`: m, …).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub signals: Vec<String>,
    /// How long the loop waits for the process to connect, once it has started.
    #[serde(default = "default_connect_timeout_s")]
    pub connect_timeout_s: f64,
    /// What a running loop may change in it (`hil set ctrl.<name>=…`, `[[schedule]]`): the
    /// node library applies each change at its tick and the program reads the values.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parameters: Vec<UserParameter>,
}

/// A parameter a program of the user's declares: its starting value and accepted range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserParameter {
    pub name: String,
    pub value: f64,
    pub min: f64,
    pub max: f64,
    /// Its unit; by default the name's suffix's (`_s`: s, `_v`: V, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
}

impl UserParameter {
    pub fn spec(&self) -> ParameterSpec {
        let unit = match &self.unit {
            Some(unit) => tunable::lasting(unit),
            None => crate::layout::unit_of(&self.name),
        };
        ParameterSpec {
            name: tunable::lasting(&self.name),
            unit,
            min: self.min,
            min_exclusive: false,
            max: self.max,
        }
    }
}

fn default_connect_timeout_s() -> f64 {
    30.0
}

impl UserProcess {
    /// Checks the program as a place that needs `signals` (`Some(what they are)`) or takes
    /// none from the loop file (`None`: a plant, whose signals are the rig's).
    pub fn validate(&self, signals: Option<&str>) -> Result<(), ProcessError> {
        let bad = |what: String| Err(ProcessError(what));
        if self.command.is_empty() || self.command[0].is_empty() {
            return bad("kind `process` needs `command`, the program and its arguments".into());
        }
        match signals {
            Some(what) if self.signals.is_empty() => {
                return bad(format!(
                    "kind `process` needs `signals`, the names of {what}"
                ));
            }
            None if !self.signals.is_empty() => {
                return bad(
                    "`signals`: a plant process publishes the rig's sensor signals, which the rig names; leave `signals` out"
                        .into(),
                );
            }
            _ => {}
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
        for (i, p) in self.parameters.iter().enumerate() {
            if p.name.is_empty() || self.parameters[..i].iter().any(|q| q.name == p.name) {
                return bad(format!(
                    "`parameters`: `{}` is empty or named twice",
                    p.name
                ));
            }
            let range_given = p.min.is_finite() && p.max.is_finite() && p.min <= p.max;
            if !range_given {
                return bad(format!(
                    "parameter `{}`: [{}, {}] is not a range",
                    p.name, p.min, p.max
                ));
            }
            p.spec()
                .check(p.value, None)
                .map_err(|e| ProcessError(format!("parameter {e}")))?;
        }
        if !(self.connect_timeout_s.is_finite() && self.connect_timeout_s > 0.0) {
            return bad(format!(
                "connect_timeout_s = {}: must be positive",
                self.connect_timeout_s
            ));
        }
        Ok(())
    }

    /// The layout of what it publishes (a controller's command, a generator's reference).
    pub fn layout(&self) -> Layout {
        Layout::new(self.signals.iter().cloned())
    }

    /// Its declared parameters' ranges, in the order the loop file declares them.
    pub fn parameter_specs(&self) -> Vec<ParameterSpec> {
        self.parameters.iter().map(|p| p.spec()).collect()
    }

    /// The index of declared parameter `name`, or why there is none; `owner` names the
    /// place in the message (`controller `process``).
    pub fn parameter(
        &self,
        name: &str,
        owner: &str,
    ) -> Result<(usize, ParameterSpec), ParameterError> {
        let all = self.parameter_specs();
        all.iter()
            .position(|p| p.name == name)
            .map(|i| (i, all[i]))
            .ok_or_else(|| ParameterError::Unknown {
                owner: owner.to_string(),
                name: name.to_string(),
                known: all.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            })
    }

    /// The program as the user would type it, for messages: `python3 my_ctrl.py`.
    pub fn shown(&self) -> String {
        self.command.join(" ")
    }
}

/// `${NAME}` in an argument of a program of the user's, from its environment (`env`, then
/// the process's own): `["${CARGO_TARGET_DIR}/release/my-ctrl"]` runs what its build made,
/// wherever the build directory is.
pub fn expand(arg: &str, env: &BTreeMap<String, String>) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = arg;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let Some(len) = rest[start + 2..].find('}') else {
            return Err(format!("`{arg}`: `${{` without its `}}`"));
        };
        let name = &rest[start + 2..start + 2 + len];
        let value = env
            .get(name)
            .cloned()
            .or_else(|| std::env::var(name).ok())
            .ok_or_else(|| format!("`{arg}`: ${{{name}}} is not set"))?;
        out.push_str(&value);
        rest = &rest[start + 3 + len..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_command_names_the_build_directory_by_its_variable() {
        let env = BTreeMap::from([("CARGO_TARGET_DIR".to_string(), "/b".to_string())]);
        assert_eq!(
            expand("${CARGO_TARGET_DIR}/release/ctrl", &env).unwrap(),
            "/b/release/ctrl"
        );
        assert_eq!(expand("plain", &env).unwrap(), "plain");
        assert_eq!(
            expand("${CARGO_TARGET_DIR}${CARGO_TARGET_DIR}", &env).unwrap(),
            "/b/b"
        );
        let unset = expand("${HIL_SURELY_UNSET_VARIABLE}/x", &env).unwrap_err();
        assert!(
            unset.contains("${HIL_SURELY_UNSET_VARIABLE} is not set"),
            "{unset}"
        );
        assert!(expand("${open", &env).is_err());
    }

    fn process(toml_signals: &[&str]) -> UserProcess {
        UserProcess {
            command: vec!["python3".into(), "ctrl.py".into()],
            build: Vec::new(),
            cwd: None,
            env: BTreeMap::new(),
            signals: toml_signals.iter().map(|s| s.to_string()).collect(),
            connect_timeout_s: default_connect_timeout_s(),
            parameters: Vec::new(),
        }
    }

    #[test]
    fn a_process_names_what_it_commands_once_each() {
        let commands = Some("what it commands");
        assert!(process(&["vir_v", "nu_v"]).validate(commands).is_ok());
        let twice = process(&["vir_v", "vir_v"]).validate(commands).unwrap_err();
        assert!(
            twice.0.contains("`vir_v` is empty or named twice"),
            "{twice}"
        );
        let none = process(&[]).validate(commands).unwrap_err();
        assert!(none.0.contains("needs `signals`"), "{none}");
        let mut silent = process(&["vir_v"]);
        silent.command.clear();
        assert!(
            silent
                .validate(commands)
                .unwrap_err()
                .0
                .contains("needs `command`")
        );
        // A plant's signals are the rig's.
        assert!(process(&[]).validate(None).is_ok());
        let named = process(&["position_m"]).validate(None).unwrap_err();
        assert!(named.0.contains("leave `signals` out"), "{named}");
    }

    #[test]
    fn a_declared_parameter_starts_inside_its_range_with_its_unit() {
        let mut p = process(&["vir_v"]);
        for (name, unit) in [("kp", Some("1/s")), ("offset_m", None)] {
            p.parameters.push(UserParameter {
                name: name.into(),
                value: 0.5,
                min: 0.0,
                max: 10.0,
                unit: unit.map(str::to_string),
            });
        }
        assert!(p.validate(Some("what it commands")).is_ok());
        let specs: Vec<_> = p
            .parameters
            .iter()
            .map(|q| (q.spec().name, q.spec().unit))
            .collect();
        assert_eq!(specs, [("kp", "1/s"), ("offset_m", "m")]);
        p.parameters[0].value = 20.0;
        let outside = p.validate(Some("what it commands")).unwrap_err();
        assert!(outside.0.contains("kp = 20: outside"), "{outside}");
    }

    #[test]
    fn its_command_layout_takes_units_from_the_names() {
        let layout = process(&["vir_v", "position_error_m", "gain"]).layout();
        assert_eq!(layout.names(), ["vir_v", "position_error_m", "gain"]);
        assert_eq!(
            (layout.unit(0), layout.unit(1), layout.unit(2)),
            ("V", "m", "")
        );
    }
}
