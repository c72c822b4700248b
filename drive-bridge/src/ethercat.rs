//! The bridge as an EtherCAT MainDevice (`ethercrab`): it brings the bus to OP, maps the
//! drive's PDOs (the hil objects of [`hil_ethercat::servo`]: the rig's signals as REAL64 with
//! the cycle they belong to), walks CiA 402 to "operation enabled", and exchanges process data
//! twice per tick: one exchange reads feedback k, one writes command k.
//!
//! The drive runs synchronous with the SM2 event: a new output image carrying the command of
//! the cycle it is in is one drive cycle. Lockstep: a lost frame is exchanged again until the
//! feedback of the tick comes, so the run is the simulated plant's. Real time: this process's
//! clock paces the ticks; a frame that does not come back within the PDU timeout is lost,
//! its tick goes on held, and the drive's cycle then lags the loop's tick by the commands it
//! missed, which the summary reports.
//!
//! Frames travel on this process's own TX/RX thread, not ethercrab's task: a reply that comes
//! after its timeout is counted and dropped here, where ethercrab's task would end.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use ethercrab::subdevice_group::Op;
use ethercrab::{
    MainDevice, MainDeviceConfig, PduRx, PduStorage, PduTx, RetryBehaviour, SubDeviceGroup,
    Timeouts,
};
use hil_drive_link::cia402::{MODE_CST, State, controlword};
use hil_drive_link::{DriveConfig, OnFault};
use hil_ethercat::od::Mapped;
use hil_ethercat::servo::{self, NO_CYCLE};
use hil_ethercat::socket::{RawSocket, WakeFd, Woken};
use hil_services::clock::{now_ns, sleep_until_ns};
use hil_services::master::{Command, PlantSide, Sensed, SideError, SidePorts};
use hil_services::stats::{Distribution, Percentiles};
use hil_services::stop::StopFlag;
use hil_services::{Frame, MAX_SIGNALS};

const MAX_SUBDEVICES: usize = 2;
const MAX_PDI: usize = 512;
const MAX_FRAMES: usize = 16;
/// One frame slot, Ethernet header included: within a 1500-byte MTU.
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);
static PDU_STORAGE: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();
/// One SubDevice with inputs and outputs: +1 for the read, +2 for the write of the LRW.
const EXPECTED_WKC: u16 = 3;

type Group = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, ethercrab::DefaultLock, Op>;

/// What the loop needs of the bus.
pub struct BusSetup {
    pub interface: String,
    pub rig: String,
    pub sensor_len: usize,
    pub inputs: usize,
    pub dt_ns: u64,
    pub realtime: bool,
    pub deadline_fraction: f64,
    pub drive: DriveConfig,
    /// SCHED_FIFO priority of the frame thread in real time (it is on the critical path).
    pub fifo_priority: Option<i32>,
}

/// Counts of the bus, as the summary reports them.
#[derive(Debug, Default, serde::Serialize)]
struct BusCounts {
    link: String,
    subdevice: String,
    /// Process data exchanges (two per tick).
    exchanges: u64,
    /// Exchanges whose frame did not come back within the PDU timeout.
    lost: u64,
    /// Replies that came after their timeout (dropped).
    late_replies: u64,
    /// Exchanges whose working counter was not 3.
    wkc_errors: u64,
    /// Ticks that went on with the sensor sample held (real time: a lost exchange).
    held: u64,
    /// Lockstep: exchanges repeated because the tick's feedback had not come.
    retransmissions: u64,
    /// Real time: commands the controller did not have by the deadline (the last one held).
    not_sent: u64,
    /// Real time: loop ticks minus drive cycles at the end (commands the drive never got).
    drive_cycle_lag: i64,
    faults: Vec<FaultEvent>,
    recoveries: u64,
    /// Exchange round trip.
    rtt_ns: Percentiles,
    /// Real time: start of the tick's first exchange after its scheduled time.
    cycle_late_ns: Percentiles,
}

