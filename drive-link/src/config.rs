//! `[drive]`: how the bridge reaches its drive and what it does when the drive faults. The
//! section's presence makes a loop's plant a drive behind the bridge instead of a model.

use serde::{Deserialize, Serialize};

use crate::cia402::OperatingMode;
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

/// How an EtherCAT drive's cycle is kept (0x1C32:01).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SyncMode {
    /// SM-synchronous: each output image is one drive cycle (lockstep or real time).
    #[default]
    Sm,
    /// Distributed clocks: the drive's cycle is its SYNC0 pulse at the loop's period, and the
    /// bridge's tick is aligned to it (real time only).
    Dc,
}

/// The data type of a drive object a signal travels in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectType {
    I16,
    I32,
    U16,
    U32,
    F64,
}

impl ObjectType {
    pub fn bits(self) -> u8 {
        match self {
            ObjectType::I16 | ObjectType::U16 => 16,
            ObjectType::I32 | ObjectType::U32 => 32,
            ObjectType::F64 => 64,
        }
    }

    /// The SI value `raw × scale` of the object's little-endian bytes.
    pub fn decode(self, bytes: &[u8], scale: f64) -> f64 {
        let b = |n: usize| bytes.get(..n).unwrap_or(&[0; 8][..n]);
        let raw = match self {
            ObjectType::I16 => f64::from(i16::from_le_bytes(b(2).try_into().unwrap_or([0; 2]))),
            ObjectType::U16 => f64::from(u16::from_le_bytes(b(2).try_into().unwrap_or([0; 2]))),
            ObjectType::I32 => f64::from(i32::from_le_bytes(b(4).try_into().unwrap_or([0; 4]))),
            ObjectType::U32 => f64::from(u32::from_le_bytes(b(4).try_into().unwrap_or([0; 4]))),
            ObjectType::F64 => f64::from_le_bytes(b(8).try_into().unwrap_or([0; 8])),
        };
        raw * scale
    }

    /// The object's bytes for SI value `value`: `value / scale`, rounded and saturated to the
    /// type's range (a REAL64 carries it exactly).
    pub fn encode(self, value: f64, scale: f64) -> Vec<u8> {
        let raw = value / scale;
        let int = |lo: f64, hi: f64| raw.round().clamp(lo, hi);
        match self {
            ObjectType::I16 => (int(-32768.0, 32767.0) as i16).to_le_bytes().to_vec(),
            ObjectType::U16 => (int(0.0, 65535.0) as u16).to_le_bytes().to_vec(),
            ObjectType::I32 => (int(-2147483648.0, 2147483647.0) as i32)
                .to_le_bytes()
                .to_vec(),
            ObjectType::U32 => (int(0.0, 4294967295.0) as u32).to_le_bytes().to_vec(),
            ObjectType::F64 => raw.to_le_bytes().to_vec(),
        }
    }
}

/// Which drive object carries one of the rig's signals, and its scale: SI value = raw × scale
/// (e.g. position actual 0x6064 in counts of 1 µm: `scale = 1e-6`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectMap {
    pub signal: String,
    /// `0xINDEX:SUB`, e.g. `0x6064:00`.
    pub object: String,
    #[serde(rename = "type")]
    pub kind: ObjectType,
    #[serde(default = "unit_scale")]
    pub scale: f64,
}

fn unit_scale() -> f64 {
    1.0
}

impl ObjectMap {
    /// Index and subindex.
    pub fn address(&self) -> Result<(u16, u8), String> {
        let bad = || {
            format!(
                "[drive] object `{}` of {}: expected 0xINDEX:SUB, e.g. 0x6064:00",
                self.object, self.signal
            )
        };
        let (index, sub) = self.object.split_once(':').ok_or_else(bad)?;
        let hex = |t: &str| {
            t.strip_prefix("0x")
                .or_else(|| t.strip_prefix("0X"))
                .unwrap_or(t)
                .to_string()
        };
        let index = u16::from_str_radix(&hex(index), 16).map_err(|_| bad())?;
        let sub = u8::from_str_radix(&hex(sub), 16).map_err(|_| bad())?;
        Ok((index, sub))
    }

