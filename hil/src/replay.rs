//! `hil replay`: a recording's sensor and reference samples, tick by tick, into a real
//! controller process over the loop's services, with no plant; its commands against the
//! recorded ones.
//!
//! This process is the loop's clock master in lockstep, on the clock master's own tick
//! (`hil_runtime::master`) with the recording in the plant's place: reference k, then sensor k,
//! then it waits for command k. The controller cannot tell a replay from a plant, so a replay of the
//! controller that made a recording repeats it bit for bit, and a changed one shows where it
//! departs.

use std::path::{Path, PathBuf};
use std::process::{Child, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use hil_contract::parameters::{ChangeSource, ParameterOwner};
use hil_contract::{Frame, Role, Stream};
use hil_plan::Plan;
use hil_plan::settings::Mode;
use hil_plan::settings::{LoopFile, parse_toml, read_loop_file};
use hil_recording::Recorder;
use hil_recording::replay::{Divergence, RecordedLoop};
use hil_recording::writer::{ENDED_COMPLETE, ParameterRecord};
use hil_runtime::cli::{BadInput, ClockMasterArgs};
use hil_runtime::master::{
    self, Command, MasterSetup, PlantSide, ReferenceSource, Sensed, SideError, SidePorts,
};
use hil_runtime::report::SideReport;
use hil_transport::parameters;
use hil_transport::stop::StopFlag;

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The recording to replay (an MCAP file of `hil up`, `hil run` or a drive bridge's loop).
    mcap: PathBuf,
    /// Replay through the `[controller]` of this file instead of the recording's (the rig,
    /// scenario and rate stay the recording's).
    #[arg(long, value_name = "FILE", conflicts_with = "controller")]
    config: Option<PathBuf>,
    /// Replay through this controller, with its default parameters.
    #[arg(long, value_name = "NAME")]
    controller: Option<String>,
    /// Directory for the replay's configuration and recording (default runs/replay-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write `{"ticks", "first_differing_tick", "max_abs_difference", "not_compared"}` here.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Exit with 1 when any command differs from the recorded one (for regression scripts).
    #[arg(long)]
    check: bool,
    /// Print only errors.
    #[arg(long, short)]
    quiet: bool,
}

pub fn replay(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("replay-{}", crate::utc_stamp())));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let source = whole_recording(&args.mcap, &dir, args.quiet)?;
    let recording = hil_recording::Recording::read(&source).map_err(BadInput::from_display)?;
    let loop_name = format!("replay-{}", std::process::id());
    let (plan, recorded_controller) = replay_plan(&recording, args, &loop_name)?;
    let recorded_plan = recording.plan().map_err(BadInput::from_display)?;
    let recorded = RecordedLoop::of(
        &recording,
        plan.layouts.sensor.len(),
        plan.layouts.reference.len(),
        recorded_plan.layouts.command.len(),
    )
    .map_err(BadInput::from_display)?;
    let config_path = dir.join("loop.toml");
    std::fs::write(&config_path, plan.config.to_toml())
        .with_context(|| format!("writing {}", config_path.display()))?;
    let mcap = dir.join("replay.mcap");

    let mut divergence = Divergence::new(&recorded.command.signals, &names(&plan.layouts.command));
    let fed = feed(
        &plan,
        &config_path,
        &recorded,
        &mcap,
        &source,
        &mut divergence,
    )?;
    let json = serde_json::to_vec_pretty(&divergence.to_json())?;
    std::fs::write(dir.join("replay.json"), &json)?;
    if let Some(path) = &args.json {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    if !args.quiet {
        print_outcome(args, &plan, recorded_controller, &divergence, &fed, &dir);
    }
    if let Some(reason) = fed.stopped {
        anyhow::bail!(
            "{reason} after {} of {} ticks",
            divergence.ticks,
            recorded.ticks
        );
    }
    Ok(match divergence.first_differing_tick {
        Some(k) if args.check => {
            eprintln!("hil replay: the commands differ from the recording from tick {k} on");
            ExitCode::from(1)
        }
        _ => ExitCode::SUCCESS,
    })
}

