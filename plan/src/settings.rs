//! The loop's configuration: one TOML file with a section per concern, and the command-line
//! flags that every process of a loop shares. CLI flags override the file.
//!
//! Each section belongs to the crate that owns the concept: `[loop]` is read here, `[rig]` by
//! the rig crate, `[controller]` by the controller crate, `[scenario]` by the scenario crate.
//! Every process of a loop is started with the same file and flags and reads what it needs.

use std::path::{Path, PathBuf};

use hil_contract::sizing::{DRAIN_BUFFER, Retention};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every tick waits for every process: as fast as they allow, bit-identical to `hil run`.
    #[default]
    Lockstep,
    /// The plant paces ticks on the monotonic clock; late commands are counted and held.
    Realtime,
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        })
    }
}

/// `[loop]`: what every process of the loop must agree on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopSettings {
    /// Loop name: the services are `hil/<name>/<stream>`, so loops with other names never meet.
    pub name: String,
    pub mode: Mode,
    /// Tick rate; the sample time is `1 / rate_hz`.
    pub rate_hz: f64,
    /// Number of ticks to run; when absent, `duration_s` or the scenario's own length decides.
    pub ticks: Option<u64>,
    pub duration_s: Option<f64>,
    /// Seed of every random source in the models (sensor noise), for repeatable runs.
    pub seed: u64,
    /// Real-time mode: a command must arrive within this fraction of the period after the
    /// sensor sample, or the plant holds the previous command for that tick.
    pub deadline_fraction: f64,
    /// The publishers retain what they sent so that `hil up` can put a logger in a dead one's
    /// place; off, a loop takes about 52 MB of shared memory instead of 119 MB, and a logger
    /// that dies ends the loop. Not part of what the loop computes: recorded only when off.
    #[serde(skip_serializing_if = "is_true")]
    pub logger_restart: bool,
    /// How far ahead of the loop the reference generator publishes [s] (default: a quarter
    /// second, at least 1024 ticks). Shorter, a `hil set ref.…` takes effect sooner; too short
    /// for this machine, and a generator held off its core lets the loop overtake it, which
    /// ends the loop ("the reference generator fell behind the loop's clock").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_lookahead_s: Option<f64>,
}

fn is_true(b: &bool) -> bool {
    *b
}

impl Default for LoopSettings {
    fn default() -> Self {
        LoopSettings {
            name: "main".to_string(),
            mode: Mode::Lockstep,
            rate_hz: 1000.0,
            ticks: None,
            duration_s: None,
            seed: 1,
            deadline_fraction: 0.8,
            logger_restart: true,
            reference_lookahead_s: None,
        }
    }
}

impl LoopSettings {
    pub fn dt_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    pub fn retention(&self) -> Retention {
        if self.logger_restart {
            Retention::ForLoggerRestart
        } else {
            Retention::Off
        }
    }

    /// Ticks the reference generator publishes ahead of the last sensor tick it has seen: at
    /// most half a subscriber's buffer, so that the loop's consumers always have room for them.
    pub fn reference_lookahead_ticks(&self) -> u64 {
        let most = DRAIN_BUFFER as u64 / 2;
        match self.reference_lookahead_s {
            Some(s) => ((s * self.rate_hz).ceil() as u64).clamp(1, most),
            None => ((self.rate_hz / 4.0).ceil() as u64).clamp(1024, most),
        }
    }

    pub fn dt_s(&self) -> f64 {
        self.dt_ns() as f64 * 1e-9
    }

    /// Ticks to run, given the scenario's own length when the loop settings name none.
    pub fn resolve_ticks(&self, scenario_ticks: Option<u64>) -> Option<u64> {
        self.ticks
            .or_else(|| self.duration_s.map(|d| (d * self.rate_hz).round() as u64))
            .or(scenario_ticks)
    }

    fn validate(&self) -> Result<(), String> {
        if !valid_loop_name(&self.name) {
            return Err(format!(
                "loop.name `{}`: use 1-32 letters, digits, '-' or '_'",
                self.name
            ));
        }
        if !(self.rate_hz.is_finite() && (1.0..=100_000.0).contains(&self.rate_hz)) {
            return Err(format!(
                "loop.rate_hz {}: must be between 1 and 100000",
                self.rate_hz
            ));
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return Err(format!("loop.duration_s {d}: must be positive"));
        }
        if self.ticks == Some(0) {
            return Err("loop.ticks 0: must be at least 1".to_string());
        }
        if let Some(s) = self.reference_lookahead_s
            && !(s.is_finite() && s > 0.0)
        {
            return Err(format!("loop.reference_lookahead_s {s}: must be positive"));
        }
        if !(self.deadline_fraction > 0.0 && self.deadline_fraction <= 1.0) {
            return Err(format!(
                "loop.deadline_fraction {}: must be in (0, 1]",
                self.deadline_fraction
            ));
        }
        Ok(())
    }
}

