//! A loop assembled and validated once from its configuration, before anything runs: which
//! plant, controller and scenario, how their signals bind, how many ticks, and the layouts of
//! every stream. The in-process runner, the logger and the viewer all start from here.

pub mod metrics;
pub mod views;

use std::collections::BTreeMap;

use hil_ctrl::{Controller, ControllerConfig, DEFAULT_CONTROLLER};
use hil_drive_link::{DriveConfig, LINK_TIMING_SIGNALS};
use hil_plant::{DEFAULT_RIG, Plant, RigConfig};
use hil_refgen::{DEFAULT_SCENARIO, Scenario, ScenarioConfig};
use hil_services::sample::TIMING_SIGNALS;
use hil_services::settings::{LoopFile, read_section};
use hil_services::{CONTRACT_VERSION, Layout, LoopSettings, Mode, Stream};
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct AssemblyError(pub String);

fn bad(e: impl std::fmt::Display) -> AssemblyError {
    AssemblyError(e.to_string())
}

/// The typed configuration of a loop, every parameter filled in.
#[derive(Debug, Clone, Serialize)]
pub struct LoopConfig {
    #[serde(rename = "loop")]
    pub settings: LoopSettings,
    pub rig: RigConfig,
    pub controller: ControllerConfig,
    pub scenario: ScenarioConfig,
    /// A drive behind the hardware bridge in the plant's place; `None`: the rig's model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drive: Option<DriveConfig>,
}

impl LoopConfig {
    pub fn from_file(file: &LoopFile) -> Result<LoopConfig, AssemblyError> {
        let rig: RigConfig = read_section(&file.rig, "rig", DEFAULT_RIG).map_err(bad)?;
        let mut settings = file.settings.clone();
        if !file.rate_given {
            settings.rate_hz = rig.natural_rate_hz();
        }
        Ok(LoopConfig {
            settings,
            rig,
            controller: read_section(&file.controller, "controller", DEFAULT_CONTROLLER)
                .map_err(bad)?,
            scenario: read_section(&file.scenario, "scenario", DEFAULT_SCENARIO).map_err(bad)?,
            drive: if file.drive.is_empty() {
                None
            } else {
                let drive: DriveConfig = toml::Value::Table(file.drive.clone())
                    .try_into()
                    .map_err(|e: toml::de::Error| bad(format!("[drive] {}", e.message().trim())))?;
                drive.validate().map_err(bad)?;
                Some(drive)
            },
        })
    }

    /// The whole configuration as TOML: what `hil up` hands every process, and what a
    /// recording carries so that it can be re-run.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise: {e}"))
    }
}

/// The signal names of every stream.
#[derive(Debug, Clone, Serialize)]
pub struct Layouts {
    pub sensor: Layout,
    pub command: Layout,
    pub reference: Layout,
    pub timing: Layout,
    /// Whether the loop has a timing stream: in real-time mode, and always with a drive.
    pub timing_recorded: bool,
}

impl Layouts {
    pub fn of(&self, stream: Stream) -> &Layout {
        match stream {
            Stream::Sensor => &self.sensor,
            Stream::Command => &self.command,
            Stream::Reference => &self.reference,
            Stream::Timing | Stream::Status => &self.timing,
        }
    }

    /// The streams a recording of this loop holds.
    pub fn recorded(&self) -> Vec<Stream> {
        Stream::LOGGED
            .into_iter()
            .filter(|s| *s != Stream::Timing || self.timing_recorded)
            .collect()
    }
}

/// A loop ready to run in one process or to describe to many.
pub struct LoopModels {
    pub config: LoopConfig,
    pub plant: Box<dyn Plant>,
    pub controller: Box<dyn Controller>,
    pub scenario: Scenario,
    pub layouts: Layouts,
    pub ticks: u64,
    /// (sensor index, reference index) of the tracked signal.
    pub tracked: (usize, usize),
}

impl LoopModels {
    pub fn build(config: LoopConfig) -> Result<LoopModels, AssemblyError> {
        let settings = &config.settings;
        let dt_s = settings.dt_s();
        let scenario = Scenario::new(&config.scenario, settings.rate_hz).map_err(bad)?;
        let mut plant = config.rig.build(dt_s, settings.seed).map_err(bad)?;
        let bound = plant.bind_disturbances(scenario.layout());
        if config.drive.is_some() && !bound.is_empty() {
            return Err(AssemblyError(format!(
                "scenario `{}` feeds {} into the simulated plant; a drive cannot take it over \
                 the link (choose a scenario without disturbance inputs)",
                scenario_name(&config.scenario),
                bound.join(", ")
            )));
        }
        let sensor = plant.sensor_layout();
        let controller = config
            .controller
            .build(&config.rig, &sensor, scenario.layout(), dt_s)
            .map_err(bad)?;
        let command = controller.command_layout();
        if command.len() < plant.inputs() {
            return Err(AssemblyError(format!(
                "controller `{}` commands {} signals, rig `{}` needs {}",
                config.controller.name(),
                command.len(),
                config.rig.name(),
                plant.inputs()
            )));
        }
        let tracked_name = plant.tracked_signal();
        let tracked = (
            sensor.require("sensor", tracked_name).map_err(bad)?,
            scenario
                .layout()
                .require("reference", tracked_name)
                .map_err(bad)?,
        );
        let ticks = settings
            .resolve_ticks(Some(scenario.natural_ticks()))
            .unwrap_or(1);
        let layouts = Layouts {
            sensor,
            command,
            reference: scenario.layout().clone(),
            timing: if config.drive.is_some() {
                Layout::new(LINK_TIMING_SIGNALS)
            } else {
                Layout::new(TIMING_SIGNALS)
            },
            timing_recorded: config.drive.is_some() || settings.mode == Mode::Realtime,
        };
        Ok(LoopModels {
            config,
            plant,
            controller,
            scenario,
            layouts,
            ticks,
            tracked,
        })
    }

    /// What a recording says about the loop that made it. Nothing here depends on which runner
    /// ran the loop, so that `hil run` and `hil up --mode lockstep` write the same bytes.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let s = &self.config.settings;
        BTreeMap::from([
            ("loop".into(), s.name.clone()),
            ("mode".into(), s.mode.to_string()),
            ("rate_hz".into(), s.rate_hz.to_string()),
            ("ticks".into(), self.ticks.to_string()),
            ("rig".into(), self.config.rig.name().into()),
            ("controller".into(), self.config.controller.name().into()),
            (
                "scenario".into(),
                scenario_name(&self.config.scenario).into(),
            ),
            ("contract_version".into(), CONTRACT_VERSION.to_string()),
            ("product_version".into(), env!("CARGO_PKG_VERSION").into()),
            ("config_toml".into(), self.config.to_toml()),
        ])
    }
}

pub fn scenario_name(config: &ScenarioConfig) -> &'static str {
    match config {
        ScenarioConfig::EmpsTrain => "emps-train",
        ScenarioConfig::EmpsPulses => "emps-pulses",
        ScenarioConfig::Replay(_) => "replay",
        ScenarioConfig::PointToPoint(_) => "p2p",
        ScenarioConfig::Track1(_) => "track1",
        ScenarioConfig::Track2(_) => "track2",
        ScenarioConfig::ForceStep(_) => "force-step",
        ScenarioConfig::StaticLoading(_) => "static",
        ScenarioConfig::DynamicLoading(_) => "dynamic",
        ScenarioConfig::OutOfPhaseLoading(_) => "out-of-phase",
        ScenarioConfig::FrequencyLoading(_) => "frequency",
    }
}