/// The recording to replay: `mcap` itself, or, when its logger died and others continued it
/// (`run.1.mcap`, ...), its parts joined into `dir`.
fn whole_recording(mcap: &Path, dir: &Path, quiet: bool) -> anyhow::Result<PathBuf> {
    let parts = hil_recording::join::parts_of(mcap);
    if parts.len() < 2 {
        return Ok(mcap.to_path_buf());
    }
    let joined_path = dir.join("joined.mcap");
    let joined = hil_recording::join::join(&parts, &joined_path).map_err(BadInput::from_display)?;
    if let Some((from, to)) = joined.missing.first() {
        return Err(BadInput(format!(
            "{}: ticks {from}..={to} are in none of its {} parts",
            mcap.display(),
            parts.len()
        ))
        .into());
    }
    if !quiet {
        println!(
            "hil replay: {} is in {} parts; joined into {}",
            mcap.display(),
            parts.len(),
            joined_path.display()
        );
    }
    Ok(joined_path)
}

/// The recording's loop, renamed, in lockstep, through the controller asked for. Returns
/// whether that is the recording's own controller.
fn replay_plan(
    recording: &hil_recording::Recording,
    args: &ReplayArgs,
    loop_name: &str,
) -> anyhow::Result<(Plan, bool)> {
    let toml = recording
        .loop_metadata()
        .and_then(|m| m.get("config_toml"))
        .ok_or_else(|| {
            BadInput(format!(
                "{}: no hil.loop metadata with the loop's configuration",
                args.mcap.display()
            ))
        })?;
    let mut file: LoopFile =
        parse_toml(toml, "hil.loop config_toml").map_err(BadInput::from_display)?;
    // The recorded configuration is resolved: its rate is the loop's, whatever the rig's own.
    file.rate_given = true;
    let recorded_controller = file.controller.clone();
    // A schedule names its controller's parameters: another controller comes with its own.
    if let Some(path) = &args.config {
        let other = read_loop_file(path).map_err(BadInput::from_display)?;
        if other.controller.is_empty() {
            return Err(BadInput(format!(
                "{}: no [controller] to replay through",
                path.display()
            ))
            .into());
        }
        file.controller = other.controller;
        file.schedule = other.schedule;
    }
    if let Some(kind) = &args.controller {
        file.controller.clear();
        file.controller
            .insert("kind".into(), toml::Value::String(kind.clone()));
        file.schedule.clear();
    }
    file.settings.name = loop_name.to_string();
    file.settings.mode = Mode::Lockstep;
    file.hosts.clear();
    file.gateway.clear();
    let own = file.controller == recorded_controller;
    // What `hil set` changed in the controller while the recording ran is replayed at the same
    // ticks, after that tick's scheduled changes (as the controller made them); the reference
    // generator's changes are in the recorded reference.
    let mut live = recording
        .parameters
        .iter()
        .filter(|p| {
            p.source == ChangeSource::Request(1).name()
                && ParameterOwner::of(&p.name).is_some_and(|(o, _)| o == ParameterOwner::Controller)
        })
        .peekable();
    if own {
        for change in live {
            file.schedule.push(toml::Table::from_iter([
                ("tick".to_string(), toml::Value::Integer(change.tick as i64)),
                (change.name.clone(), toml::Value::Float(change.new)),
            ]));
        }
    } else if live.peek().is_some() && !args.quiet {
        eprintln!(
            "hil replay: the changes made with hil set while the recording ran are not replayed \
             through another controller"
        );
    }
    let plan = Plan::of_file(&file).map_err(BadInput::from_display)?;
    Ok((plan, own))
}

fn names(layout: &hil_contract::Layout) -> Vec<String> {
    layout.names().to_vec()
}

/// How the feeding ended.
struct Fed {
    /// Why it ended before the recording's last tick.
    stopped: Option<String>,
    elapsed: Duration,
}

