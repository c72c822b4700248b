//! `hil up`: starts the processes of a loop, shows its progress, and stops it cleanly.
//!
//! The supervisor is not on the data path: it starts the logger, reference generator,
//! controller and plant (in that order, so that consumers attach first), watches them, and
//! merges the reports they write when they end into the loop's summary. Ctrl-C is delivered to
//! the plant alone (the children run in their own process group): the plant ends the loop on a
//! tick boundary and every other process follows the end markers, so recordings are complete.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hil_contract::sample::StatusReport;
use hil_contract::{Role, StatusSample, Stream};
use hil_logger::parts::{Merged, part_path};
use hil_plan::Plan;
use hil_plan::settings::Mode;
use hil_runtime::cli::BadInput;
use hil_runtime::cli::{installed, product_binary};
use hil_runtime::report::{Details, ProcessReport};
use hil_transport::LoopNode;
use hil_transport::stop::{QUICK_STOP_SIGNAL, StopCount, StopFlag};
use std::os::unix::process::CommandExt;

use crate::summary::{ProcessFigures, Summary};

pub struct UpOptions {
    pub run_dir: PathBuf,
    pub mcap: PathBuf,
    pub quiet: bool,
    pub logger: bool,
    /// Viewer bridge sinks: a `.rrd` file, a live viewer URL.
    pub rrd: Option<PathBuf>,
    pub viewer: Option<String>,
    pub allow_remote: bool,
    /// Ask for SCHED_FIFO in real-time mode.
    pub rt_priority: bool,
    /// Pin the critical path to the last core, everything else to the others.
    pub pin: bool,
    /// Pure spinning before yielding, for plant and controller.
    pub hot_spin_us: u64,
    /// This host, when the loop's layout spans several (`[hosts.<name>]`).
    pub host: Option<String>,
}

impl UpOptions {
    fn bridge(&self) -> bool {
        self.rrd.is_some() || self.viewer.is_some()
    }
}

struct Member {
    role: &'static str,
    binary: &'static str,
    child: Child,
    exit: Option<ExitStatus>,
}

/// `install.sh` builds the drive bridge, the gateway, the viewer bridge, the bench and the lab
/// after the loop's own binaries, in the background: a command that needs one of them before it
/// is linked is told so, and how to wait for it, before any process starts.
pub fn require_installed(binary: &str, needed_by: &str) -> Result<(), BadInput> {
    if installed(binary).is_some() {
        return Ok(());
    }
    // install.sh keeps its background part's state beside the build, which holds this binary.
    let build = std::env::current_exe()
        .ok()
        .and_then(|exe| Some(exe.parent()?.parent()?.to_path_buf()));
    let building = build.as_ref().is_some_and(|dir| {
        std::fs::read_to_string(dir.join("hil-install.status")).is_ok_and(|s| s.trim() == "running")
    });
    Err(BadInput(match (building, build) {
        (true, Some(dir)) => format!(
            "{needed_by} needs {binary}, which the install is still building in the background (log: {}); ./scripts/install.sh --wait waits for it",
            dir.join("hil-install.log").display()
        ),
        _ => format!(
            "{needed_by} needs {binary}, which is not built yet: run ./scripts/install.sh to finish the install (it builds the drive bridge, the gateway, the viewer bridge, the bench and the lab last)"
        ),
    }))
}