#[derive(Debug, Clone, serde::Serialize)]
struct FaultEvent {
    tick: u64,
    error_code: u16,
    state: String,
}

/// The tick's timing, completed when the next feedback says what the drive applied.
#[derive(Debug, Clone, Copy)]
struct Draft {
    tick: u64,
    late_us: f64,
    latency_us: f64,
    held: bool,
    rtt_us: f64,
}

/// Where the loop's values lie in the process images.
struct Layout {
    controlword: usize,
    command_cycle: usize,
    inputs: Vec<usize>,
    statusword: usize,
    error_code: usize,
    feedback_cycle: usize,
    applied_cycle: usize,
    sensors: Vec<usize>,
}

impl Layout {
    fn of(rx: &[Mapped], tx: &[Mapped]) -> Option<Layout> {
        let at = |image: &[Mapped], index, sub| servo::offset_of(image, index, sub).map(|o| o.0);
        let inputs = (1..=rx.len() as u8)
            .map_while(|s| at(rx, servo::COMMAND_INPUTS, s))
            .collect();
        let sensors = (1..=tx.len() as u8)
            .map_while(|s| at(tx, servo::SENSOR_SIGNALS, s))
            .collect();
        Some(Layout {
            controlword: at(rx, servo::CONTROLWORD, 0)?,
            command_cycle: at(rx, servo::COMMAND_CYCLE, 0)?,
            inputs,
            statusword: at(tx, servo::STATUSWORD, 0)?,
            error_code: at(tx, servo::ERROR_CODE, 0)?,
            feedback_cycle: at(tx, servo::FEEDBACK_CYCLE, 0)?,
            applied_cycle: at(tx, servo::APPLIED_CYCLE, 0)?,
            sensors,
        })
    }
}

/// What one exchange brought back.
#[derive(Debug, Clone, Copy)]
struct Feedback {
    statusword: u16,
    error_code: u16,
    cycle: u32,
    applied: u32,
}

pub struct EthercatDrive {
    setup: BusSetup,
    md: &'static MainDevice<'static>,
    group: Group,
    layout: Layout,
    late_replies: Arc<AtomicU64>,
    counts: BusCounts,
    rtt: Distribution,
    cycle_late: Distribution,
    state: State,
    /// The last command written: tick, inputs.
    command: (u32, [f64; MAX_SIGNALS]),
    last_values: [f64; MAX_SIGNALS],
    last_feedback: Option<Feedback>,
    origin_ns: u64,
    /// Commands the loop gave the drive (one per tick).
    ticks: u64,
    /// Real time: ticks in a row whose exchange was lost.
    silent_ticks: u32,
    draft: Option<Draft>,
    late_us: f64,
}

fn bus_err(what: &str, link: &str, e: ethercrab::error::Error) -> SideError {
    format!("{link}: {what}: {e}").into()
}

