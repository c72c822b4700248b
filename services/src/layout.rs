//! Names of the signals in a stream. The model that produces a stream declares them; consumers
//! bind to signals by name once, at start-up, so that a drive bridge and a simulated plant are
//! interchangeable as long as they publish the same names.

use serde::Serialize;

/// Signal names, each with its unit as suffix (`position_m`, `vir_V`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Layout {
    names: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
#[error("the {stream} stream has no signal `{name}` (it has: {available})")]
pub struct MissingSignal {
    pub stream: String,
    pub name: String,
    pub available: String,
}

impl Layout {
    pub fn new<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        debug_assert!(names.len() <= crate::MAX_SIGNALS);
        Layout { names }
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
