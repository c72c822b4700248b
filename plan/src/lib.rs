//! A loop resolved once from its configuration, before anything runs, and without building any
//! model: every value filled in, the rate (the rig's own when none is given), the tick count,
//! the layout of every stream, which streams are recorded, and what a recording says about the
//! loop. Every process of a loop and `hil up` resolve the same [`Plan`] from the same file and
//! flags, so a process started by hand and one started by `hil up` agree on every sample.
//!
//! The plan checks that the loop fits together by the rig's description and the controller's
//! configuration alone: the controller's leading command signals are the rig's inputs, by
//! name; every signal a controller binds is on its stream; a drive is not given disturbances
//! only a simulation could apply.

pub mod hosts;
pub mod metrics;
pub mod schedule;
pub mod settings;

pub use settings::{LoopArgs, LoopSettings, Mode};

use std::collections::BTreeMap;

use crate::settings::{LoopFile, read_section};
use hil_contract::process::UserProcess;
use hil_contract::sample::TIMING_SIGNALS;
use hil_contract::{CONTRACT_VERSION, Layout, Role, Stream};
use hil_controllers::ControllerConfig;
use hil_drive_link::DriveConfig;
use hil_drive_link::OperatingMode;
use hil_rig::{DEFAULT_RIG, RigConfig, signal};
use hil_scenarios::{Scenario, ScenarioConfig};
use serde::{Deserialize, Serialize};

use crate::hosts::{Crossings, Host, HostLayout};
use crate::schedule::{LoopParameters, Schedule};

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlanError(pub String);

fn bad(e: impl std::fmt::Display) -> PlanError {
    PlanError(e.to_string())
}

/// `[plant]`: what stands in the plant's place instead of the rig's model. The rig still
/// describes the axis — its signals, and the parameters the controllers are designed with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum PlantConfig {
    /// A program of the user's, clock master of the loop through the node library.
    #[serde(rename = "process")]
    Process(UserProcess),
    /// A model of the user's as an FMU, run by the plant process.
    #[serde(rename = "fmu")]
    Fmu(FmuPlant),
}

impl PlantConfig {
    pub fn process(&self) -> Option<&UserProcess> {
        match self {
            PlantConfig::Process(p) => Some(p),
            PlantConfig::Fmu(_) => None,
        }
    }

    pub fn fmu(&self) -> Option<&FmuPlant> {
        match self {
            PlantConfig::Fmu(f) => Some(f),
            PlantConfig::Process(_) => None,
        }
    }
}

/// `[plant] kind = "fmu"`: the FMU, and which of its variables are the rig's signals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuPlant {
    /// The FMU file, relative to where `hil up` runs.
    pub path: String,
    /// The rig's input → the FMU's input variable; an input not listed is the variable of
    /// its own name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub inputs: BTreeMap<String, String>,
    /// The rig's sensor signal → the FMU's output variable, likewise.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub outputs: BTreeMap<String, String>,
    /// The FMU's parameters set before it is initialised.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, f64>,
    /// Shared libraries the FMU's binary expects its host to have loaded, loaded first with
    /// their symbols global (PythonFMU's binary needs the Python interpreter's library).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub host_libraries: Vec<String>,
    /// How a model-exchange FMU is integrated; given, the FMU's model-exchange interface is
    /// used even where it has co-simulation too. Without it, co-simulation where the FMU has
    /// it, else `adaptive`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integrator: Option<FmuIntegrator>,
    /// `rk4`: equal steps per tick (default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rk4_steps: Option<u32>,
    /// `adaptive`: the local error's tolerance (default the FMU's own, else 1e-6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
}

/// `[plant] integrator` of a model-exchange FMU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FmuIntegrator {
    /// Classical Runge–Kutta, `rk4_steps` per tick.
    Rk4,
    /// Dormand–Prince 5(4) with step-size control.
    Adaptive,
}