impl EthercatDrive {
    /// Brings the bus to OP with the drive's PDOs mapped for the loop.
    pub fn open(setup: BusSetup) -> Result<EthercatDrive, SideError> {
        let link = format!("ethercat://{}", setup.interface);
        let socket = RawSocket::open(&setup.interface).map_err(|e| format!("{link}: {e}"))?;
        let (tx, rx, pdu_loop) = PDU_STORAGE
            .try_split()
            .map_err(|_| format!("{link}: the bus is already open in this process"))?;
        // One timeout serves start-up and the cycle (ethercrab has one per MainDevice). Real
        // time: a lost frame costs a few ticks, not more. Lockstep: long enough that a busy
        // machine's late reply is rare (a late reply is dropped and its exchange repeated).
        let pdu = if setup.realtime {
            Duration::from_nanos((4 * setup.dt_ns).max(5_000_000))
        } else {
            Duration::from_millis(20)
        };
        let timeouts = Timeouts {
            state_transition: Duration::from_secs_f64(setup.drive.timeout_s.max(1.0)),
            pdu,
            eeprom: Duration::from_millis(200),
            wait_loop_delay: Duration::from_millis(1),
            mailbox_echo: Duration::from_millis(500),
            mailbox_response: Duration::from_millis(2000),
        };
        let config = MainDeviceConfig {
            dc_static_sync_iterations: 0,
            retry_behaviour: RetryBehaviour::None,
        };
        let md: &'static MainDevice<'static> =
            Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, config)));
        let late_replies = Arc::new(AtomicU64::new(0));
        spawn_tx_rx(
            socket,
            tx,
            rx,
            Arc::clone(&late_replies),
            setup.fifo_priority,
        )
        .map_err(|e| format!("{link}: starting the frame thread: {e}"))?;
        let group = smol::block_on(
            md.init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now),
        )
        .map_err(|e| bus_err("scanning the bus", &link, e))?;
        if group.is_empty() {
            return Err(format!("{link}: no EtherCAT SubDevice answers on the bus").into());
        }
        let subdevice = {
            let sd = group
                .subdevice(md, 0)
                .map_err(|e| bus_err("the first SubDevice", &link, e))?;
            let name = sd.name().to_string();
            let id = sd.identity();
            if id.vendor_id == servo::EMULATED.vendor
                && !name.ends_with(&format!("({})", setup.rig))
            {
                return Err(format!(
                    "{link}: the drive is `{name}`, the loop is configured for rig `{}`",
                    setup.rig
                )
                .into());
            }
            smol::block_on(configure(&sd, &setup)).map_err(|e| match e {
                Configure::Bus(what, e) => bus_err(what, &link, e),
                Configure::Signals(what) => format!("{link}: {what}").into(),
            })?;
            format!(
                "{name} (vendor {:#010x}, product {:#010x})",
                id.vendor_id, id.product_id
            )
        };
        let group = smol::block_on(group.into_op(md))
            .map_err(|e| bus_err("bringing the bus to OP", &link, e))?;
        let (rx_map, tx_map) = servo::default_mapping(setup.sensor_len, setup.inputs);
        let layout = Layout::of(&rx_map, &tx_map).ok_or("the default mapping lacks an object")?;
        Ok(EthercatDrive {
            counts: BusCounts {
                link,
                subdevice,
                ..Default::default()
            },
            setup,
            md,
            group,
            layout,
            late_replies,
            rtt: Distribution::default(),
            cycle_late: Distribution::default(),
            state: State::SwitchOnDisabled,
            command: (NO_CYCLE, [0.0; MAX_SIGNALS]),
            last_values: [0.0; MAX_SIGNALS],
            last_feedback: None,
            origin_ns: 0,
            ticks: 0,
            silent_ticks: 0,
            draft: None,
            late_us: 0.0,
        })
    }

    /// One process data exchange with `word` and the current command; `None`: the frame was
    /// lost (no reply within the PDU timeout).
    fn exchange(&mut self, word: u16) -> Result<Option<Feedback>, SideError> {
        let link = &self.counts.link;
        {
            let sd = self
                .group
                .subdevice(self.md, 0)
                .map_err(|e| bus_err("the drive", link, e))?;
            let mut io = sd.io_raw_mut();
            let out = io.outputs();
            let l = &self.layout;
            put(out, l.controlword, &word.to_le_bytes());
            put(out, l.command_cycle, &self.command.0.to_le_bytes());
            for (i, &at) in l.inputs.iter().enumerate() {
                put(out, at, &self.command.1[i].to_le_bytes());
            }
        }
        self.counts.exchanges += 1;
        let sent = now_ns();
        let response = match smol::block_on(self.group.tx_rx(self.md)) {
            Ok(r) => r,
            Err(ethercrab::error::Error::Timeout(_)) => {
                self.counts.lost += 1;
                return Ok(None);
            }
            Err(e) => return Err(bus_err("exchanging process data", link, e)),
        };
        self.rtt.record(now_ns() - sent);
        if response.working_counter != EXPECTED_WKC {
            self.counts.wkc_errors += 1;
        }
        let sd = self
            .group
            .subdevice(self.md, 0)
            .map_err(|e| bus_err("the drive", link, e))?;
        let io = sd.io_raw();
        let input = io.inputs();
        let l = &self.layout;
        let feedback = Feedback {
            statusword: get_u16(input, l.statusword),
            error_code: get_u16(input, l.error_code),
            cycle: get_u32(input, l.feedback_cycle),
            applied: get_u32(input, l.applied_cycle),
        };
        for (i, &at) in l.sensors.iter().enumerate() {
            self.last_values[i] = get_f64(input, at);
        }
        Ok(Some(feedback))
    }

    /// The drive's state from its statusword: faults are counted; back in "operation enabled"
    /// after one is a recovery. Returns why the loop must end, by policy.
    fn observe_state(&mut self, tick: u64, f: &Feedback) -> Option<String> {
        let state = State::from_statusword(f.statusword);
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
        (state != State::OperationEnabled && self.setup.drive.on_fault == OnFault::Stop).then(|| {
            format!(
                "the drive at {} left operation enabled at tick {tick}: {state}, error code {:#06x}",
                self.counts.link, f.error_code
            )
        })
    }

    fn timeout_ns(&self) -> u64 {
        (self.setup.drive.timeout_s * 1e9) as u64
    }

    /// Publishes a tick's timing once the next feedback says what the drive applied.
    fn complete(
        &mut self,
        d: Draft,
        next: Option<&Feedback>,
        ports: &mut SidePorts,
    ) -> Result<(), SideError> {
        let (applied, word, error) = match next {
            Some(f) if f.applied != NO_CYCLE => (i64::from(f.applied), f.statusword, f.error_code),
            Some(f) => (-1, f.statusword, f.error_code),
            None => (-1, 0, 0),
        };
        let missed = applied != d.tick as i64;
        let c = &self.counts;
        let mut frame = Frame::new(
            d.tick,
            d.tick * self.setup.dt_ns,
            &[
                d.late_us,
                d.latency_us,
                f64::from(u8::from(missed)),
                applied as f64,
                d.rtt_us,
                f64::from(word),
                f64::from(error),
                f64::from(u8::from(d.held)),
                c.held as f64,
                0.0,
                0.0,
                self.late_replies.load(Ordering::Relaxed) as f64,
                c.wkc_errors as f64,
                c.retransmissions as f64,
            ],
        );
        if missed {
            frame.flags |= Frame::HELD;
        }
        if let Some(timing) = ports.timing.as_mut() {
            timing.send(frame)?;
        }
        Ok(())
    }

    fn finish_counts(&mut self) {
        self.counts.late_replies = self.late_replies.load(Ordering::Relaxed);
        self.counts.rtt_ns = self.rtt.percentiles();
        self.counts.cycle_late_ns = self.cycle_late.percentiles();
    }
}

