//! `hil-drive-bridge`: a drive in the plant's place. It publishes the drive's feedback as the
//! loop's sensor samples and sends the controller's commands to the drive, on the same
//! iceoryx2 services as the simulated plant, so that no other process of the loop changes.
//!
//! The drive is the clock: in real-time mode a tick starts when the drive's feedback frame
//! arrives, and the command must be back before the drive's deadline. Feedback that does not
//! come (lost, or overtaken by a later frame) makes the loop go on with the tick's sensor
//! sample held (the last values, flagged); duplicated, reordered and late frames are counted.
//! The timing stream records per tick what the drive applied, the round trip, the statusword
//! and the running counts. In lockstep mode the drive waits for each command and a lost frame
//! is sent again, so that the run is the same as with the simulated plant.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::Parser;
use hil_drive_link::cia402::State;
use hil_drive_link::sequence::{Arrival, SequenceTracker};
use hil_drive_link::session::{Session, Setup};
use hil_drive_link::transport::UdpClient;
use hil_drive_link::{DriveConfig, LinkFrame, OnFault};
use hil_plan::Plan;
use hil_services::clock::{now_ns, request_realtime};
use hil_services::ipc::{Attendance, DRAIN_BUFFER, Inbox, IpcError, LoopNode, Outbox, WaitPolicy};
use hil_services::report::ProcessReport;
use hil_services::sample::STATUS_CLOCK_MASTER;
use hil_services::settings::{BadInput, ClockMasterArgs, LoopArgs, exit_with, parse_cli};
use hil_services::stats::Distribution;
use hil_services::stop::StopFlag;
use hil_services::{
    CommandSample, Frame, FrameError, MAX_SIGNALS, Mode, ReferenceSample, Role, SensorSample,
    StatusSample, Stream, TimingSample,
};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Hardware bridge of a hil loop: a drive in the plant's place"
)]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    #[command(flatten)]
    master: ClockMasterArgs,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with(
        "hil-drive-bridge",
        result.as_ref().err().map(|e| e.as_ref()),
    )
}

/// Counts of the link, as the summary reports them.
#[derive(Debug, Default, serde::Serialize)]
struct LinkCounts {
    link: String,
    /// Ticks whose feedback did not come in time: the loop went on with the sample held.
    held: u64,
    /// Of those, the frames that never came at all.
    lost: u64,
    duplicated: u64,
    reordered: u64,
    /// Feedback later than `late_fraction` of a cycle after its expected arrival.
    late: u64,
    /// Lockstep: commands sent again because their feedback did not come.
    retransmissions: u64,
    corrupt: u64,
    foreign: u64,
    /// Commands the drive did not have by its deadline (its own count).
    drive_missed: u64,
    /// Commands that reached the drive after their deadline (its own count).
    drive_late: u64,
    /// Commands the bridge did not send because the controller missed the bridge's deadline.
    not_sent: u64,
    /// Feedback that was already overtaken by a newer frame when the bridge read it (the
    /// bridge was behind): published, but not answered.
    stale: u64,
    faults: Vec<FaultEvent>,
    recoveries: u64,
    /// Times the drive fell silent for `watchdog_cycles` cycles.
    silences: u64,
    rtt_ns: hil_services::stats::Percentiles,
    feedback_late_ns: hil_services::stats::Percentiles,
}

#[derive(Debug, Clone, serde::Serialize)]
struct FaultEvent {
    tick: u64,
    error_code: u16,
    state: String,
}

/// The timing record of a tick, completed when the next feedback tells what the drive did.
#[derive(Debug, Clone, Copy)]
struct Draft {
    tick: u64,
    late_us: f64,
    latency_us: f64,
    held: bool,
}