impl FmuPlant {
    /// The rig's signals (`names`) with the FMU variable each binds to.
    pub fn bind<'a>(
        names: &'a [String],
        table: &'a BTreeMap<String, String>,
    ) -> Vec<(&'a str, &'a str)> {
        names
            .iter()
            .map(|n| (n.as_str(), table.get(n).map_or(n.as_str(), String::as_str)))
            .collect()
    }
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
    /// A program of the user's in the plant's place; `None`: the rig's model (or the drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantConfig>,
    /// The EtherCAT drive the rig's model stands for (`hil up --plant sim` of a file whose
    /// `[drive]` is on a bus): the model's commands and measurements pass through the
    /// drive's objects, rounded to their steps as the bus carries them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulated_drive: Option<DriveConfig>,
    /// Where the processes run when the loop spans machines; `None`: all on one host. Not
    /// part of what the loop computes, so not part of what a recording says.
    #[serde(skip)]
    pub hosts: Option<HostLayout>,
    /// Parameter changes at given ticks; part of what the loop computes, so recorded.
    #[serde(skip_serializing_if = "Schedule::is_empty")]
    pub schedule: Schedule,
}

/// A `[drive]` table, read and checked; `None` when empty.
fn drive_section(table: &toml::Table) -> Result<Option<DriveConfig>, PlanError> {
    if table.is_empty() {
        return Ok(None);
    }
    let drive: DriveConfig = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| bad(format!("[drive] {}", e.message().trim())))?;
    drive.validate().map_err(bad)?;
    Ok(Some(drive))
}

impl LoopConfig {
    pub fn from_file(file: &LoopFile) -> Result<LoopConfig, PlanError> {
        let rig: RigConfig = read_section(&file.rig, "rig", DEFAULT_RIG).map_err(bad)?;
        let mut settings = file.settings.clone();
        if !file.rate_given {
            settings.rate_hz = rig.natural_rate_hz();
        }
        let drive = drive_section(&file.drive)?;
        let simulated_drive = drive_section(&file.simulated_drive)?;
        // A drive that closes its own loops takes set points: the loop's controller by default
        // is the one that sends them.
        let default_controller = match drive.as_ref().or(simulated_drive.as_ref()).map(|d| d.mode) {
            Some(OperatingMode::Csp) => "position_setpoint",
            Some(OperatingMode::Csv) => "velocity_setpoint",
            _ => rig.default_controller(),
        };
        let controller: ControllerConfig =
            read_section(&file.controller, "controller", default_controller).map_err(bad)?;
        let scenario: ScenarioConfig =
            read_section(&file.scenario, "scenario", rig.default_scenario()).map_err(bad)?;
        let parameters = LoopParameters::new(&controller, &scenario);
        Ok(LoopConfig {
            settings,
            rig,
            schedule: Schedule::of_tables(&file.schedule, &parameters)?,
            controller,
            scenario,
            drive,
            plant: if file.plant.is_empty() {
                None
            } else {
                let plant: PlantConfig = toml::Value::Table(file.plant.clone())
                    .try_into()
                    .map_err(|e: toml::de::Error| bad(format!("[plant] {}", e.message().trim())))?;
                if let Some(p) = plant.process() {
                    p.validate(None).map_err(|e| bad(format!("[plant] {e}")))?;
                }
                Some(plant)
            },
            simulated_drive,
            hosts: HostLayout::from_tables(&file.hosts, &file.gateway)?,
        })
    }

    /// The drive in the plant's place, or the one the rig's model stands for.
    pub fn any_drive(&self) -> Option<&DriveConfig> {
        self.drive.as_ref().or(self.simulated_drive.as_ref())
    }

    /// What the plant takes as the loop's command, in order: the rig's inputs, or the set point
    /// of a drive that closes its own loops (`[drive] mode = "csv"`, `"csp"`).
    pub fn loop_inputs(&self) -> Vec<String> {
        match self.any_drive().and_then(|d| d.mode.set_point()) {
            Some(set_point) => vec![set_point.to_string()],
            None => self
                .rig
                .signals()
                .inputs
                .into_iter()
                .map(|s| s.name)
                .collect(),
        }
    }

    /// Who takes the loop's command, for what a refusal says.
    fn what_takes_the_command(&self) -> String {
        match self.any_drive().filter(|d| d.mode.set_point().is_some()) {
            Some(d) => format!(
                "a drive in {} (mode = \"{}\")",
                d.mode.name(),
                d.mode_name()
            ),
            None => format!("rig `{}`", self.rig.name()),
        }
    }