enum Configure {
    Bus(&'static str, ethercrab::error::Error),
    Signals(String),
}

/// PRE-OP: checks the drive carries the rig's signals, maps the loop's PDOs and sets the
/// cycle time.
async fn configure<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    setup: &BusSetup,
) -> Result<(), Configure>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    let bus = |what| move |e| Configure::Bus(what, e);
    let sensors: u8 = sd.sdo_read(servo::SENSOR_SIGNALS, 0).await.map_err(bus(
        "reading 0x2100:00 (sensor signals; the drive needs the hil objects)",
    ))?;
    let inputs: u8 = sd.sdo_read(servo::COMMAND_INPUTS, 0).await.map_err(bus(
        "reading 0x2200:00 (command inputs; the drive needs the hil objects)",
    ))?;
    if usize::from(sensors) != setup.sensor_len || usize::from(inputs) < setup.inputs {
        return Err(Configure::Signals(format!(
            "the drive reports {sensors} feedback signals and {inputs} command inputs, rig `{}` \
             has {} and {}",
            setup.rig, setup.sensor_len, setup.inputs
        )));
    }
    let (rx, tx) = servo::default_mapping(setup.sensor_len, setup.inputs);
    for (assign, pdo, image) in [
        (servo::RXPDO_ASSIGN, servo::RXPDO, &rx),
        (servo::TXPDO_ASSIGN, servo::TXPDO, &tx),
    ] {
        let map = bus("writing the PDO mapping");
        sd.sdo_write(assign, 0, 0u8).await.map_err(map)?;
        sd.sdo_write(pdo, 0, 0u8).await.map_err(map)?;
        for (i, m) in image.iter().enumerate() {
            sd.sdo_write(pdo, i as u8 + 1, m.word())
                .await
                .map_err(map)?;
        }
        sd.sdo_write(pdo, 0, image.len() as u8).await.map_err(map)?;
        sd.sdo_write(assign, 1, pdo).await.map_err(map)?;
        sd.sdo_write(assign, 0, 1u8).await.map_err(map)?;
    }
    let sync = bus("writing the sync manager parameters (0x1C32)");
    sd.sdo_write(servo::SM2_PARAMETERS, 1, servo::SYNC_SM2)
        .await
        .map_err(sync)?;
    sd.sdo_write(servo::SM2_PARAMETERS, 2, setup.dt_ns as u32)
        .await
        .map_err(sync)?;
    let mode = bus("writing the mode of operation (0x6060)");
    sd.sdo_write(servo::MODES_OF_OPERATION, 0, MODE_CST)
        .await
        .map_err(mode)?;
    Ok(())
}

