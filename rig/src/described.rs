//! A rig described in a file rather than built in: a user's own drive, with the feedback it
//! has (a motor current, a winding temperature beside the position), its rate and its nominal
//! values, bridged and recorded without writing Rust.
//!
//! ```toml
//! [rig]
//! kind = "described"
//! name = "lab-axis"
//! rate_hz = 1000
//! tracked = "position_m"
//! sensor = [
//!   { name = "position_m", unit = "m" },
//!   { name = "motor_current_a", unit = "A" },
//!   { name = "winding_temperature_c", unit = "°C" },
//! ]
//! inputs = [{ name = "vir_v", unit = "V" }]
//!
//! [rig.nominal]
//! mass_kg = 95.1089
//! ```
//!
//! The signals are what the drive sends and takes, in order; controllers bind them by name
//! (a controller's leading command signals must be the inputs). The nominal values are the
//! rig's, by name with the unit as suffix: what a simulated axis behind the signals uses (see
//! `hil_sim::described`) and what identification writes.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::RigError;
use crate::signal::{self, Signal};

/// `[rig] kind = "described"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DescribedRig {
    /// The rig's name in recordings and on the drive link, where the drive must report the
    /// same.
    pub name: String,
    /// The rig's sample rate, used when the loop names none [Hz].
    pub rate_hz: f64,
    /// The sensor signal the tracking error is measured on, against the reference's signal of
    /// the same name.
    pub tracked: String,
    /// The feedback, in the order the drive sends it.
    pub sensor: Vec<Signal>,
    /// The actuator inputs, in the order the drive takes them.
    pub inputs: Vec<Signal>,
    /// Scenario signals the rig takes as exogenous inputs (only a simulation can apply them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbances: Vec<String>,
    /// Nominal values by name, the unit as suffix.
    #[serde(default)]
    pub nominal: BTreeMap<String, f64>,
    /// The controller a loop of this rig runs when it names none (default `cascade`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_controller: Option<String>,
    /// The scenario a loop of this rig runs when it names none (default `emps-train`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_scenario: Option<String>,
}

/// What a simulated axis behind a described rig knows beside its sensors.
pub const TRUTH: [&str; 2] = ["true_position_m", "true_velocity_m_s"];

/// The names of the built-in rigs, which a described rig may not take.
const BUILT_IN: [&str; 3] = ["emps", "emps-lqg", "ells"];

impl DescribedRig {
    pub fn validate(&self) -> Result<(), RigError> {
        let err = |m: String| Err(RigError(m));
        let valid_name = (1..=32).contains(&self.name.len())
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid_name {
            return err(format!(
                "name `{}`: use 1-32 letters, digits, '-' or '_'",
                self.name
            ));
        }
        if BUILT_IN.contains(&self.name.as_str()) {
            return err(format!(
                "name `{}` is a built-in rig's; give the described rig a name of its own",
                self.name
            ));
        }
        if !(self.rate_hz.is_finite() && (1.0..=100_000.0).contains(&self.rate_hz)) {
            return err(format!(
                "rate_hz {}: must be between 1 and 100000",
                self.rate_hz
            ));
        }
        let max = hil_contract::MAX_SIGNALS;
        for (stream, signals) in [("sensor", &self.sensor), ("inputs", &self.inputs)] {
            if signals.is_empty() {
                return err(format!("{stream}: at least one signal"));
            }
            signal::validate(stream, signals, max).map_err(RigError)?;
            if let Some((i, s)) = signals.iter().enumerate().find(|(_, s)| s.unit.is_empty()) {
                return err(format!("{stream}[{i}] `{}`: give its unit", s.name));
            }
        }
        if !self.sensor.iter().any(|s| s.name == self.tracked) {
            return err(format!(
                "tracked `{}` is not a sensor signal (they are: {})",
                self.tracked,
                names(&self.sensor)
            ));
        }
        let disturbances: Vec<Signal> =
            self.disturbances.iter().map(|d| Signal::named(d)).collect();
        signal::validate("disturbances", &disturbances, max).map_err(RigError)?;
        if let Some((name, v)) = self.nominal.iter().find(|(_, v)| !v.is_finite()) {
            return err(format!("nominal.{name} = {v}: must be finite"));
        }
        Ok(())
    }

    /// A nominal value, or `default` when the description gives none.
    pub fn nominal_or(&self, name: &str, default: f64) -> f64 {
        self.nominal.get(name).copied().unwrap_or(default)
    }
}

fn names(signals: &[Signal]) -> String {
    signals
        .iter()
        .map(|s| s.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis() -> DescribedRig {
        toml::from_str(
            r#"
            name = "lab-axis"
            rate_hz = 1000
            tracked = "position_m"
            sensor = [
              { name = "position_m", unit = "m" },
              { name = "motor_current_a", unit = "A" },
              { name = "winding_temperature_c", unit = "°C" },
            ]
            inputs = [{ name = "vir_v", unit = "V" }]
            [nominal]
            mass_kg = 90.0
            "#,
        )
        .unwrap()
    }

    #[test]
    fn a_description_reads_with_its_units() {
        let rig = axis();
        assert!(rig.validate().is_ok());
        assert_eq!(rig.sensor[2].unit, "°C");
        assert_eq!(rig.nominal_or("mass_kg", 1.0), 90.0);
        assert_eq!(rig.nominal_or("coulomb_n", 20.0), 20.0);
        let layout = signal::layout(&rig.sensor);
        assert_eq!(layout.unit(2), "°C");
        assert_eq!(layout.names()[1], "motor_current_a");
    }

    type Spoil = fn(&mut DescribedRig);

    #[test]
    fn mistakes_are_named() {
        let cases: [(Spoil, &str); 6] = [
            (|r| r.tracked = "force_n".into(), "tracked `force_n`"),
            (|r| r.name = "emps".into(), "built-in"),
            (|r| r.rate_hz = 0.0, "rate_hz"),
            (|r| r.sensor[1].unit.clear(), "sensor[1] `motor_current_a`"),
            (|r| r.inputs.clear(), "inputs: at least one"),
            (
                |r| {
                    r.nominal.insert("mass_kg".into(), f64::NAN);
                },
                "nominal.mass_kg",
            ),
        ];
        for (spoil, expected) in cases {
            let mut rig = axis();
            spoil(&mut rig);
            let e = rig.validate().unwrap_err().to_string();
            assert!(e.contains(expected), "{e}");
        }
        assert!(toml::from_str::<DescribedRig>("name = \"x\"\nbogus = 1\n").is_err());
    }
}