    fn validate(&self) -> Result<(), String> {
        self.address()?;
        if !(self.scale.is_finite() && self.scale != 0.0) {
            return Err(format!(
                "[drive] scale {} of {}: must be finite and not 0",
                self.scale, self.signal
            ));
        }
        Ok(())
    }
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
    /// EtherCAT: the standard objects that carry the rig's sensor signals
    /// (`[[drive.sensor]]`); a signal not listed travels in its rig's standard object.
    pub sensor: Vec<ObjectMap>,
    /// EtherCAT: the standard objects that carry the rig's inputs (`[[drive.inputs]]`).
    pub inputs: Vec<ObjectMap>,
    /// EtherCAT: SM-synchronous (`"sm"`) or on distributed clocks' SYNC0 (`"dc"`).
    pub sync: SyncMode,
    /// EtherCAT: the drive's cyclic synchronous mode (`"cst"`, `"csv"`, `"csp"`).
    pub mode: OperatingMode,
    /// EtherCAT: the drive's ESI file (ETG.2000 XML, from its vendor), whose PDOs the bridge
    /// chooses from; relative to where `hil up` runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub esi: Option<String>,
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
            sensor: Vec::new(),
            inputs: Vec::new(),
            sync: SyncMode::Sm,
            mode: OperatingMode::Cst,
            esi: None,
        }
    }
}

impl DriveConfig {
    /// The mode as the file spells it.
    pub fn mode_name(&self) -> &'static str {
        match self.mode {
            OperatingMode::Cst => "cst",
            OperatingMode::Csv => "csv",
            OperatingMode::Csp => "csp",
        }
    }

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
        for map in self.sensor.iter().chain(&self.inputs) {
            map.validate()?;
        }
        let maps_objects = !(self.sensor.is_empty() && self.inputs.is_empty())
            || self.sync == SyncMode::Dc
            || self.esi.is_some();
        let ethercat = matches!(url, DriveUrl::Ethercat { .. });
        if maps_objects && !ethercat {
            return Err(format!(
                "[drive] sensor/inputs objects, sync, esi: only an EtherCAT drive maps objects, has distributed clocks and an ESI file, {url} is not one"
            ));
        }
        // The link's frame carries the rig's own inputs: a drive behind it runs in torque.
        if self.mode != OperatingMode::Cst && !ethercat {
            return Err(format!(
                "[drive] mode = \"{}\": {url} carries the rig's own inputs (cst); set points go to an EtherCAT drive",
                self.mode_name()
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
pub const ETHERCAT_TIMING_SIGNALS: [&str; 15] = [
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
    "sync0_phase_us",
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

    #[test]
    fn objects_scale_to_si_units_rounded_and_saturated() {
        // 0.1 µm counts: 12.34567 mm is 123 456.7 counts, stored as 123 457.
        let bytes = ObjectType::I32.encode(0.01234567, 1e-7);
        assert_eq!(bytes, 123_457i32.to_le_bytes());
        let back = ObjectType::I32.decode(&bytes, 1e-7);
        assert!((back - 0.0123457).abs() < 1e-15, "{back}");
        assert_eq!(
            ObjectType::I16.encode(40.0, 0.001),
            32767i16.to_le_bytes(),
            "saturated"
        );
        assert_eq!(ObjectType::U16.encode(-1.0, 1.0), 0u16.to_le_bytes());
        assert_eq!(
            ObjectType::I16.decode(&(-1000i16).to_le_bytes(), 0.001),
            -1.0
        );
        let exact = 0.1 + 0.2;
        assert_eq!(
            ObjectType::F64.decode(&ObjectType::F64.encode(exact, 1.0), 1.0),
            exact
        );
        assert_eq!(
            ObjectType::U32.decode(&[1], 1.0),
            0.0,
            "short bytes read as 0"
        );
    }

    #[test]
    fn object_maps_name_what_is_wrong() {
        let map = |object: &str, scale: f64| ObjectMap {
            signal: "position_m".into(),
            object: object.into(),
            kind: ObjectType::I32,
            scale,
        };
        assert_eq!(map("0x6064:00", 1e-7).address(), Ok((0x6064, 0)));
        assert_eq!(map("6041:1A", 1.0).address(), Ok((0x6041, 0x1A)));
        for (m, says) in [
            (map("0x6064", 1.0), "expected 0xINDEX:SUB"),
            (map("0x6064:100", 1.0), "expected 0xINDEX:SUB"),
            (map("0x6064:00", 0.0), "scale 0 of position_m"),
        ] {
            let e = m.validate().unwrap_err();
            assert!(e.contains(says), "{e}");
        }
        let udp = DriveConfig {
            url: "udp://127.0.0.1:7700".into(),
            sensor: vec![map("0x6064:00", 1e-7)],
            ..Default::default()
        };
        assert!(
            udp.validate()
                .unwrap_err()
                .contains("only an EtherCAT drive maps objects")
        );
        let ecat = DriveConfig {
            url: "ethercat://eth1".into(),
            ..udp
        };
        assert!(ecat.validate().is_ok());
        assert_eq!(ecat.timing_signals()[0], "cycle_late_us");
    }
}
