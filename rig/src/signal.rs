//! A rig's signals: what each stream carries, by name, with the unit a reader expects.
//!
//! A built-in rig names its signals with the unit as suffix (`position_m`, `tacho_v`) and the
//! unit follows from it; a rig described in a file gives each unit explicitly, so that a
//! drive's `winding_temperature_c` reads as °C in every plot.

use hil_contract::Layout;
use serde::{Deserialize, Serialize};

/// One signal of a stream.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signal {
    pub name: String,
    pub unit: String,
}

impl Signal {
    /// A signal whose unit is its name's suffix.
    pub fn named(name: &str) -> Signal {
        Signal {
            name: name.to_string(),
            unit: unit_of(name).to_string(),
        }
    }
}

/// The signals of a list of names, each with its suffix's unit.
pub fn named(names: &[&str]) -> Vec<Signal> {
    names.iter().map(|n| Signal::named(n)).collect()
}

/// The stream layout of these signals, with their units.
pub fn layout(signals: &[Signal]) -> Layout {
    Layout::with_units(signals.iter().map(|s| (s.name.clone(), s.unit.clone())))
}

/// The unit a signal's name ends with ("" when none).
pub fn unit_of(name: &str) -> &'static str {
    hil_contract::layout::unit_of(name)
}

/// Checks a list of signals a user wrote: names usable as MCAP fields and Rerun entities, no
/// duplicates, at most `max` of them.
pub fn validate(stream: &str, signals: &[Signal], max: usize) -> Result<(), String> {
    if signals.len() > max {
        return Err(format!(
            "{stream}: {} signals, at most {max}",
            signals.len()
        ));
    }
    for (i, s) in signals.iter().enumerate() {
        let valid = !s.name.is_empty()
            && s.name.len() <= 64
            && s.name.starts_with(|c: char| c.is_ascii_lowercase())
            && s.name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !valid {
            return Err(format!(
                "{stream}[{i}].name `{}`: use 1-64 lower-case letters, digits or '_', starting with a letter",
                s.name
            ));
        }
        if signals[..i].iter().any(|t| t.name == s.name) {
            return Err(format!("{stream}: `{}` appears twice", s.name));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_follow_the_longest_suffix() {
        assert_eq!(unit_of("velocity_m_s"), "m/s");
        assert_eq!(unit_of("acceleration_m_s2"), "m/s²");
        assert_eq!(unit_of("position_m"), "m");
        assert_eq!(unit_of("friction_nm"), "N·m");
        assert_eq!(unit_of("zeta_hat"), "");
    }

    #[test]
    fn bad_names_are_refused_with_their_place() {
        let ok = named(&["position_m", "current_a"]);
        assert!(validate("sensor", &ok, 16).is_ok());
        let bad = vec![Signal::named("position_m"), Signal::named("Position m")];
        assert!(
            validate("sensor", &bad, 16)
                .unwrap_err()
                .contains("sensor[1].name")
        );
        let twice = named(&["position_m", "position_m"]);
        assert!(
            validate("sensor", &twice, 16)
                .unwrap_err()
                .contains("twice")
        );
        assert!(
            validate("sensor", &ok, 1)
                .unwrap_err()
                .contains("at most 1")
        );
    }
}