fn spawn(role: &'static str, binary: &'static str, args: &[String]) -> anyhow::Result<Member> {
    let path = product_binary(binary);
    let mut command = Command::new(&path);
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        // Its own process group: a Ctrl-C at the terminal reaches `hil up` only, which stops
        // the loop in order instead of every process dying at once.
        .process_group(0);
    // SAFETY: prctl is async-signal-safe; it only asks the kernel to send SIGTERM to the child
    // when `hil up` dies, so that a killed supervisor leaves no loop running.
    unsafe {
        command.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let child = command
        .spawn()
        .with_context(|| format!("cannot start {} ({})", binary, path.display()))?;
    Ok(Member {
        role,
        binary,
        child,
        exit: None,
    })
}

/// Plant and controller alternate on the critical path and never need two cores at once:
/// on one core their wake-ups stay local; the batch consumers get the other cores.
fn pin(members: &[Member]) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores < 2 {
        return Ok(());
    }
    for m in members {
        // SAFETY: cpu_set_t is plain data; CPU_SET/sched_setaffinity get valid arguments.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if m.role == "plant" || m.role == "ctrl" {
                libc::CPU_SET(cores - 1, &mut set);
            } else {
                for c in 0..cores - 1 {
                    libc::CPU_SET(c, &mut set);
                }
            }
            if libc::sched_setaffinity(m.child.id() as i32, std::mem::size_of_val(&set), &set) != 0
            {
                anyhow::bail!(
                    "cannot pin {} to its cores: {}",
                    m.binary,
                    std::io::Error::last_os_error()
                );
            }
        }
    }
    Ok(())
}

fn signal(member: &Member, sig: i32) {
    if member.exit.is_none() {
        // SAFETY: kill(2) on a child we started and have not reaped.
        unsafe { libc::kill(member.child.id() as i32, sig) };
    }
}