pub fn valid_loop_name(name: &str) -> bool {
    (1..=32).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The whole file, with the model sections kept raw for their owners to read.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopFile {
    #[serde(rename = "loop", default)]
    pub settings: LoopSettings,
    #[serde(default)]
    pub rig: toml::Table,
    #[serde(default)]
    pub controller: toml::Table,
    #[serde(default)]
    pub scenario: toml::Table,
    /// Present when a drive stands in for the plant (read by the drive link crate).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub drive: toml::Table,
    /// The `[drive]` on a bus that the rig's model stands for, set by `hil up --plant sim`
    /// from the file's `[drive]` (read by the plan).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub simulated_drive: toml::Table,
    /// Present when a program of the user's stands in the plant's place (read by the plan).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub plant: toml::Table,
    /// Present when the loop spans machines: where each process runs (read by the plan).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub hosts: toml::Table,
    /// How the gateways of a loop across machines talk (read by the plan).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub gateway: toml::Table,
    /// Parameter changes at given ticks (`[[schedule]]`, read by the plan).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<toml::Table>,
    /// Whether the file or a flag set `rate_hz`; when not, the rig's own rate applies.
    #[serde(skip)]
    pub rate_given: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}")]
    Parse {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}: {message}")]
    Invalid { file: String, message: String },
}

/// Flags shared by every process of a loop and by `hil run` / `hil up`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LoopArgs {
    /// Loop configuration file (TOML with [loop], [rig], [controller], [scenario]).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Loop name; processes of one loop find each other by it.
    #[arg(long = "loop", value_name = "NAME")]
    pub loop_name: Option<String>,
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Tick rate in Hz.
    #[arg(long, value_name = "HZ")]
    pub rate_hz: Option<f64>,
    /// Stop after this many ticks.
    #[arg(long, value_name = "N", conflicts_with = "duration")]
    pub ticks: Option<u64>,
    /// Stop after this many seconds of loop time.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Seed of the models' random sources.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Rig (plant model and its parameters), e.g. `emps`.
    #[arg(long, value_name = "NAME")]
    pub rig: Option<String>,
    /// Controller, e.g. `cascade`.
    #[arg(long, value_name = "NAME")]
    pub controller: Option<String>,
    /// Scenario (reference and disturbances), e.g. `emps-train`, `emps-pulses`, `p2p`.
    #[arg(long, value_name = "NAME")]
    pub scenario: Option<String>,
}

impl LoopArgs {
    /// Reads the file (if any), applies the flags, and validates `[loop]`. A flag that names a
    /// rig, controller or scenario other than the file's replaces that whole section.
    pub fn load(&self) -> Result<LoopFile, ConfigError> {
        let (mut file, source) = match &self.config {
            Some(path) => (read_loop_file(path)?, path.display().to_string()),
            None => (LoopFile::default(), "command line".to_string()),
        };
        let s = &mut file.settings;
        if let Some(v) = &self.loop_name {
            s.name = v.clone();
        }
        if let Some(v) = self.mode {
            s.mode = v;
        }
        if let Some(v) = self.rate_hz {
            s.rate_hz = v;
            file.rate_given = true;
        }
        if let Some(v) = self.ticks {
            s.ticks = Some(v);
            s.duration_s = None;
        }
        if let Some(v) = self.duration {
            s.duration_s = Some(v);
            s.ticks = None;
        }
        if let Some(v) = self.seed {
            s.seed = v;
        }
        override_kind(&mut file.rig, self.rig.as_deref());
        override_kind(&mut file.controller, self.controller.as_deref());
        override_kind(&mut file.scenario, self.scenario.as_deref());
        file.settings
            .validate()
            .map_err(|message| ConfigError::Invalid {
                file: source,
                message,
            })?;
        Ok(file)
    }
}

fn override_kind(section: &mut toml::Table, kind: Option<&str>) {
    let Some(kind) = kind else { return };
    if section.get("kind").and_then(|v| v.as_str()) != Some(kind) {
        section.clear();
        section.insert("kind".to_string(), toml::Value::String(kind.to_string()));
    }
}

pub fn read_loop_file(path: &Path) -> Result<LoopFile, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: file.clone(),
        source,
    })?;
    let mut loop_file: LoopFile = parse_toml(&text, &file)?;
    anchor_processes(&mut loop_file, path);
    loop_file.rate_given = text
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| t.get("loop")?.get("rate_hz").cloned())
        .is_some();
    Ok(loop_file)
}