    /// The programs of the user's in the loop, with the place each stands in.
    pub fn user_processes(&self) -> Vec<(Role, &UserProcess)> {
        [
            (
                Role::Plant,
                self.plant.as_ref().and_then(PlantConfig::process),
            ),
            (Role::Controller, self.controller.process()),
            (Role::ReferenceGenerator, self.scenario.process()),
        ]
        .into_iter()
        .filter_map(|(role, p)| Some((role, p?)))
        .collect()
    }

    /// The user's program in `role`'s place, if one stands there.
    pub fn user_process(&self, role: Role) -> Option<&UserProcess> {
        self.user_processes()
            .into_iter()
            .find_map(|(r, p)| (r == role).then_some(p))
    }

    /// Every parameter `hil set` and `[[schedule]]` can change.
    pub fn parameters(&self) -> LoopParameters {
        LoopParameters::new(&self.controller, &self.scenario)
    }

    /// The whole configuration as TOML: what `hil up` hands every process.
    pub fn to_toml(&self) -> String {
        let mut text = self.recorded_toml();
        if let Some(hosts) = &self.hosts {
            text.push('\n');
            text.push_str(&hosts.to_toml());
        }
        text
    }

    /// What a recording carries so that the loop can be re-run: everything but where its
    /// processes ran.
    pub fn recorded_toml(&self) -> String {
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
    /// The simulation's truth; empty when a drive stands in the plant's place.
    pub truth: Layout,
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
            Stream::Truth => &self.truth,
        }
    }

    /// The streams a recording of this loop holds.
    pub fn recorded(&self) -> Vec<Stream> {
        Stream::LOGGED
            .into_iter()
            .filter(|s| match s {
                Stream::Timing => self.timing_recorded,
                Stream::Truth => !self.truth.is_empty(),
                _ => true,
            })
            .collect()
    }
}

/// The loop as every process sees it.
#[derive(Debug, Clone)]
pub struct Plan {
    pub config: LoopConfig,
    pub layouts: Layouts,
    pub ticks: u64,
    /// The sensor signal the tracking error is measured on.
    pub tracked_signal: String,
    /// (sensor index, reference index) of the tracked signal.
    pub tracked: (usize, usize),
    /// How many leading command signals the rig applies.
    pub inputs: usize,
}

impl Plan {
    /// The plan of a loop's file and flags, as every process reads them.
    pub fn load(args: &LoopArgs) -> Result<Plan, PlanError> {
        Plan::of_file(&args.load().map_err(bad)?)
    }

    pub fn of_file(file: &LoopFile) -> Result<Plan, PlanError> {
        Plan::resolve(LoopConfig::from_file(file)?)
    }