/// Everything the tick loop mutates, so that held and fresh ticks go through one path.
struct Bridge<'a> {
    drive: DriveConfig,
    realtime: bool,
    dt_ns: u64,
    deadline_ns: u64,
    inputs: usize,
    sensor_len: usize,
    policy: WaitPolicy,
    stop: &'a StopFlag,
    session: Session<UdpClient>,
    tracker: SequenceTracker,
    sensors: Outbox<SensorSample>,
    timing: Outbox<TimingSample>,
    status: Outbox<StatusSample>,
    references: Inbox<ReferenceSample>,
    commands: Inbox<CommandSample>,
    counts: LinkCounts,
    rtt: Distribution,
    latency: Distribution,
    feedback_late: Distribution,
    last_values: [f64; MAX_SIGNALS],
    /// Minimum of (arrival − k·dt): the link's fixed delay, from which lateness is measured.
    arrival_floor: Option<i128>,
    rtt_floor_ns: u64,
    state: State,
    draft: Option<Draft>,
    /// Frames read while catching up, not yet handled.
    backlog: std::collections::VecDeque<(LinkFrame, u64)>,
    wall_start_ns: u64,
    last_status_ns: u64,
    /// Set when the stop request came while a peer did not answer: the tick was abandoned.
    abandoned: bool,
    /// A sample the loop rejected, recorded in the end markers.
    fault: Option<(Role, FrameError)>,
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let Some(drive) = plan.config.drive.clone() else {
        return Err(BadInput(
            "the loop's configuration has no [drive] section: the bridge needs the drive's \
             address (hil up --plant bridge --drive udp://HOST:PORT)"
                .into(),
        )
        .into());
    };
    let url = drive.validate().map_err(BadInput)?;
    let settings = plan.settings().clone();
    let ticks = plan.ticks;
    let realtime = settings.mode == Mode::Realtime;
    let dt_ns = settings.dt_ns();
    let inputs = plan.inputs;
    let sensor_len = plan.layouts.sensor.len();
    let timeout_ns = (drive.timeout_s * 1e9) as u64;

    let stop = StopFlag::install().context("installing signal handlers")?;
    let transport =
        UdpClient::connect(&url).with_context(|| format!("cannot open a socket to {url}"))?;
    let setup = Setup {
        cycle_ns: dt_ns,
        lockstep: !realtime,
        watchdog_cycles: drive.watchdog_cycles,
        deadline_fraction: settings.deadline_fraction,
        master_timeout_s: drive.timeout_s,
        command_len: inputs,
        rig: plan.config.rig.name().to_string(),
        sensor_len,
    };
    // The drive is asked first: a wrong address or rig fails before the loop waits for it.
    let session = Session::open(transport, setup, timeout_ns)?;

    let node = LoopNode::join(&settings.name, "plant")?;
    let references =
        node.inbox::<ReferenceSample>(Some(plan.layouts.reference.len()), DRAIN_BUFFER, false)?;
    let commands = node.inbox::<CommandSample>(None, DRAIN_BUFFER, true)?;
    let sensors = node.outbox::<SensorSample>(true)?;
    let timing = node.outbox::<TimingSample>(false)?;
    let status = node.outbox::<StatusSample>(false)?;
    let logger = cli.master.recorders();
    node.await_attendance(
        &Attendance {
            needs: vec![
                (Stream::Sensor, 1, 2 + logger),
                (Stream::Command, 1, 1 + logger),
                (Stream::Reference, 1, 2 + logger),
                (Stream::Timing, 1, logger),
            ],
        },
        Duration::from_secs_f64(cli.master.attach_timeout),
        &stop,
    )
    .map_err(anyhow::Error::msg)?;

    let mut bridge = Bridge {
        realtime,
        dt_ns,
        deadline_ns: (settings.deadline_fraction * dt_ns as f64) as u64,
        inputs,
        sensor_len,
        policy: cli.master.wait_policy(),
        stop: &stop,
        session,
        tracker: SequenceTracker::new(ticks),
        sensors,
        timing,
        status,
        references,
        commands,
        counts: LinkCounts {
            link: url.to_string(),
            ..Default::default()
        },
        rtt: Distribution::default(),
        latency: Distribution::default(),
        feedback_late: Distribution::default(),
        last_values: [0.0; MAX_SIGNALS],
        arrival_floor: None,
        rtt_floor_ns: 0,
        state: State::SwitchOnDisabled,
        draft: None,
        backlog: Default::default(),
        wall_start_ns: now_ns(),
        last_status_ns: 0,
        abandoned: false,
        fault: None,
        drive,
    };
    bridge.session.enable(timeout_ns)?;
    bridge.state = State::OperationEnabled;
    let grant = realtime.then(|| request_realtime(cli.master.fifo_priority));
    if let Some(g) = &grant {
        eprintln!(
            "hil-drive-bridge: real-time at {} Hz, {} paces: {}",
            settings.rate_hz,
            bridge.session.describe(),
            g.note
        );
    }
    bridge.wall_start_ns = now_ns();
    bridge.session.start()?;
    let outcome = bridge.run_ticks(ticks);
    // The loop's streams end whatever happened, so that the logger and the viewer finish
    // their files; then the drive is stopped (disabled), then the error, if any, is reported.
    // Each end marker carries the number of samples its stream carried.
    if let Err(e) = &outcome
        && let Some(IpcError::Frame(f)) = e.downcast_ref::<IpcError>()
        && bridge.fault.is_none()
    {
        bridge.fault = Some((Role::DriveBridge, f.clone()));
    }
    let end = |n: u64| match &bridge.fault {
        Some((role, f)) => Frame::end_with_fault(n, n * dt_ns, *role, f),
        None => Frame::end(n, n * dt_ns),
    };
    let ran = bridge.sensors.sent();
    let completed = bridge.timing.sent();
    let (sensor_end, timing_end) = (end(ran), end(completed));
    bridge.sensors.send(sensor_end)?;
    bridge.timing.send(timing_end)?;
    let tracker = &mut bridge.tracker;
    // Frames still in flight: a late copy of a tick that went on held is a reordered frame,
    // not a lost one. Frames past the loop's last tick say nothing about it.
    let last_tick = tracker.expected();
    let stopped = bridge.session.stop(timeout_ns, |f| {
        if f.seq < last_tick {
            let _ = tracker.arrive(f.seq);
        }
    });
    bridge.counts.lost = bridge.tracker.lost();
    bridge.counts.duplicated = bridge.tracker.duplicates;
    bridge.counts.reordered = bridge.tracker.reordered;
    bridge.counts.corrupt = bridge.session.dropped.corrupt;
    bridge.counts.foreign = bridge.session.dropped.foreign;
    bridge.counts.rtt_ns = bridge.rtt.percentiles();
    bridge.counts.feedback_late_ns = bridge.feedback_late.percentiles();
    let wall_s = now_ns().saturating_sub(bridge.wall_start_ns) as f64 * 1e-9;
    let c = &bridge.counts;
    let line = format!(
        "hil-drive-bridge: {ran} ticks in {wall_s:.3} s over {}: {} held ({} lost), {} duplicated, \
         {} reordered, {} late, {} retransmitted, drive missed {}, {} faults, {} recoveries",
        c.link,
        c.held,
        c.lost,
        c.duplicated,
        c.reordered,
        c.late,
        c.retransmissions,
        c.drive_missed,
        c.faults.len(),
        c.recoveries
    );
    if cli.master.report.is_none() {
        eprintln!("{line}");
    }
    if let Some(path) = &cli.master.report {
        let mut report = ProcessReport::new("plant");
        report
            .published
            .insert("sensor".into(), bridge.sensors.sent());
        report
            .published
            .insert("timing".into(), bridge.timing.sent());
        report
            .received
            .insert("command".into(), bridge.commands.received());
        report
            .received
            .insert("reference".into(), bridge.references.received());
        report.backpressure_events =
            bridge.sensors.backpressure_events() + bridge.timing.backpressure_events();
        report.details = serde_json::json!({
            "ticks": ran - u64::from(bridge.abandoned),
            "wall_s": wall_s,
            "stopped_by_signal": stop.is_set(),
            "abandoned_tick": bridge.abandoned.then_some(ran.saturating_sub(1)),
            // The drive's own count is exact; the per-tick flags count unknown ticks as missed.
            "deadline_misses": bridge.counts.drive_missed,
            "late_commands": bridge.commands.late(),
            "wake_lateness_ns": bridge.counts.feedback_late_ns,
            "sensor_to_command_ns": bridge.latency.percentiles(),
            "realtime": grant,
            "link": &bridge.counts,
        });
        report
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    outcome?;
    stopped?;
    Ok(())
}