/// A program of the user's (`kind = "process"`) runs in a directory relative to its loop file,
/// wherever `hil up` was started: the directory is made absolute here, so that the resolved
/// configuration `hil up` writes into the run directory still finds it.
fn anchor_processes(file: &mut LoopFile, path: &Path) {
    let base = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let base = std::fs::canonicalize(base).unwrap_or_else(|_| base.to_path_buf());
    for section in [&mut file.controller, &mut file.scenario, &mut file.plant] {
        if section.get("kind").and_then(|k| k.as_str()) != Some("process") {
            continue;
        }
        let cwd = section.get("cwd").and_then(|c| c.as_str()).unwrap_or(".");
        let anchored = base.join(cwd);
        let anchored = std::fs::canonicalize(&anchored).unwrap_or(anchored);
        section.insert(
            "cwd".into(),
            toml::Value::String(anchored.display().to_string()),
        );
    }
}

/// Parses TOML into `T`, turning the parser's multi-line report into `file:line: message`.
pub fn parse_toml<T: DeserializeOwned>(text: &str, file: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|span| text[..span.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(0);
        ConfigError::Parse {
            file: file.to_string(),
            line,
            message: e.message().trim().to_string(),
        }
    })
}

/// Reads a model section (`[rig]`, `[controller]`, `[scenario]`) into its owner's type, a
/// `#[serde(tag = "kind")]` enum. `default_kind` applies when the section names none.
pub fn read_section<T: DeserializeOwned>(
    section: &toml::Table,
    name: &str,
    default_kind: &str,
) -> Result<T, ConfigError> {
    let mut table = section.clone();
    table
        .entry("kind")
        .or_insert_with(|| toml::Value::String(default_kind.to_string()));
    T::deserialize(toml::Value::Table(table)).map_err(|e| ConfigError::Invalid {
        file: format!("[{name}]"),
        message: e.message().trim().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_lookahead_is_a_span_of_time_within_half_a_buffer() {
        let at = |rate_hz: f64, s: Option<f64>| LoopSettings {
            rate_hz,
            reference_lookahead_s: s,
            ..LoopSettings::default()
        };
        // A quarter second, at least 1024 ticks, at most 4096 (half of 8192).
        assert_eq!(at(1000.0, None).reference_lookahead_ticks(), 1024);
        assert_eq!(at(10_000.0, None).reference_lookahead_ticks(), 2500);
        assert_eq!(at(40_000.0, None).reference_lookahead_ticks(), 4096);
        assert_eq!(at(1000.0, Some(0.2)).reference_lookahead_ticks(), 200);
        assert_eq!(at(1000.0, Some(1e-6)).reference_lookahead_ticks(), 1);
        assert_eq!(at(1000.0, Some(60.0)).reference_lookahead_ticks(), 4096);
        assert!(at(1000.0, Some(0.0)).validate().is_err());
        assert!(at(1000.0, Some(f64::NAN)).validate().is_err());
    }

    #[test]
    fn flags_override_the_file_and_a_new_kind_replaces_its_section() {
        let dir = std::env::temp_dir().join(format!("hil-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("loop.toml");
        std::fs::write(
            &path,
            "[loop]\nname = \"bench\"\nrate_hz = 500\n[rig]\nkind = \"emps\"\nmass_kg = 90\n",
        )
        .unwrap();
        let args = LoopArgs {
            config: Some(path.clone()),
            rate_hz: Some(2000.0),
            ..Default::default()
        };
        let file = args.load().unwrap();
        assert_eq!(file.settings.name, "bench");
        assert_eq!(file.settings.rate_hz, 2000.0);
        assert_eq!(
            file.rig.get("mass_kg").and_then(|v| v.as_integer()),
            Some(90)
        );

        let args = LoopArgs {
            config: Some(path),
            rig: Some("other".into()),
            ..Default::default()
        };
        let file = args.load().unwrap();
        assert!(file.rig.get("mass_kg").is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn errors_name_file_and_line() {
        let err = parse_toml::<LoopFile>("[loop]\nrate_hz = 1000\nbogus = 3\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("x.toml:3:"), "{err}");
        assert!(err.contains("bogus"), "{err}");
        assert!(!err.contains('\n'), "{err}");
    }

    #[test]
    fn out_of_range_rate_is_refused() {
        let args = LoopArgs {
            rate_hz: Some(0.0),
            ..Default::default()
        };
        let err = args.load().unwrap_err().to_string();
        assert!(err.contains("rate_hz"), "{err}");
    }
}