    pub fn resolve(config: LoopConfig) -> Result<Plan, PlanError> {
        let settings = &config.settings;
        // A generator of the user's has the signals it declares and no length of its own.
        let (reference, natural_ticks) = match config.scenario.process() {
            Some(p) => {
                p.validate(Some("the reference signals it publishes"))
                    .map_err(|e| bad(format!("[scenario] {e}")))?;
                (p.layout(), None)
            }
            None => {
                let scenario = Scenario::new(&config.scenario, settings.rate_hz).map_err(bad)?;
                (scenario.layout().clone(), Some(scenario.natural_ticks()))
            }
        };
        if config.drive.is_some() && config.plant.is_some() {
            return Err(PlanError(
                "[drive] and [plant] both name what stands in the plant's place; keep one".into(),
            ));
        }
        config.rig.validate().map_err(bad)?;
        let rig = config.rig.signals();
        let fed: Vec<&str> = rig
            .disturbances
            .iter()
            .map(String::as_str)
            .filter(|d| reference.position(d).is_some())
            .collect();
        if config.drive.is_some() && !fed.is_empty() {
            return Err(PlanError(format!(
                "scenario `{}` feeds {} into the simulated plant; a drive cannot take it over \
                 the link (choose a scenario without disturbance inputs)",
                config.scenario.name(),
                fed.join(", ")
            )));
        }
        // An FMU takes the disturbances it has inputs for; the plant process, which reads its
        // description, refuses one that has none for a disturbance the scenario feeds.
        let fmu = config.plant.as_ref().and_then(PlantConfig::fmu);
        if let Some(fmu) = fmu {
            let names =
                |s: &[hil_rig::Signal]| s.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
            let inputs = config.loop_inputs();
            for (table, names, what) in [
                (&fmu.inputs, inputs, "input"),
                (&fmu.outputs, names(&rig.sensor), "sensor signal"),
            ] {
                if let Some(stray) = table.keys().find(|k| !names.contains(k)) {
                    return Err(PlanError(format!(
                        "[plant] {what} `{stray}`: the rig has no such {what} (it has {})",
                        names.join(", ")
                    )));
                }
            }
            if fmu.path.is_empty() {
                return Err(PlanError(
                    "[plant] path: the FMU file, e.g. \"axis.fmu\"".into(),
                ));
            }
            if fmu.rk4_steps == Some(0) {
                return Err(PlanError(
                    "[plant] rk4_steps = 0: at least one step per tick".into(),
                ));
            }
            if let Some(t) = fmu
                .tolerance
                .filter(|t| !(t.is_finite() && *t > 0.0 && *t < 1.0))
            {
                return Err(PlanError(format!(
                    "[plant] tolerance = {t}: a relative tolerance between 0 and 1, e.g. 1e-6"
                )));
            }
        }
        if let Some(drive) = &config.drive {
            let names =
                |s: &[hil_rig::Signal]| s.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
            for (maps, names, what) in [
                (&drive.sensor, names(&rig.sensor), "sensor signal"),
                (&drive.inputs, config.loop_inputs(), "input"),
            ] {
                if let Some(stray) = maps.iter().find(|m| !names.contains(&m.signal)) {
                    return Err(PlanError(format!(
                        "[drive] {what} `{}`: the rig has no such {what} (it has {})",
                        stray.signal,
                        names.join(", ")
                    )));
                }
            }
        }
        let sensor = signal::layout(&rig.sensor);
        config
            .controller
            .check(&config.rig, &sensor, &reference)
            .map_err(bad)?;
        let command = config.controller.command_layout();
        let loop_inputs = config.loop_inputs();
        let inputs = loop_inputs.len();
        if command.len() < inputs {
            return Err(PlanError(format!(
                "controller `{}` commands {} signals, rig `{}` needs {inputs}",
                config.controller.name(),
                command.len(),
                config.rig.name(),
            )));
        }
        for (given, wanted) in command.names().iter().zip(&loop_inputs) {
            if given != wanted {
                return Err(PlanError(format!(
                    "controller `{}` commands `{given}` where {} takes `{wanted}`",
                    config.controller.name(),
                    config.what_takes_the_command(),
                )));
            }
        }
        let tracked = (
            sensor.require("sensor", &rig.tracked).map_err(bad)?,
            reference.require("reference", &rig.tracked).map_err(bad)?,
        );
        let ticks = settings.resolve_ticks(natural_ticks).ok_or_else(|| {
            PlanError(
                "[scenario] kind = \"process\" has no length of its own: give [loop] duration_s or ticks"
                    .into(),
            )
        })?;
        config.schedule.check_ticks(ticks)?;
        let layouts = Layouts {
            sensor,
            command,
            reference,
            timing: if let Some(drive) = &config.drive {
                Layout::new(drive.timing_signals().to_vec())
            } else {
                Layout::new(TIMING_SIGNALS)
            },
            timing_recorded: config.drive.is_some() || settings.mode == Mode::Realtime,
            // A drive's side has no truth to tell; only the rig's simulation has (a plant of
            // the user's publishes what its sensors measure, like a drive).
            truth: if config.drive.is_some() || config.plant.is_some() {
                Layout::new(Vec::<String>::new())
            } else {
                signal::layout(&rig.truth)
            },
        };
        let plan = Plan {
            layouts,
            ticks,
            tracked_signal: rig.tracked,
            tracked,
            inputs,
            config,
        };
        if let Some(hosts) = &plan.config.hosts {
            hosts.check_routes(&|_| true, &|r| plan.subscriptions(r))?;
        }
        Ok(plan)
    }

    pub fn settings(&self) -> &LoopSettings {
        &self.config.settings
    }