/// Starts the controller and runs the loop's clock master over the recording: every recorded
/// tick's reference and sensor sample into the controller, its commands compared and recorded.
fn feed(
    plan: &Plan,
    config_path: &Path,
    recorded: &RecordedLoop,
    mcap: &Path,
    source: &Path,
    divergence: &mut Divergence,
) -> anyhow::Result<Fed> {
    let settings = plan.settings();
    let mut metadata = plan.metadata();
    metadata.insert("replay_of".into(), source.display().to_string());
    let layouts = &plan.layouts;
    let channels = [
        (Stream::Reference, &layouts.reference),
        (Stream::Sensor, &layouts.sensor),
        (Stream::Command, &layouts.command),
    ];
    let recorder = Recorder::create(mcap, &settings.name, &channels, &metadata)
        .map_err(BadInput::from_display)?;
    let dir = config_path.parent().unwrap_or(Path::new("."));
    let args = ClockMasterArgs {
        logger: false,
        extra_subscribers: 0,
        attach_timeout: 60.0,
        spin_us: 20,
        hot_spin_us: 0,
        fifo_priority: 0,
        report: Some(dir.join("clock.json")),
    };
    let setup = MasterSetup {
        role: Role::Replay,
        ticks: recorded.ticks,
        // Every command signal is compared, not only the ones a plant would apply.
        inputs: layouts.command.len(),
        truth_len: 0,
        timing: false,
        attendance: vec![
            (Stream::Sensor, 1, 1),
            (Stream::Reference, 1, 1),
            (Stream::Command, 1, 1),
        ],
        references: ReferenceSource::Side,
        parameter_changes: true,
        ..MasterSetup::from_plan(plan, Role::Replay, &args)
    };
    let mut side = ReplaySide {
        recorded,
        recorder,
        divergence,
        controller: Controller::start(config_path)?,
        dt_ns: settings.dt_ns(),
        failed: None,
    };
    let started = Instant::now();
    let outcome = master::run(&setup, &args, &mut side);
    let elapsed = started.elapsed();
    let ticks = side.divergence.ticks;
    let mut stopped = match outcome {
        Err(e) => Some(side.failed.take().unwrap_or_else(|| e.to_string())),
        Ok(()) if ticks < recorded.ticks => Some("stopped by signal".to_string()),
        Ok(()) => None,
    };
    let exit = side.controller.finish();
    let ended = match (&stopped, &exit) {
        (Some(reason), _) => reason.clone(),
        (None, Err(e)) => e.to_string(),
        (None, Ok(())) => ENDED_COMPLETE.to_string(),
    };
    side.recorder.finish(ticks, &ended, None)?;
    if stopped.is_none() {
        exit?;
    } else if let Err(e) = exit {
        stopped = Some(format!("{}; {e}", stopped.unwrap_or_default()));
    }
    Ok(Fed { stopped, elapsed })
}

/// The recording in the plant's place: sensor k and reference k as recorded, command k
/// compared with the recorded one and written beside them.
struct ReplaySide<'a> {
    recorded: &'a RecordedLoop,
    recorder: Recorder<std::io::BufWriter<std::fs::File>>,
    divergence: &'a mut Divergence,
    controller: Controller,
    dt_ns: u64,
    /// The replay's own failure (the recording could not be written), said as it is.
    failed: Option<String>,
}

impl ReplaySide<'_> {
    fn record(&mut self, tick: u64, command: &[f64], ports: &mut SidePorts) -> anyhow::Result<()> {
        let k = tick as usize;
        let time_ns = tick * self.dt_ns;
        // The controller published its changes of this tick before the command.
        if let Some(changes) = &ports.parameter_changes {
            while let Some(change) = parameters::receive(changes)? {
                if change.applied() {
                    self.recorder
                        .write_parameter(&ParameterRecord::of(&change, self.dt_ns))?;
                }
            }
        }
        let frame = |values: &[f64]| Frame::new(tick, time_ns, values);
        self.recorder.write(
            Stream::Reference,
            &frame(&self.recorded.reference.values[k]),
        )?;
        self.recorder
            .write(Stream::Sensor, &frame(&self.recorded.sensor.values[k]))?;
        self.recorder.write(Stream::Command, &frame(command))?;
        Ok(())
    }
}

