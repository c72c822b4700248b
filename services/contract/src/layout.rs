//! Names of the signals in a stream, with their units. The rig (or the controller, or the
//! scenario) declares them; consumers bind to signals by name once, at start-up, so that a
//! drive bridge and a simulated plant are interchangeable as long as they publish the same
//! names. A name carries its unit as suffix (`position_m`, `vir_v`) unless the rig's
//! description gives the unit explicitly.

use serde::Serialize;

/// Signal names and their units.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Layout {
    names: Vec<String>,
    units: Vec<String>,
}

/// Name suffixes and their units, longest first where one ends another (`_m_s` before `_m`).
const UNITS: [(&str, &str); 12] = [
    ("_m_s2", "m/s²"),
    ("_m_s", "m/s"),
    ("_rad_s", "rad/s"),
    ("_rad", "rad"),
    ("_nm", "N·m"),
    ("_us", "µs"),
    ("_ms", "ms"),
    ("_m", "m"),
    ("_n", "N"),
    ("_v", "V"),
    ("_a", "A"),
    ("_deg", "°"),
];

/// The unit a signal's name ends with ("" when none).
pub fn unit_of(name: &str) -> &'static str {
    UNITS
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map_or("", |(_, u)| u)
}

#[derive(Debug, thiserror::Error)]
#[error("the {stream} stream has no signal `{name}` (it has: {available})")]
pub struct MissingSignal {
    pub stream: String,
    pub name: String,
    pub available: String,
}

impl Layout {
    /// Signals whose units are their names' suffixes.
    pub fn new<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        debug_assert!(names.len() <= crate::MAX_SIGNALS);
        let units = names.iter().map(|n| unit_of(n).to_string()).collect();
        Layout { names, units }
    }

    /// Signals with the units their description gives.
    pub fn with_units(signals: impl IntoIterator<Item = (String, String)>) -> Self {
        let (names, units): (Vec<String>, Vec<String>) = signals.into_iter().unzip();
        debug_assert!(names.len() <= crate::MAX_SIGNALS);
        Layout { names, units }
    }

    /// The unit of signal `i` ("" when it has none).
    pub fn unit(&self, i: usize) -> &str {
        self.units.get(i).map_or("", String::as_str)
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn position(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The index of a signal that a consumer cannot do without.
    pub fn require(&self, stream: &str, name: &str) -> Result<usize, MissingSignal> {
        self.position(name).ok_or_else(|| MissingSignal {
            stream: stream.to_string(),
            name: name.to_string(),
            available: self.names.join(", "),
        })
    }
}