    /// The streams a recording of this loop holds.
    pub fn recorded(&self) -> Vec<Stream> {
        self.layouts.recorded()
    }

    /// The streams a process of `role` subscribes to in this loop: the contract's rule
    /// ([`Role::subscribes`]) over the streams this loop has.
    pub fn subscriptions(&self, role: Role) -> Vec<Stream> {
        let present = |s: &Stream| match s {
            Stream::Status => true,
            _ => self.recorded().contains(s),
        };
        [
            Stream::Reference,
            Stream::Sensor,
            Stream::Truth,
            Stream::Command,
            Stream::Timing,
            Stream::Status,
        ]
        .into_iter()
        .filter(|s| role.subscribes(*s) && present(s))
        .collect()
    }

    /// What the clock master's start barrier waits for on its host: per stream, publishers
    /// and subscribers. `logger` and `viewers` say which recorders take part where the layout
    /// does not place them elsewhere; a stream that crosses to another host counts its gateway
    /// as one subscriber, which attaches only once every process on that host has.
    pub fn attendance(&self, logger: bool, viewers: usize) -> Vec<(Stream, usize, usize)> {
        let local = |role: Role| match &self.config.hosts {
            Some(hosts) => hosts.is_hub(hosts.host_of(role)),
            None => true,
        };
        let exported = |stream: Stream| match &self.config.hosts {
            Some(hosts) => self
                .crossings(hosts.hub(), logger, viewers > 0)
                .exports
                .contains(&stream),
            None => false,
        };
        let consumers = [
            (Role::Plant, 1),
            (Role::Controller, 1),
            (Role::ReferenceGenerator, 1),
            (Role::Logger, usize::from(logger)),
            (Role::Viewer, viewers),
        ];
        self.recorded()
            .into_iter()
            .map(|stream| {
                let here: usize = consumers
                    .iter()
                    .filter(|(role, _)| local(*role) && self.subscriptions(*role).contains(&stream))
                    .map(|(_, n)| n)
                    .sum();
                (stream, 1, here + usize::from(exported(stream)))
            })
            .collect()
    }

    /// What crosses at `host` of the loop's layout. On the hub, `logger` and `viewer` say
    /// whether the recorders the layout places nowhere take part; elsewhere, what the layout
    /// places there runs.
    pub fn crossings(&self, host: &Host, logger: bool, viewer: bool) -> Crossings {
        let Some(hosts) = &self.config.hosts else {
            return Crossings {
                exports: Vec::new(),
                imports: Vec::new(),
            };
        };
        let placed = |role: Role| hosts.hosts().iter().any(|h| h.runs.contains(&role));
        let takes_part = |role: Role| match role {
            Role::Logger => logger || placed(role),
            Role::Viewer => viewer || placed(role),
            _ => true,
        };
        hosts.crossings(host, &takes_part, &|r| self.subscriptions(r))
    }

    /// How long a process waits for its peers before tick 0, given its own flag: across hosts,
    /// at least the layout's `attach_timeout_s`, since the other machines are started by hand.
    pub fn attach_timeout_s(&self, given: f64) -> f64 {
        let given = self
            .config
            .hosts
            .as_ref()
            .map_or(given, |h| given.max(h.gateway.attach_timeout_s));
        // A program of the user's gets its own time to connect, which `hil up` watches and
        // names when it passes: the others wait longer, so that the line names the program.
        self.config
            .user_processes()
            .iter()
            .fold(given, |t, (_, p)| t.max(p.connect_timeout_s + 10.0))
    }