impl Bridge<'_> {
    fn run_ticks(&mut self, ticks: u64) -> anyhow::Result<()> {
        let mut heard_ns = now_ns();
        let mut silent = false;
        let mut last_resend = now_ns();
        let watchdog_ns = u64::from(self.drive.watchdog_cycles) * self.dt_ns;
        while self.tracker.expected() < ticks && !self.stop.is_set() {
            // Lockstep, and the start of a real-time session: a frame not answered in time is
            // sent again (Start, or the last command).
            let resending = !self.realtime || self.tracker.expected() == 0;
            let wait_until = if resending {
                last_resend + (self.drive.resend_ms * 1e6) as u64
            } else if silent {
                now_ns() + self.dt_ns
            } else {
                heard_ns + watchdog_ns + self.dt_ns / 2
            };
            let next = match self.backlog.pop_front() {
                Some(f) => Some(f),
                None => self.session.next_feedback(Some(wait_until))?,
            };
            let Some((frame, at)) = next else {
                let waited = now_ns().saturating_sub(heard_ns);
                if self.realtime && !resending {
                    if !silent && waited >= watchdog_ns {
                        silent = true;
                        self.counts.silences += 1;
                        self.link_silent(waited)?;
                    } else if silent {
                        self.link_silent(waited)?;
                    }
                } else {
                    if waited > (self.drive.timeout_s * 1e9) as u64 {
                        bail!(
                            "the drive at {} did not answer for {:.1} s after tick {}",
                            self.counts.link,
                            self.drive.timeout_s,
                            self.tracker.expected().saturating_sub(1)
                        );
                    }
                    self.session.resend()?;
                    self.counts.retransmissions += 1;
                    last_resend = now_ns();
                }
                continue;
            };
            heard_ns = at;
            silent = false;
            let skipped = match self.tracker.arrive(frame.seq) {
                Arrival::Fresh { skipped } | Arrival::Beyond { skipped } => skipped,
                Arrival::Duplicate | Arrival::Reordered => continue,
            };
            self.note_drive_counts(&frame);
            for tick in skipped {
                self.counts.held += 1;
                self.tick(tick, None, false)?;
                if self.stop.is_set() {
                    return Ok(());
                }
            }
            if frame.seq >= ticks {
                break;
            }
            // A bridge that fell behind (a scheduling hiccup) answers only the newest cycle:
            // a command for an older one would reach the drive after its deadline anyway.
            if self.realtime {
                while let Some(f) = self.session.next_feedback(None)? {
                    self.backlog.push_back(f);
                }
            }
            let stale = self.backlog.iter().any(|(f, _)| f.seq > frame.seq);
            if stale {
                self.counts.stale += 1;
            }
            self.tick(frame.seq, Some((frame, at)), !stale)?;
            // Silence is counted from when the bridge was ready to hear the next frame.
            last_resend = now_ns();
            heard_ns = last_resend;
        }
        // The last tick's timing needs the next feedback: what the drive did with the command.
        if let Some(draft) = self.draft.take()
            && !self.stop.is_set()
        {
            let until = now_ns() + (self.drive.timeout_s * 1e9) as u64;
            let mut next_resend = now_ns() + (self.drive.resend_ms * 1e6) as u64;
            let mut next = None;
            while now_ns() < until {
                match self.session.next_feedback(Some(next_resend.min(until)))? {
                    Some((f, at)) => match self.tracker.arrive(f.seq) {
                        Arrival::Duplicate | Arrival::Reordered => {}
                        _ => {
                            next = Some((f, at));
                            break;
                        }
                    },
                    None if !self.realtime => {
                        self.session.resend()?;
                        self.counts.retransmissions += 1;
                        next_resend = now_ns() + (self.drive.resend_ms * 1e6) as u64;
                    }
                    None => next_resend = until,
                }
            }
            if let Some((f, _)) = &next {
                self.note_drive_counts(f);
            }
            self.complete(draft, next.as_ref())?;
        }
        Ok(())
    }

    /// No feedback for `waited_ns`, at least `watchdog_cycles` cycles.
    fn link_silent(&self, waited_ns: u64) -> anyhow::Result<()> {
        let after = self.tracker.expected().saturating_sub(1);
        match self.drive.on_fault {
            OnFault::Stop => bail!(
                "no feedback from the drive at {} for {} cycles after tick {after}",
                self.counts.link,
                self.drive.watchdog_cycles
            ),
            OnFault::Recover if waited_ns > (self.drive.timeout_s * 1e9) as u64 => bail!(
                "the drive at {} stayed silent for {:.1} s after tick {after}",
                self.counts.link,
                waited_ns as f64 * 1e-9
            ),
            // Waiting on: frames that resume make the ticks in between held.
            OnFault::Recover => Ok(()),
        }
    }

    fn note_drive_counts(&mut self, f: &LinkFrame) {
        self.counts.drive_missed = self.counts.drive_missed.max(u64::from(f.missed));
        self.counts.drive_late = self.counts.drive_late.max(u64::from(f.late));
    }

    /// One tick of the loop: `feedback` is `None` when the drive's frame for it did not come;
    /// the controller's command goes to the drive only if `answer`.
    fn tick(
        &mut self,
        tick: u64,
        feedback: Option<(LinkFrame, u64)>,
        answer: bool,
    ) -> anyhow::Result<()> {
        if let Some(draft) = self.draft.take() {
            self.complete(draft, feedback.as_ref())?;
        }
        let dt_ns = self.dt_ns;
        let mut late_us = 0.0;
        let (values, held, arrival) = match &feedback {
            Some((f, at)) => {
                let offset = i128::from(*at) - i128::from(tick) * i128::from(dt_ns);
                // Tick 0 is before the drive's clock starts.
                if self.realtime && tick > 0 {
                    // The floor follows a drive clock that runs slower than ours (100 ppm).
                    let floor = self
                        .arrival_floor
                        .map_or(offset, |fl| (fl + i128::from(dt_ns / 10_000)).min(offset));
                    self.arrival_floor = Some(floor);
                    let late_ns = (offset - floor).max(0) as u64;
                    self.feedback_late.record(late_ns);
                    late_us = late_ns as f64 * 1e-3;
                    if late_ns as f64 > self.drive.late_fraction * dt_ns as f64 {
                        self.counts.late += 1;
                    }
                }
                let n = f.values().len().min(self.sensor_len);
                self.last_values[..n].copy_from_slice(&f.values()[..n]);
                (self.last_values, false, *at)
            }
            None => (self.last_values, true, now_ns()),
        };
        let refusal = match &feedback {
            Some((f, _)) => self.observe_state(tick, f),
            None => None,
        };
        let mut sensor = Frame::new(tick, tick * dt_ns, &values[..self.sensor_len]);
        if held {
            sensor.flags |= Frame::HELD;
        }
        self.sensors.send(sensor)?;
        let sent_ns = now_ns();
        // Tick 0 is the start-up tick (the drive waits for command 0 as long as it takes).
        let deadline = (self.realtime && tick > 0)
            .then(|| arrival + self.deadline_ns.saturating_sub(self.rtt_floor_ns));

        let reference = self.references.wait_in_tick(
            &self.policy,
            deadline,
            self.stop,
            "reference generator",
        )?;
        if reference.is_none() {
            if self.stop.is_set() {
                self.abandoned = true;
                return Ok(());
            }
            bail!("the reference generator fell behind the drive's cycle at tick {tick}");
        }
        if self.realtime {
            self.commands.expect_at_least(tick);
        }
        let command =
            self.commands
                .wait_in_tick(&self.policy, deadline, self.stop, "controller")?;
        let latency_us;
        match command {
            Some(c) if c.is_end() => {
                if let Some(reason) = c.fault() {
                    let v = c.values();
                    self.fault = FrameError::from_values(&v[..5])
                        .map(|f| (Role::from_code(v[5] as u8).unwrap_or(Role::Controller), f));
                    bail!("the controller ended the loop at tick {tick}: {reason}");
                }
                bail!("the controller ended the loop at tick {tick}")
            }
            Some(c) => {
                let waited = now_ns().saturating_sub(sent_ns);
                self.latency.record(waited);
                latency_us = waited as f64 * 1e-3;
                if c.values().len() < self.inputs {
                    bail!(
                        "command for tick {tick} has {} signals, the drive needs {}",
                        c.values().len(),
                        self.inputs
                    );
                }
                // A held or stale tick's command answers a cycle the drive has left behind.
                if answer {
                    let word = self.state.towards_enabled();
                    self.session
                        .send_command(tick, word, &c.values()[..self.inputs])?;
                }
            }
            None if self.stop.is_set() && !self.realtime => {
                self.abandoned = true;
                return Ok(());
            }
            None => {
                self.counts.not_sent += 1;
                latency_us = self.deadline_ns as f64 * 1e-3;
            }
        }
        self.draft = Some(Draft {
            tick,
            late_us,
            latency_us,
            held,
        });
        let now = now_ns();
        if now - self.last_status_ns > 100_000_000 {
            self.last_status_ns = now;
            let elapsed_s = (now - self.wall_start_ns) as f64 * 1e-9;
            self.status.send(Frame::new(
                tick + 1,
                (tick + 1) * dt_ns,
                &[
                    STATUS_CLOCK_MASTER,
                    (tick + 1) as f64,
                    self.counts.drive_missed as f64,
                    (tick + 1) as f64 / elapsed_s.max(1e-9),
                ],
            ))?;
        }
        match refusal {
            Some(reason) => Err(anyhow::Error::msg(reason)),
            None => Ok(()),
        }
    }

    /// The drive's state from its statusword: faults are counted; a drive back in "operation
    /// enabled" after one is a recovery. Returns why the loop must end, by policy, once this
    /// tick is complete (so that the recording shows the tick that saw it).
    fn observe_state(&mut self, tick: u64, f: &LinkFrame) -> Option<String> {
        let state = State::from_statusword(f.word);
        let was = self.state;
        self.state = state;
        let faulted = matches!(state, State::Fault | State::FaultReactionActive);
        if faulted && !matches!(was, State::Fault | State::FaultReactionActive) {
            self.counts.faults.push(FaultEvent {
                tick,
                error_code: f.error_code,
                state: state.to_string(),
            });
            eprintln!(
                "hil-drive-bridge: drive fault {:#06x} ({state}) at tick {tick}",
                f.error_code
            );
        }
        if state == State::OperationEnabled && was != State::OperationEnabled {
            self.counts.recoveries += 1;
            eprintln!("hil-drive-bridge: drive enabled again at tick {tick}");
        }
        (state != State::OperationEnabled && self.drive.on_fault == OnFault::Stop).then(|| {
            format!(
                "the drive at {} left operation enabled at tick {tick}: {state}, error code {:#06x}",
                self.counts.link, f.error_code
            )
        })
    }

    /// Publishes a tick's timing once the next feedback says what the drive applied.
    fn complete(&mut self, d: Draft, next: Option<&(LinkFrame, u64)>) -> anyhow::Result<()> {
        let (applied, rtt_us, word, error) = match next {
            Some((f, at)) => {
                let rtt = at.saturating_sub(f.echo_ns).saturating_sub(f.hold_ns);
                if f.echo_ns != 0 && !d.held {
                    self.rtt.record(rtt);
                    self.rtt_floor_ns = if self.rtt_floor_ns == 0 {
                        rtt
                    } else {
                        self.rtt_floor_ns.min(rtt)
                    };
                }
                (f.applied, rtt as f64 * 1e-3, f.word, f.error_code)
            }
            None => (-1, 0.0, 0, 0),
        };
        // Not knowing that the drive applied the command counts as a miss.
        let missed = applied != d.tick as i64;
        let c = &self.counts;
        let mut frame = Frame::new(
            d.tick,
            d.tick * self.dt_ns,
            &[
                d.late_us,
                d.latency_us,
                f64::from(u8::from(missed)),
                applied as f64,
                rtt_us,
                f64::from(word),
                f64::from(error),
                f64::from(u8::from(d.held)),
                c.held as f64,
                self.tracker.duplicates as f64,
                self.tracker.reordered as f64,
                c.late as f64,
                c.drive_late as f64,
                c.retransmissions as f64,
            ],
        );
        if missed {
            frame.flags |= Frame::HELD;
        }
        self.timing.send(frame)?;
        Ok(())
    }
}
