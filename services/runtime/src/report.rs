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
    /// CPU time this process used, user and system, read when the report is written.
    #[serde(default)]
    pub cpu_user_s: f64,
    #[serde(default)]
    pub cpu_system_s: f64,
    /// Context switches of all its threads: it waited (voluntary), or it left the CPU while
    /// runnable (involuntary: preempted, or a yield that let another task run).
    #[serde(default)]
    pub voluntary_switches: u64,
    #[serde(default)]
    pub involuntary_switches: u64,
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
        let mut report = self.clone();
        (report.cpu_user_s, report.cpu_system_s) = cpu_seconds();
        (report.voluntary_switches, report.involuntary_switches) =
            crate::host_load::context_switches();
        let json = serde_json::to_vec_pretty(&report).map_err(std::io::Error::other)?;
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

/// User and system CPU seconds of this process so far.
pub fn cpu_seconds() -> (f64, f64) {
    // SAFETY: getrusage fills the struct we pass; RUSAGE_SELF always exists.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (secs(usage.ru_utime), secs(usage.ru_stime))
}

/// A publisher's progress on the status stream, about ten times a second: a look from outside
/// (`hil status`) sees the stream advance without subscribing to it. The clock is read only
/// every 64 ticks, and only to pace the reports.
pub struct ProgressReports {
    status: hil_transport::Outbox<hil_contract::StatusSample>,
    stream: hil_contract::Stream,
    last_ns: u64,
}

impl ProgressReports {
    pub fn new(
        node: &hil_transport::LoopNode,
        stream: hil_contract::Stream,
    ) -> Result<Self, hil_transport::IpcError> {
        Ok(ProgressReports {
            status: node.outbox::<hil_contract::StatusSample>(false)?,
            stream,
            last_ns: 0,
        })
    }

    /// After a send: reports `sent` and `backpressure_events` when 100 ms have passed.
    pub fn sent(
        &mut self,
        sent: u64,
        backpressure_events: u64,
    ) -> Result<(), hil_transport::IpcError> {
        if sent % 64 != 1 {
            return Ok(());
        }
        let now = hil_transport::clock::now_ns();
        if now.saturating_sub(self.last_ns) < 100_000_000 {
            return Ok(());
        }
        self.last_ns = now;
        let report = hil_contract::sample::StatusReport::Publisher {
            stream: self.stream,
            sent: sent as f64,
            backpressure_events: backpressure_events as f64,
        };
        self.status
            .send(hil_contract::Frame::new(0, 0, &report.values()))
    }
}