pub fn up(plan: &Plan, config_path: &Path, opts: &UpOptions) -> anyhow::Result<Summary> {
    let settings = plan.settings();
    let stop = StopFlag::install().context("installing signal handlers")?;
    let stops = StopCount::install().context("installing signal handlers")?;
    let report = |role: &str| opts.run_dir.join(format!("{role}.json"));
    let common = |role: &str| -> Vec<String> {
        vec![
            "--config".into(),
            config_path.display().to_string(),
            "--report".into(),
            report(role).display().to_string(),
        ]
    };
    let here = Placement::of(plan, opts)?;
    if here.viewer {
        let flag = if opts.rrd.is_some() {
            "--rrd"
        } else {
            "--viewer"
        };
        require_installed("hil-viewer-bridge", flag)?;
    }
    if here.plant && plan.config.drive.is_some() {
        require_installed("hil-drive-bridge", "a drive in the plant's place")?;
    }
    if here.gateway {
        require_installed("hil-gateway", "a loop across hosts")?;
    }
    let mut members = Vec::new();
    if here.gateway {
        let mut args = common("gateway");
        let host = opts.host.clone().unwrap_or_default();
        args.extend(["--host".into(), host]);
        args.extend(["--logger".into(), opts.logger.to_string()]);
        args.extend(["--viewer".into(), opts.bridge().to_string()]);
        if !opts.rt_priority {
            args.extend(["--fifo-priority".into(), "0".into()]);
        }
        members.push(spawn("gateway", "hil-gateway", &args)?);
    }
    let logger_args = |part: usize| {
        let mut args = common("logger");
        args.extend([
            "--mcap".into(),
            part_path(&opts.mcap, part).display().to_string(),
        ]);
        if part > 0 {
            let earlier = part_path(&opts.mcap, part - 1);
            args.extend(["--continues".into(), earlier.display().to_string()]);
        }
        args
    };
    // The recording's files: one, unless the logger died and another continued.
    let mut parts = 1;
    if here.logger {
        members.push(spawn("logger", "hil-logger", &logger_args(0))?);
    }
    if here.viewer {
        let mut args = common("viewer");
        if let Some(rrd) = &opts.rrd {
            args.extend(["--rrd".into(), rrd.display().to_string()]);
        }
        if let Some(url) = &opts.viewer {
            args.extend(["--viewer".into(), url.clone()]);
        }
        if opts.allow_remote {
            args.push("--allow-remote".into());
        }
        members.push(spawn("viewer", "hil-viewer-bridge", &args)?);
    }
    if here.refgen {
        let mut refgen_args = common("refgen");
        if !opts.rt_priority {
            refgen_args.extend(["--fifo-priority".into(), "0".into()]);
        }
        members.push(spawn("refgen", "hil-refgen", &refgen_args)?);
    }
    let hot_spin = ["--hot-spin-us".to_string(), opts.hot_spin_us.to_string()];
    if here.ctrl {
        let mut ctrl_args = common("ctrl");
        ctrl_args.extend(hot_spin.clone());
        if !opts.rt_priority {
            ctrl_args.extend(["--fifo-priority".into(), "0".into()]);
        }
        members.push(spawn("ctrl", "hil-ctrl", &ctrl_args)?);
    }
    if here.plant {
        let mut plant_args = common("plant");
        plant_args.extend(hot_spin);
        plant_args.extend(["--logger".into(), opts.logger.to_string()]);
        if opts.bridge() {
            plant_args.extend(["--extra-subscribers".into(), "1".into()]);
        }
        if !opts.rt_priority {
            plant_args.extend(["--fifo-priority".into(), "0".into()]);
        }
        // A drive behind the bridge takes the plant's place and role; nothing else changes.
        let plant_binary = if plan.config.drive.is_some() {
            "hil-drive-bridge"
        } else {
            "hil-plant"
        };
        members.push(spawn("plant", plant_binary, &plant_args)?);
    }
    if opts.pin {
        pin(&members)?;
    }

    let monitor = LoopNode::join(&settings.name, hil_contract::Role::Supervisor).ok();
    let mut status = monitor
        .as_ref()
        .and_then(|n| n.inbox::<StatusSample>(None, 16, false).ok());
    let show = !opts.quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let (mut plant_tick, mut plant_rate, mut misses, mut rms) = (0.0, 0.0, 0.0, f64::NAN);
    let mut forwarded_stop = false;
    let mut forwarded_quick = false;
    let mut failure: Option<String> = None;
    let mut last_line = Instant::now();
    loop {
        // A second Ctrl-C asks for a quick stop: the clock master stops the loop and sends a
        // drive the CiA 402 quick stop (a quick stop is a stop too, so it is sent alone).
        let quick = stops.get() >= 2;
        if stop.is_set() && (!forwarded_stop || (quick && !forwarded_quick)) {
            let sig = if quick {
                QUICK_STOP_SIGNAL
            } else {
                libc::SIGINT
            };
            forwarded_stop = true;
            forwarded_quick |= quick;
            if quick && !opts.quiet {
                eprintln!("\nhil up: quick stop: the drive is sent the CiA 402 quick stop");
            }
            match members.iter().find(|m| m.role == "plant") {
                Some(plant) => signal(plant, sig),
                // A host without the clock stops its part; its gateway's going ends the loop
                // on the others, saying so.
                None => members.iter().for_each(|m| signal(m, libc::SIGINT)),
            }
        }
        // Peers notice a dead process too and exit with an error of their own; the one that
        // was killed is the cause, so it is named first when both are seen at once.
        let mut ended = Vec::new();
        for i in 0..members.len() {
            let m = &mut members[i];
            if m.exit.is_none()
                && let Some(status) = m.child.try_wait()?
            {
                m.exit = Some(status);
                if m.role == "logger"
                    && settings.logger_restart
                    && logger_restartable(status, parts, &members)
                {
                    let dead = format!("{} (pid {})", members[i].binary, members[i].child.id());
                    members[i] = spawn("logger", "hil-logger", &logger_args(parts))?;
                    if opts.pin {
                        pin(std::slice::from_ref(&members[i]))?;
                    }
                    eprintln!(
                        "hil up: {dead} {}; hil-logger (pid {}) continues the recording in {}",
                        describe(status),
                        members[i].child.id(),
                        part_path(&opts.mcap, parts).display()
                    );
                    parts += 1;
                    continue;
                }
                let m = &members[i];
                if !status.success() {
                    use std::os::unix::process::ExitStatusExt;
                    ended.push((
                        status.signal().is_none(),
                        format!("{} (pid {}) {}", m.binary, m.child.id(), describe(status)),
                    ));
                }
            }
        }
        ended.sort();
        if failure.is_none() {
            failure = ended.into_iter().next().map(|(_, what)| what);
        }
        if failure.is_some() {
            // The plant first, so that the loop stops applying commands and ends its streams;
            // then the others, which drain what the plant sent and finalise their files.
            let plant_first: Vec<usize> = (0..members.len())
                .filter(|&i| members[i].role == "plant")
                .chain((0..members.len()).filter(|&i| members[i].role != "plant"))
                .collect();
            // A gateway that has not failed may be about to tell why (a link silent for its
            // lease is lost): it gets that long to say so before it is stopped.
            let gateway_grace = plan.config.hosts.as_ref().map_or(Duration::ZERO, |h| {
                Duration::from_millis(2 * h.gateway.lease_ms + 500)
            });
            for i in plant_first {
                let m = &mut members[i];
                if m.role == "gateway" {
                    let deadline = Instant::now() + gateway_grace;
                    while m.exit.is_none() && Instant::now() < deadline {
                        m.exit = m.child.try_wait()?;
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
                signal(m, libc::SIGTERM);
                let deadline = Instant::now() + Duration::from_secs(3);
                while m.exit.is_none() && Instant::now() < deadline {
                    m.exit = m.child.try_wait()?;
                    std::thread::sleep(Duration::from_millis(5));
                }
                if m.exit.is_none() {
                    signal(m, libc::SIGKILL);
                    m.exit = Some(m.child.wait()?);
                }
            }
            break;
        }
        if members.iter().all(|m| m.exit.is_some()) {
            break;
        }
        if let Some(inbox) = status.as_mut() {
            while let Ok(Some(frame)) = inbox.try_next() {
                match StatusReport::of(&frame) {
                    Some(StatusReport::ClockMaster {
                        ticks,
                        misses: m,
                        ticks_per_s,
                    }) => (plant_tick, misses, plant_rate) = (ticks, m, ticks_per_s),
                    Some(StatusReport::Logger { tracking_rms, .. }) => rms = tracking_rms,
                    Some(
                        StatusReport::Publisher { .. }
                        | StatusReport::ClockTiming { .. }
                        | StatusReport::Buffer { .. },
                    )
                    | None => {}
                }
            }
        }
        if show && last_line.elapsed() > Duration::from_millis(200) {
            last_line = Instant::now();
            let mut err = std::io::stderr();
            let _ = write!(
                err,
                "\r\x1b[2K tick {:>9}/{}  {:>9.0} ticks/s  misses {:>5}  rms error {:.3e}  {:.1} s",
                plant_tick as u64,
                plan.ticks,
                plant_rate,
                misses as u64,
                rms,
                started.elapsed().as_secs_f64()
            );
            let _ = err.flush();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if show {
        eprint!("\r\x1b[2K");
    }
    let parts: Vec<PathBuf> = (0..parts).map(|n| part_path(&opts.mcap, n)).collect();
    recover_dead_parts(&parts)?;
    if let Some(f) = failure {
        // The plant's own count is exact; the status line's is up to 100 ms old.
        let last_tick = ProcessReport::read(&opts.run_dir.join("plant.json"))
            .ok()
            .and_then(|r| match r.details {
                Details::ClockMaster(m) => Some(m.ticks),
                _ => None,
            })
            .unwrap_or(plant_tick as u64);
        let kept = if here.logger {
            format!("; recording {} finalised", opts.mcap.display())
        } else {
            String::new()
        };
        bail!(
            "loop `{}` failed: {f} at tick {last_tick}{kept}",
            settings.name
        );
    }
    let mut summary = summarise(plan, opts, &here, &members, started.elapsed().as_secs_f64())?;
    if parts.len() > 1 {
        merge_parts(plan, &parts, &mut summary)?;
    }
    Ok(summary)
}

/// How often `hil up` starts a new logger in a dead one's place during one run: a logger that
/// keeps dying has a cause a restart does not remove.
const LOGGER_RESTARTS: usize = 3;

/// A logger that was killed or crashed (not one that failed with an error of its own, which
/// would fail again) while every other process still runs is replaced.
fn logger_restartable(status: ExitStatus, parts: usize, members: &[Member]) -> bool {
    use std::os::unix::process::ExitStatusExt;
    status.signal().is_some()
        && parts <= LOGGER_RESTARTS
        && members
            .iter()
            .all(|m| m.role == "logger" || m.exit.is_none())
}

/// Each part whose logger died (all but the last) gets the summary and index its writer never
/// wrote, in place: every complete message is kept.
fn recover_dead_parts(parts: &[PathBuf]) -> anyhow::Result<()> {
    for part in &parts[..parts.len().saturating_sub(1)] {
        let whole = part.with_extension("mcap.recovering");
        hil_logger::recover(part, &whole)
            .with_context(|| format!("recovering {}", part.display()))?;
        std::fs::rename(&whole, part)
            .with_context(|| format!("replacing {} by its recovered copy", part.display()))?;
    }
    Ok(())
}

/// The summary of a recording in parts: what every part holds together, the tracking error
/// over all of it.
fn merge_parts(plan: &Plan, parts: &[PathBuf], summary: &mut Summary) -> anyhow::Result<()> {
    let recordings = parts
        .iter()
        .map(|p| hil_logger::Recording::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let merged = Merged::of(&recordings);
    for stream in plan.recorded() {
        let held = merged
            .stream(stream.name())
            .map_or(0, |m| m.held(summary.ticks));
        let counts = summary
            .streams
            .entry(stream.name().to_string())
            .or_default();
        // The last part's own count was taken as the recording's; the parts' together replace it.
        let (alone, together) = (
            summary.ticks.saturating_sub(counts.logged),
            summary.ticks.saturating_sub(held),
        );
        summary.lost = summary.lost.saturating_sub(alone) + together;
        counts.logged = held;
        if let Some(m) = merged.stream(stream.name()) {
            summary.part_disagreements += m.disagreements;
        }
    }
    let (sensor, reference) = plan.tracked;
    summary.tracking = merged.tracking(
        &plan.tracked_signal,
        (Stream::Sensor.name(), sensor),
        (Stream::Reference.name(), reference),
    );
    summary.recording_parts = parts.iter().map(|p| p.display().to_string()).collect();
    Ok(())
}

/// Which of the loop's processes run on this host: all of them, or the layout's share.
pub struct Placement {
    plant: bool,
    ctrl: bool,
    refgen: bool,
    logger: bool,
    viewer: bool,
    gateway: bool,
}

impl Placement {
    fn of(plan: &Plan, opts: &UpOptions) -> anyhow::Result<Placement> {
        let Some(layout) = &plan.config.hosts else {
            if let Some(host) = &opts.host {
                bail!(BadInput(format!(
                    "--host {host}: the loop has no [hosts.<name>] layout; it runs on one host"
                )));
            }
            return Ok(Placement {
                plant: true,
                ctrl: true,
                refgen: true,
                logger: opts.logger,
                viewer: opts.bridge(),
                gateway: false,
            });
        };
        let Some(name) = &opts.host else {
            bail!(BadInput(format!(
                "the loop runs on hosts {}: say which one this is with --host NAME",
                layout.names().join(", ")
            )));
        };
        let host = layout.host(name).map_err(BadInput::from_display)?;
        let placed = |role: Role| layout.hosts().iter().any(|h| h.runs.contains(&role));
        let here = |role: Role| layout.runs_on(host, role);
        let recorder = |role: Role, wanted: bool| here(role) && (placed(role) || wanted);
        let viewer = recorder(Role::Viewer, opts.bridge());
        if viewer && !opts.bridge() {
            bail!(BadInput(format!(
                "the layout places the viewer bridge on host `{name}`: give --rrd FILE or --viewer URL"
            )));
        }
        let crossings = plan.crossings(host, opts.logger, opts.bridge());
        Ok(Placement {
            plant: here(Role::Plant),
            ctrl: here(Role::Controller),
            refgen: here(Role::ReferenceGenerator),
            logger: recorder(Role::Logger, opts.logger),
            viewer,
            gateway: !crossings.exports.is_empty() || !crossings.imports.is_empty(),
        })
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with code {code}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "ended".to_string(),
    }
}

fn summarise(
    plan: &Plan,
    opts: &UpOptions,
    here: &Placement,
    members: &[Member],
    wall_s: f64,
) -> anyhow::Result<Summary> {
    let mut summary = Summary::for_plan("hil up", plan);
    let mut reports = Vec::new();
    for m in members {
        let path = opts.run_dir.join(format!("{}.json", m.role));
        reports.push(
            ProcessReport::read(&path)
                .with_context(|| format!("{} left no report at {}", m.binary, path.display()))?,
        );
    }
    let streams = plan.recorded();
    for r in &reports {
        for (stream, n) in &r.published {
            summary
                .streams
                .entry(stream.name().to_string())
                .or_default()
                .published = *n;
        }
        for (stream, n) in &r.received {
            summary
                .streams
                .entry(stream.name().to_string())
                .or_default()
                .received
                .insert(r.process.clone(), *n);
        }
        summary.backpressure_events += r.backpressure_events;
        summary.processes.insert(
            r.process.clone(),
            ProcessFigures {
                pid: r.pid,
                cpu_s: r.cpu_user_s + r.cpu_system_s,
                involuntary_switches: r.involuntary_switches,
                voluntary_switches: r.voluntary_switches,
            },
        );
        match &r.details {
            Details::ClockMaster(m) => {
                summary.ticks = m.ticks;
                summary.wall_s = m.wall_s;
                summary.stopped_by_signal = m.stopped_by_signal;
                summary.deadline_misses = m.side.deadline_misses;
                summary.misses_steal = m.misses_steal;
                summary.misses_held_off = m.misses_held_off;
                summary.misses_loop = Some(m.misses_loop);
                summary.host_steal_ms = m.host_steal_ms;
                summary.late_commands = m.late_commands;
                summary.wake_lateness_ns = m.side.wake_lateness_ns;
                summary.sensor_to_command_ns = m.sensor_to_command_ns;
                summary.realtime_note = m.realtime.as_ref().map(|g| g.note.clone());
                summary.link = m.side.link.clone();
            }
            Details::Logger(l) => {
                summary.tracking = l.tracking.clone();
                for (stream, n) in &l.written {
                    summary
                        .streams
                        .entry(stream.name().to_string())
                        .or_default()
                        .logged = *n;
                }
                summary.mcap = Some(l.mcap.clone());
            }
            Details::Viewer(v) => summary.rrd = v.rrd.clone(),
            Details::Gateway(g) => summary.gateway = Some(g.clone()),
            Details::Counts => {}
        }
    }
    if !here.plant {
        // The clock runs on another host: this host's recording says how many ticks it ran,
        // and the supervisor how long its part took.
        summary.ticks = summary.streams.get("sensor").map_or(0, |s| {
            s.logged
                .max(s.received.values().copied().max().unwrap_or(0))
        });
        summary.wall_s = wall_s;
    }
    summary.ticks_per_s = summary.ticks as f64 / summary.wall_s.max(1e-9);
    // Every recorded stream must hold every tick the plant ran, in the MCAP file and in the
    // viewer bridge alike.
    for s in &streams {
        let counts = summary.streams.get(s.name()).cloned().unwrap_or_default();
        if here.logger {
            summary.lost += summary.ticks.saturating_sub(counts.logged);
        }
        if here.viewer {
            let viewed = counts.received.get("viewer").copied().unwrap_or(0);
            summary.lost += summary.ticks.saturating_sub(viewed);
        }
    }
    if plan.settings().mode == Mode::Lockstep {
        summary.realtime_note = None;
    }
    Ok(summary)
}