    /// A short digest of what the loop computes (its configuration as recorded): processes
    /// on several hosts compare it before the loop starts, since each host resolves the plan
    /// from its own file and flags. FNV-1a, 64 bits, as hex.
    pub fn fingerprint(&self) -> String {
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for byte in self.config.recorded_toml().bytes() {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{hash:016x}")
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
            ("scenario".into(), self.config.scenario.name().into()),
            ("contract_version".into(), CONTRACT_VERSION.to_string()),
            ("product_version".into(), env!("CARGO_PKG_VERSION").into()),
            ("config_toml".into(), self.config.recorded_toml()),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(rig: &str, controller: &str, scenario: &str, drive: bool) -> Result<Plan, PlanError> {
        let mut text = format!(
            "[rig]\nkind = \"{rig}\"\n[controller]\nkind = \"{controller}\"\n[scenario]\nkind = \"{scenario}\"\n"
        );
        if drive {
            text.push_str("[drive]\nurl = \"udp://127.0.0.1:7700\"\n");
        }
        let file: LoopFile = crate::settings::parse_toml(&text, "test.toml").unwrap();
        Plan::of_file(&file)
    }

    fn plan_of(text: &str) -> Result<Plan, PlanError> {
        let file: LoopFile = crate::settings::parse_toml(text, "test.toml").unwrap();
        Plan::of_file(&file)
    }

    /// A reference generator of the user's names its signals and has no length of its own; a
    /// plant of the user's takes the rig's signals and stands alone in the plant's place.
    #[test]
    fn programs_of_the_user_s_in_the_reference_and_plant_places() {
        let generator = "[scenario]\nkind = \"process\"\ncommand = [\"./gen\"]\n";
        let named = format!("{generator}signals = [\"position_m\", \"velocity_m_s\"]\n");
        let no_length = plan_of(&named).unwrap_err();
        assert!(
            no_length.0.contains("give [loop] duration_s or ticks"),
            "{no_length}"
        );
        let plan = plan_of(&format!("[loop]\nduration_s = 2.0\n{named}")).unwrap();
        assert_eq!(plan.ticks, 2000, "the rig's 1 kHz");
        assert_eq!(
            plan.layouts.reference.names(),
            ["position_m", "velocity_m_s"]
        );
        assert_eq!(
            plan.config
                .user_process(Role::ReferenceGenerator)
                .unwrap()
                .command,
            ["./gen"]
        );
        let unnamed = plan_of(&format!("[loop]\nticks = 5\n{generator}")).unwrap_err();
        assert!(unnamed.0.contains("needs `signals`"), "{unnamed}");
        let untracked = plan_of(&format!(
            "[loop]\nticks = 5\n{generator}signals = [\"force_n\"]\n"
        ))
        .unwrap_err();
        assert!(untracked.0.contains("position_m"), "{untracked}");

        let plant = "[plant]\nkind = \"process\"\ncommand = [\"./model\"]\n";
        let plan = plan_of(plant).unwrap();
        assert_eq!(plan.layouts.sensor.names(), ["position_m"]);
        assert!(
            plan.layouts.truth.is_empty(),
            "a user's plant tells no truth"
        );
        assert_eq!(
            plan.config.user_process(Role::Plant).unwrap().command,
            ["./model"]
        );
        let with_signals = plan_of(&format!("{plant}signals = [\"position_m\"]\n")).unwrap_err();
        assert!(
            with_signals.0.contains("leave `signals` out"),
            "{with_signals}"
        );
        let both =
            plan_of(&format!("{plant}[drive]\nurl = \"udp://127.0.0.1:7700\"\n")).unwrap_err();
        assert!(both.0.contains("keep one"), "{both}");
        // Each program's connect time lengthens the others' wait for it.
        let slow = plan_of(&format!("{plant}connect_timeout_s = 50.0\n")).unwrap();
        assert_eq!(slow.attach_timeout_s(30.0), 60.0);
    }

    #[test]
    fn every_rig_plans_at_its_own_rate_with_its_truth_for_the_recorders_only() {
        for (rig, controller, scenario, rate_hz, truth) in [
            ("emps", "cascade", "p2p", 1000.0, 2),
            ("emps-lqg", "lqg", "track1", 1e9 / 300_000.0, 2),
            ("ells", "obac", "dynamic", 5000.0, 3),
        ] {
            let p = plan(rig, controller, scenario, false).unwrap();
            assert_eq!(p.settings().rate_hz, rate_hz, "{rig}");
            assert_eq!(p.layouts.truth.len(), truth, "{rig}");
            assert!(p.recorded().contains(&Stream::Truth), "{rig}");
            assert_eq!(
                p.subscriptions(Role::Controller),
                [Stream::Reference, Stream::Sensor],
                "{rig}"
            );
            assert!(p.subscriptions(Role::Logger).contains(&Stream::Truth));
            assert!(!p.subscriptions(Role::Plant).contains(&Stream::Truth));
        }
    }

    #[test]
    fn the_fingerprint_tells_plans_apart_and_ignores_where_processes_run() {
        let a = plan("emps", "cascade", "p2p", false).unwrap();
        assert_eq!(
            a.fingerprint(),
            plan("emps", "cascade", "p2p", false).unwrap().fingerprint()
        );
        assert_ne!(
            a.fingerprint(),
            plan("emps", "cascade", "p2p", true).unwrap().fingerprint()
        );
        let text = "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                    [scenario]\nkind = \"p2p\"\n";
        let file: LoopFile = crate::settings::parse_toml(text, "t.toml").unwrap();
        assert_eq!(Plan::of_file(&file).unwrap().fingerprint(), a.fingerprint());
        // FNV-1a of the empty input is its offset basis.
        assert_eq!(
            format!("{:016x}", 0xcbf2_9ce4_8422_2325u64),
            "cbf29ce484222325"
        );
    }

    #[test]
    fn across_hosts_every_process_waits_for_its_peers_at_least_the_layouts_attach_timeout() {
        let one_host = plan("emps", "cascade", "p2p", false).unwrap();
        assert_eq!(one_host.attach_timeout_s(30.0), 30.0);
        let text = "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                    [gateway]\nattach_timeout_s = 300\n";
        let file: LoopFile = crate::settings::parse_toml(text, "t.toml").unwrap();
        let layout = Plan::of_file(&file).unwrap();
        assert_eq!(layout.attach_timeout_s(30.0), 300.0);
        assert_eq!(layout.attach_timeout_s(600.0), 600.0);
    }

    #[test]
    fn a_drive_has_no_truth_and_no_disturbances() {
        let p = plan("emps", "cascade", "p2p", true).unwrap();
        assert!(p.layouts.truth.is_empty());
        assert!(!p.recorded().contains(&Stream::Truth));
        assert!(p.recorded().contains(&Stream::Timing));
        let e = plan("emps", "cascade", "emps-pulses", true).unwrap_err().0;
        assert!(e.contains("input_disturbance_v"), "{e}");
    }

    #[test]
    fn a_controller_must_command_the_rigs_inputs_by_name() {
        // The cascade binds position_m, which the positioning rig has, but commands `vir_v`
        // where that rig's amplifier takes `u_servo_v`.
        let e = plan("emps-lqg", "cascade", "track1", false).unwrap_err().0;
        assert!(e.contains("`vir_v`") && e.contains("`u_servo_v`"), "{e}");
        let e = plan("emps", "lqg", "p2p", false).unwrap_err().0;
        assert!(e.contains("designed for rig `emps-lqg`"), "{e}");
    }

    /// `hil up --rig X` alone: every rig runs with the controller and scenario its study uses,
    /// and a described rig with the ones its file names.
    #[test]
    fn a_rig_alone_runs_with_its_own_controller_and_scenario() {
        for (rig, controller, scenario) in [
            ("emps", "cascade", "emps-train"),
            ("emps-lqg", "lqg", "track1"),
            ("ells", "obac", "dynamic"),
        ] {
            let args = LoopArgs {
                rig: Some(rig.to_string()),
                ..LoopArgs::default()
            };
            let plan = Plan::load(&args).unwrap_or_else(|e| panic!("--rig {rig}: {e}"));
            assert_eq!(plan.config.controller.name(), controller, "--rig {rig}");
            assert_eq!(plan.config.scenario.name(), scenario, "--rig {rig}");
        }
        let text = "[rig]\nkind = \"described\"\nname = \"lab-axis\"\nrate_hz = 1000\n\
                    tracked = \"position_m\"\nsensor = [{ name = \"position_m\", unit = \"m\" }]\n\
                    inputs = [{ name = \"vir_v\", unit = \"V\" }]\ndefault_scenario = \"p2p\"\n";
        let file: LoopFile = crate::settings::parse_toml(text, "t.toml").unwrap();
        let plan = Plan::of_file(&file).unwrap();
        assert_eq!(plan.config.controller.name(), "cascade");
        assert_eq!(plan.config.scenario.name(), "p2p");
    }
}
