//! What each process counted, written as JSON when it ends; `hil up` merges these into the
//! loop's summary and a process started by hand prints it.

use std::collections::BTreeMap;
use std::path::Path;

use hil_contract::{Role, Stream};
use hil_plan::metrics::Tracking;
use hil_transport::clock::RealtimeGrant;
use serde::{Deserialize, Serialize};

use crate::stats::Percentiles;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcessReport {
    /// The node name of the process's role (`plant`, `ctrl`, …; a drive bridge is `plant`).
    pub process: String,
    pub pid: u32,
    /// Samples published per stream, end markers not counted.
    pub published: BTreeMap<Stream, u64>,
    /// Samples received per stream, end markers not counted.
    pub received: BTreeMap<Stream, u64>,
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
    /// What only this kind of process reports.
    pub details: Details,
}

/// The figures of one kind of process, one struct each, written and read by the same types:
/// a field renamed on one side fails to compile on the other.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Details {
    /// Counts only (the controller, the reference generator).
    #[default]
    Counts,
    ClockMaster(Box<ClockMasterReport>),
    Logger(Box<LoggerReport>),
    Viewer(ViewerReport),
    /// A gateway's report, whose type is the gateway crate's (above this one).
    Gateway(serde_json::Value),
}

/// The clock master's run: the plant, or the drive bridge in its place.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ClockMasterReport {
    /// Ticks completed.
    pub ticks: u64,
    pub wall_s: f64,
    pub stopped_by_signal: bool,
    pub quick_stop: bool,
    /// The tick a peer left unanswered when the loop was stopped inside it.
    pub abandoned_tick: Option<u64>,
    pub error: Option<String>,
    pub late_commands: u64,
    pub sensor_to_command_ns: Percentiles,
    pub realtime: Option<RealtimeGrant>,
    /// Of the deadline misses, those the host's steal explains, those of a clock master held
    /// off, and the loop's own (`host_load`).
    pub misses_steal: Option<u64>,
    pub misses_held_off: Option<u64>,
    pub misses_loop: u64,
    pub host_steal_ms: Option<u64>,
    /// The side's own figures.
    pub side: SideReport,
}

/// What the side in the plant's place counted.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SideReport {
    pub deadline_misses: u64,
    /// How late the tick's pace came: the clock master's wake-up, or a drive's feedback.
    pub wake_lateness_ns: Percentiles,
    /// With a drive: the link's counts, as the bridge's link keeps them.
    pub link: Option<serde_json::Value>,
}

/// The logger's recording.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LoggerReport {
    pub mcap: String,
    /// Ticks of the loop.
    pub ticks: u64,
    /// The first tick this logger wrote (a logger in a dead one's place starts later).
    pub first_tick: Option<u64>,
    /// The recording this one continues.
    pub continues: Option<String>,
    pub whole_ticks_written: u64,
    /// Messages written per stream.
    pub written: BTreeMap<Stream, u64>,
    pub unpaired_written: u64,
    pub stopped_by_signal: bool,
    /// How the recording ended, as its `hil.end` says.
    pub ended: String,
    /// Samples the logger rejected, each named.
    pub rejected: Vec<String>,
    pub tracking: Tracking,
}

/// The viewer bridge's stream to Rerun.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ViewerReport {
    pub rrd: Option<String>,
    pub viewer: Option<String>,
    pub ticks_sent: u64,
    pub unpaired_sent: u64,
    pub stopped_by_signal: bool,
}

impl ProcessReport {
    pub fn new(role: Role, details: Details) -> Self {
        ProcessReport {
            process: role.node_name().to_string(),
            pid: std::process::id(),
            details,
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
