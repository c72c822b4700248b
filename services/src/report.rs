//! What each process counted, written as JSON when it ends; `hil up` merges these into the
//! loop's summary and a process started by hand prints it.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcessReport {
    pub process: String,
    pub pid: u32,
    /// Samples published per stream, end markers not counted.
    pub published: BTreeMap<String, u64>,
    /// Samples received per stream, end markers not counted.
    pub received: BTreeMap<String, u64>,
    /// Sends that found a subscriber's buffer full and waited for it.
    pub backpressure_events: u64,
    /// Role-specific figures (timing distributions, tracking metrics).
    #[serde(default)]
    pub details: serde_json::Value,
}

impl ProcessReport {
    pub fn new(process: &str) -> Self {
        ProcessReport {
            process: process.to_string(),
            pid: std::process::id(),
            ..Default::default()
        }
    }

    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let json = serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?;
        // Written whole to a temporary name and renamed, so a reader never sees half a report.
        let tmp = path.with_extension("json.part");
        std::fs::write(&tmp, json)?;
        std::fs::rename(tmp, path)
    }

    pub fn read(path: &Path) -> std::io::Result<Self> {
        let text = std::fs::read(path)?;
        serde_json::from_slice(&text).map_err(std::io::Error::other)
    }
}