fn put(buf: &mut [u8], at: usize, bytes: &[u8]) {
    if let Some(dst) = buf.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

fn get_u16(buf: &[u8], at: usize) -> u16 {
    buf.get(at..at + 2)
        .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]))
}

fn get_u32(buf: &[u8], at: usize) -> u32 {
    buf.get(at..at + 4)
        .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn get_f64(buf: &[u8], at: usize) -> f64 {
    buf.get(at..at + 8).map_or(0.0, |b| {
        let mut w = [0u8; 8];
        w.copy_from_slice(b);
        f64::from_le_bytes(w)
    })
}

/// Wakes the frame thread when ethercrab has a frame to send.
struct EventWaker(WakeFd);

impl std::task::Wake for EventWaker {
    fn wake(self: Arc<Self>) {
        self.0.signal();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        self.0.signal();
    }
}

/// The frame thread: sends what ethercrab queues, hands it what comes back. A reply ethercrab
/// no longer waits for (it came after its timeout) is counted in `late` and dropped.
fn spawn_tx_rx(
    socket: RawSocket,
    mut tx: PduTx<'static>,
    mut rx: PduRx<'static>,
    late: Arc<AtomicU64>,
    fifo_priority: Option<i32>,
) -> std::io::Result<()> {
    let waker = Arc::new(EventWaker(WakeFd::new()?));
    let started = Arc::new(AtomicBool::new(false));
    let ready = Arc::clone(&started);
    std::thread::Builder::new()
        .name("ethercat-frames".into())
        .spawn(move || {
            if let Some(priority) = fifo_priority {
                let grant = hil_services::clock::request_realtime(priority);
                if grant.fifo_priority.is_none() {
                    eprintln!("hil-drive-bridge: frame thread: {}", grant.note);
                }
            }
            let wake = std::task::Waker::from(Arc::clone(&waker));
            tx.replace_waker(&wake);
            ready.store(true, Ordering::Release);
            let mut buf = vec![0u8; 1536];
            loop {
                // ethercrab takes the waker when it wakes it: register it again every round.
                tx.replace_waker(&wake);
                if tx.should_exit() {
                    return;
                }
                while let Some(frame) = tx.next_sendable_frame() {
                    let sent = frame.send_blocking(|bytes| {
                        socket
                            .send(bytes)
                            .map(|()| bytes.len())
                            .map_err(|_| ethercrab::error::Error::SendFrame)
                    });
                    if sent.is_err() {
                        // The frame times out on ethercrab's side, which counts it lost.
                        continue;
                    }
                }
                match socket.recv_or_wake(&mut buf, waker.0.fd(), now_ns() + 100_000_000) {
                    Ok(Woken::Frame(n)) => {
                        if rx.receive_frame(&buf[..n]).is_err() {
                            late.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Ok(Woken::Wake | Woken::Timeout) => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                }
            }
        })?;
    while !started.load(Ordering::Acquire) {
        std::thread::yield_now();
    }
    Ok(())
}

impl PlantSide for EthercatDrive {
    fn noun(&self) -> &'static str {
        "the drive"
    }

    fn pacer(&self) -> Option<String> {
        None
    }

    fn start(&mut self) -> Result<(), SideError> {
        let until = now_ns() + self.timeout_ns();
        while now_ns() < until {
            let word = self.state.towards_enabled();
            if let Some(f) = self.exchange(word)? {
                self.state = State::from_statusword(f.statusword);
                self.last_feedback = Some(f);
                if self.state == State::OperationEnabled {
                    self.origin_ns = now_ns();
                    return Ok(());
                }
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Err(format!(
            "{}: the drive does not reach operation enabled within {:.1} s",
            self.counts.link, self.setup.drive.timeout_s
        )
        .into())
    }

    fn sense(
        &mut self,
        tick: u64,
        values: &mut [f64],
        ports: &mut SidePorts,
        stop: &StopFlag,
    ) -> Result<Option<Sensed>, SideError> {
        let dt_ns = self.setup.dt_ns;
        let word = self.state.towards_enabled();
        let (feedback, fresh) = if self.setup.realtime {
            let due = self.origin_ns + tick * dt_ns;
            sleep_until_ns(due);
            let late = now_ns().saturating_sub(due);
            if tick > 0 {
                self.cycle_late.record(late);
            }
            self.late_us = late as f64 * 1e-3;
            let got = self.exchange(word)?;
            self.silent_ticks = if got.is_some() {
                0
            } else {
                self.silent_ticks + 1
            };
            if self.silent_ticks >= self.setup.drive.watchdog_cycles {
                let after = tick.saturating_sub(u64::from(self.silent_ticks));
                return Err(match self.setup.drive.on_fault {
                    OnFault::Stop => format!(
                        "no feedback from the drive at {} for {} cycles after tick {after}",
                        self.counts.link, self.silent_ticks
                    ),
                    OnFault::Recover => format!(
                        "the drive at {} stayed silent for {} cycles after tick {after}",
                        self.counts.link, self.silent_ticks
                    ),
                }
                .into());
            }
            let fresh = match (&got, &self.last_feedback) {
                (Some(f), Some(last)) => tick == 0 || f.cycle != last.cycle,
                (Some(_), None) => true,
                (None, _) => false,
            };
            (got, fresh)
        } else {
            let until = now_ns() + self.timeout_ns();
            let mut got = None;
            while got.is_none() {
                if stop.is_set() {
                    return Ok(None);
                }
                if now_ns() > until {
                    return Err(format!(
                        "the drive at {} did not answer for {:.1} s after tick {}",
                        self.counts.link,
                        self.setup.drive.timeout_s,
                        tick.saturating_sub(1)
                    )
                    .into());
                }
                match self.exchange(word)? {
                    Some(f) if u64::from(f.cycle) == tick => got = Some(f),
                    Some(_) | None => self.counts.retransmissions += 1,
                }
            }
            (got, true)
        };
        if !fresh {
            self.counts.held += 1;
        }
        if let Some(draft) = self.draft.take() {
            self.complete(draft, feedback.as_ref(), ports)?;
        }
        let end_after = match feedback {
            Some(f) => {
                self.last_feedback = Some(f);
                self.observe_state(tick, &f)
            }
            None => None,
        };
        values.copy_from_slice(&self.last_values[..values.len()]);
        let deadline_ns = (self.setup.realtime && tick > 0).then(|| {
            self.origin_ns + tick * dt_ns + (self.setup.deadline_fraction * dt_ns as f64) as u64
        });
        Ok(Some(Sensed {
            held: !fresh,
            deadline_ns,
            answer: true,
            end_after,
        }))
    }

    fn actuate(&mut self, command: Command<'_>, _ports: &mut SidePorts) -> Result<(), SideError> {
        // The drive runs the cycle it is in: in lockstep that is the tick; in real time it lags
        // the tick by the commands it never got.
        let cycle = if self.setup.realtime {
            self.last_feedback.map_or(0, |f| f.cycle)
        } else {
            command.tick as u32
        };
        match command.inputs {
            Some(inputs) => {
                let n = inputs.len().min(MAX_SIGNALS);
                self.command.1[..n].copy_from_slice(&inputs[..n]);
            }
            None => self.counts.not_sent += 1,
        }
        self.command.0 = cycle;
        self.ticks += 1;
        let sent = now_ns();
        let word = self.state.towards_enabled();
        let _ = self.exchange(word)?;
        self.draft = Some(Draft {
            tick: command.tick,
            late_us: self.late_us,
            latency_us: command.latency_ns as f64 * 1e-3,
            held: command.held,
            rtt_us: now_ns().saturating_sub(sent) as f64 * 1e-3,
        });
        Ok(())
    }

    fn last_tick_done(&mut self, ports: &mut SidePorts) -> Result<(), SideError> {
        let Some(draft) = self.draft.take() else {
            return Ok(());
        };
        let word = self.state.towards_enabled();
        let next = self.exchange(word)?;
        if next.is_some() {
            self.last_feedback = next;
        }
        self.complete(draft, next.as_ref(), ports)
    }

    fn close(&mut self) -> Result<(), SideError> {
        // Torque off, then the bus back to INIT: the drive leaves the cyclic states.
        let _ = self.exchange(controlword::SHUTDOWN);
        if let Some(f) = self.last_feedback {
            self.counts.drive_cycle_lag = self.ticks as i64 - i64::from(f.cycle);
        }
        self.finish_counts();
        let group = std::mem::take(&mut self.group);
        let link = self.counts.link.clone();
        smol::block_on(async {
            group
                .into_safe_op(self.md)
                .await?
                .into_pre_op(self.md)
                .await?
                .into_init(self.md)
                .await
        })
        .map_err(|e| bus_err("taking the bus back to INIT", &link, e))?;
        Ok(())
    }

    fn misses(&self) -> u64 {
        self.counts.not_sent
    }

    fn details(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut map = serde_json::Map::new();
        map.insert("deadline_misses".into(), self.counts.not_sent.into());
        map.insert(
            "wake_lateness_ns".into(),
            serde_json::to_value(self.counts.cycle_late_ns).unwrap_or_default(),
        );
        map.insert(
            "link".into(),
            serde_json::to_value(&self.counts).unwrap_or_default(),
        );
        map
    }

    fn summary_line(&self, program: &str, _completed: u64, published: u64, wall_s: f64) -> String {
        let c = &self.counts;
        format!(
            "{program}: {published} ticks in {wall_s:.3} s over {} ({}): {} exchanges, {} lost, \
             {} late replies, {} WKC errors, {} held, {} retransmitted, {} faults, {} recoveries, \
             round trip p50 {:.1} µs p99 {:.1} µs",
            c.link,
            c.subdevice,
            c.exchanges,
            c.lost,
            c.late_replies,
            c.wkc_errors,
            c.held,
            c.retransmissions,
            c.faults.len(),
            c.recoveries,
            c.rtt_ns.p50_ns as f64 * 1e-3,
            c.rtt_ns.p99_ns as f64 * 1e-3,
        )
    }
}
