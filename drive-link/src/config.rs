//! `[drive]`: how the bridge reaches its drive and what it does when the drive faults. The
//! section's presence makes a loop's plant a drive behind the bridge instead of a model.

use serde::{Deserialize, Serialize};

use crate::transport::DriveUrl;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnFault {
    /// End the loop with an error naming the fault; the recording stays complete.
    #[default]
    Stop,
    /// Reset the fault, re-enable the drive and go on; every fault is counted and recorded.
    Recover,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    /// `udp://HOST:PORT` of the drive, or `ethercat://IFACE` of its bus.
    pub url: String,
    /// The drive faults after this many cycles without a command; the bridge calls the link
    /// silent after as many cycles without feedback. 100 at 1 kHz is the 100 ms of an
    /// EtherCAT slave's default process-data watchdog.
    pub watchdog_cycles: u32,
    pub on_fault: OnFault,
    /// Lockstep: a command whose feedback has not come after this long is sent again.
    pub resend_ms: f64,
    /// How long the drive may take to answer at start-up, and a silent link to come back.
    pub timeout_s: f64,
    /// A feedback frame later than this fraction of a cycle after its expected arrival is late.
    pub late_fraction: f64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            url: String::new(),
            watchdog_cycles: 100,
            on_fault: OnFault::Stop,
            resend_ms: 5.0,
            timeout_s: 2.0,
            late_fraction: 0.5,
        }
    }
}

impl DriveConfig {
    pub fn validate(&self) -> Result<DriveUrl, String> {
        if self.url.is_empty() {
            return Err(
                "[drive] url: missing (e.g. udp://192.168.1.50:7700 or ethercat://eth1)"
                    .to_string(),
            );
        }
        let url = DriveUrl::parse(&self.url).map_err(|e| format!("[drive] url: {e}"))?;
        if !(2..=10_000).contains(&self.watchdog_cycles) {
            return Err(format!(
                "[drive] watchdog_cycles {}: must be between 2 and 10000",
                self.watchdog_cycles
            ));
        }
        if !(self.resend_ms.is_finite() && self.resend_ms >= 0.1) {
            return Err(format!(
                "[drive] resend_ms {}: must be at least 0.1",
                self.resend_ms
            ));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 3600.0) {
            return Err(format!(
                "[drive] timeout_s {}: must be in (0, 3600]",
                self.timeout_s
            ));
        }
        if !(self.late_fraction > 0.0 && self.late_fraction <= 1.0) {
            return Err(format!(
                "[drive] late_fraction {}: must be in (0, 1]",
                self.late_fraction
            ));
        }
        Ok(url)
    }
}

/// Signals of the timing stream of a loop whose plant is a drive: per tick, how the link and
/// the drive did. Cumulative counts end in `_total`.
pub const LINK_TIMING_SIGNALS: [&str; 14] = [
    "feedback_late_us",
    "latency_us",
    "deadline_missed",
    "applied_command_tick",
    "rtt_us",
    "statusword",
    "error_code",
    "feedback_held",
    "held_total",
    "duplicated_total",
    "reordered_total",
    "late_total",
    "drive_late_total",
    "retransmissions_total",
];

/// Signals of the timing stream of a loop whose drive is on an EtherCAT bus: per tick, how the
/// bus and the drive did. Cumulative counts end in `_total`.
pub const ETHERCAT_TIMING_SIGNALS: [&str; 14] = [
    "cycle_late_us",
    "latency_us",
    "deadline_missed",
    "applied_command_tick",
    "rtt_us",
    "statusword",
    "error_code",
    "feedback_held",
    "held_total",
    "timeouts_total",
    "late_replies_total",
    "wkc_errors_total",
    "retransmissions_total",
    "drive_cycle",
];

impl DriveConfig {
    /// The timing stream's signals for this drive's link.
    pub fn timing_signals(&self) -> &'static [&'static str] {
        match DriveUrl::parse(&self.url) {
            Ok(DriveUrl::Ethercat { .. }) => &ETHERCAT_TIMING_SIGNALS,
            _ => &LINK_TIMING_SIGNALS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_name_their_field() {
        let ok = DriveConfig {
            url: "udp://127.0.0.1:7700".into(),
            ..Default::default()
        };
        assert!(ok.validate().is_ok());
        for (c, field) in [
            (DriveConfig::default(), "url"),
            (
                DriveConfig {
                    watchdog_cycles: 1,
                    ..ok.clone()
                },
                "watchdog_cycles",
            ),
            (
                DriveConfig {
                    resend_ms: f64::NAN,
                    ..ok.clone()
                },
                "resend_ms",
            ),
            (
                DriveConfig {
                    late_fraction: 0.0,
                    ..ok.clone()
                },
                "late_fraction",
            ),
        ] {
            let e = c.validate().unwrap_err();
            assert!(e.contains(field), "{e}");
        }
    }
}
