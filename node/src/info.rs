//! What a process of the user's knows of its loop: the resolved plan, as a program needs it.

use hil_contract::{Layout, Role};
use hil_plan::Plan;
use hil_plan::settings::Mode;

/// One signal of a stream: its name, unit and place in the sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signal {
    pub name: String,
    /// SI unit, from the name's suffix (`_m`: m, `_v`: V, …); empty when it has none.
    pub unit: String,
    pub index: usize,
}

/// What a process of the loop knows of it: the resolved plan, as the process needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopInfo {
    pub name: String,
    /// `true`: the plant paces ticks on the clock and a late command is a miss; `false`:
    /// lockstep, every tick waits for the command.
    pub realtime: bool,
    pub rate_hz: f64,
    pub dt_s: f64,
    /// Ticks the loop runs.
    pub ticks: u64,
    /// The rig that describes the axis (`emps`, `ells`, …).
    pub rig: String,
    /// The rig's numbers by their key in its `[rig]` section of the loop file (`mass_kg`;
    /// within a list, `effects.0.gain`), defaults filled in: what a plant model of the user's
    /// is built with.
    pub rig_parameters: Vec<(String, f64)>,
    pub sensor: Vec<Signal>,
    pub reference: Vec<Signal>,
    /// What the controller commands: the rig's inputs first.
    pub command: Vec<Signal>,
    /// How many leading command signals the plant applies (the rig's inputs).
    pub inputs: usize,
    /// What a running loop may change in this program, as its loop file declares it (the
    /// index is the one the node's `parameter` takes).
    pub parameters: Vec<Signal>,
}

fn signals(layout: &Layout) -> Vec<Signal> {
    layout
        .names()
        .iter()
        .enumerate()
        .map(|(index, name)| Signal {
            name: name.clone(),
            unit: layout.unit(index).to_string(),
            index,
        })
        .collect()
}

/// The numbers of `value` by their dotted path (`mass_kg`, `effects.0.gain`).
fn numbers(prefix: &str, value: &serde_json::Value, out: &mut Vec<(String, f64)>) {
    let path = |key: &str| {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    };
    match value {
        serde_json::Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.push((prefix.to_string(), x));
            }
        }
        serde_json::Value::Object(map) => {
            for (key, v) in map {
                numbers(&path(key), v, out);
            }
        }
        serde_json::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                numbers(&path(&i.to_string()), v, out);
            }
        }
        _ => {}
    }
}

impl LoopInfo {
    /// The loop as the program in `role`'s place sees it.
    pub fn of_plan(plan: &Plan, role: Role) -> LoopInfo {
        let settings = plan.settings();
        let mut rig_parameters = Vec::new();
        if let Ok(rig) = serde_json::to_value(&plan.config.rig) {
            numbers("", &rig, &mut rig_parameters);
        }
        LoopInfo {
            name: settings.name.clone(),
            realtime: settings.mode == Mode::Realtime,
            rate_hz: settings.rate_hz,
            dt_s: settings.dt_s(),
            ticks: plan.ticks,
            rig: plan.config.rig.name().to_string(),
            rig_parameters,
            sensor: signals(&plan.layouts.sensor),
            reference: signals(&plan.layouts.reference),
            command: signals(&plan.layouts.command),
            inputs: plan.inputs,
            parameters: plan
                .config
                .user_process(role)
                .map_or(&[][..], |p| &p.parameters[..])
                .iter()
                .enumerate()
                .map(|(index, p)| Signal {
                    name: p.name.clone(),
                    unit: p.spec().unit.to_string(),
                    index,
                })
                .collect(),
        }
    }

    fn find(signals: &[Signal], name: &str) -> Option<usize> {
        signals.iter().position(|s| s.name == name)
    }

    /// The index of sensor signal `name`.
    pub fn sensor_index(&self, name: &str) -> Option<usize> {
        LoopInfo::find(&self.sensor, name)
    }

    pub fn reference_index(&self, name: &str) -> Option<usize> {
        LoopInfo::find(&self.reference, name)
    }

    pub fn command_index(&self, name: &str) -> Option<usize> {
        LoopInfo::find(&self.command, name)
    }

    pub fn parameter_index(&self, name: &str) -> Option<usize> {
        LoopInfo::find(&self.parameters, name)
    }

    /// The rig's number at `path` (`mass_kg`).
    pub fn rig_parameter(&self, path: &str) -> Option<f64> {
        self.rig_parameters
            .iter()
            .find_map(|(p, v)| (p == path).then_some(*v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rigs_parameters_are_found_by_their_path_in_its_section() {
        let plan = Plan::resolve(
            hil_plan::LoopConfig::from_file(&hil_plan::settings::LoopFile::default()).unwrap(),
        )
        .unwrap();
        let info = LoopInfo::of_plan(&plan, Role::Plant);
        assert_eq!(info.rig, "emps");
        assert_eq!(info.rig_parameter("mass_kg"), Some(95.1089));
        assert_eq!(info.rig_parameter("initial_position_m"), Some(0.0));
        assert_eq!(info.rig_parameter("no_such_thing"), None);
        assert_eq!(info.inputs, 1);
        assert_eq!(info.sensor_index("position_m"), Some(0));
    }
}