impl PlantSide for ReplaySide<'_> {
    fn noun(&self) -> &'static str {
        "the replay"
    }

    fn waiting_for_peers(&mut self) -> Result<(), SideError> {
        match self.controller.child.try_wait()? {
            Some(status) => Err(format!("hil-ctrl ended before it attached ({status})").into()),
            None => Ok(()),
        }
    }

    fn reference(&mut self, tick: u64, values: &mut [f64]) -> Result<(), SideError> {
        values.copy_from_slice(&self.recorded.reference.values[tick as usize]);
        Ok(())
    }

    fn sense(
        &mut self,
        tick: u64,
        values: &mut [f64],
        _ports: &mut SidePorts,
        _stop: &StopFlag,
    ) -> Result<Option<Sensed>, SideError> {
        values.copy_from_slice(&self.recorded.sensor.values[tick as usize]);
        Ok(Some(Sensed {
            answer: true,
            ..Sensed::default()
        }))
    }

    fn actuate(&mut self, command: Command<'_>, ports: &mut SidePorts) -> Result<(), SideError> {
        let Some(u) = command.inputs else {
            return Err("a replay runs in lockstep: no command can miss".into());
        };
        let k = command.tick as usize;
        self.divergence
            .push(command.tick, &self.recorded.command.values[k], u);
        self.record(command.tick, u, ports).map_err(|e| {
            let message = format!("writing the replay's recording: {e:#}");
            self.failed = Some(message.clone());
            SideError::from(message)
        })
    }

    fn misses(&self) -> u64 {
        0
    }

    fn report(&self) -> SideReport {
        SideReport::default()
    }

    fn summary_line(&self, program: &str, completed: u64, _: u64, wall_s: f64) -> String {
        format!("{program}: {completed} ticks replayed in {wall_s:.3} s")
    }
}

/// The controller process of the replay.
struct Controller {
    child: Child,
}

impl Controller {
    fn start(config_path: &Path) -> anyhow::Result<Controller> {
        let path = hil_runtime::cli::product_binary("hil-ctrl");
        let child = std::process::Command::new(&path)
            .arg("--config")
            .arg(config_path)
            .args(["--fifo-priority", "0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start hil-ctrl ({})", path.display()))?;
        Ok(Controller { child })
    }

    /// Waits for the controller to end after its streams ended.
    fn finish(&mut self) -> anyhow::Result<()> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(status) = self.child.try_wait()? {
                return if status.success() {
                    Ok(())
                } else {
                    Err(anyhow::anyhow!("hil-ctrl ended with {status}"))
                };
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                anyhow::bail!("hil-ctrl did not end within 10 s of the replay's end");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn print_outcome(
    args: &ReplayArgs,
    plan: &Plan,
    own_controller: bool,
    divergence: &Divergence,
    fed: &Fed,
    dir: &Path,
) {
    let through = if own_controller {
        "its own controller".to_string()
    } else {
        format!("controller `{}`", plan.config.controller.name())
    };
    println!(
        "hil replay: {} ticks of {} through {through} in {:.2} s",
        divergence.ticks,
        args.mcap.display(),
        fed.elapsed.as_secs_f64()
    );
    match divergence.first_differing_tick {
        None => println!(
            "  commands identical to the recording, bit for bit ({} signals compared)",
            divergence.max_abs_difference.len()
        ),
        Some(k) => {
            println!(
                "  first differing tick {k} (t = {:.4} s)",
                k as f64 * plan.settings().dt_s()
            );
            let command = &plan.layouts.command;
            let mut same = Vec::new();
            for (signal, d) in &divergence.max_abs_difference {
                if *d == 0.0 {
                    same.push(signal.as_str());
                    continue;
                }
                let unit = command
                    .position(signal)
                    .map(|i| command.unit(i))
                    .filter(|u| !u.is_empty())
                    .map(|u| format!(" {u}"))
                    .unwrap_or_default();
                println!("  largest difference {signal}: {}{unit}", magnitude(*d));
            }
            if !same.is_empty() {
                println!("  identical throughout: {}", same.join(", "));
            }
        }
    }
    if !divergence.not_compared.is_empty() {
        println!(
            "  not compared (in one command only): {}",
            divergence.not_compared.join(", ")
        );
    }
    println!("  replay recorded in {}", dir.join("replay.mcap").display());
}

/// A difference as a reader wants it: plain decimals where they fit, else scientific.
fn magnitude(d: f64) -> String {
    if (1e-3..1e6).contains(&d) {
        format!("{d:.6}")
    } else {
        format!("{d:.3e}")
    }
}
