//! The MainDevice's side (feature `maindevice`): an EtherCAT bus with one CiA 402 drive, on
//! `ethercrab`. [`Bus::open`] scans the bus, checks with standard objects only that the drive
//! offers cyclic synchronous torque (0x6502) and has every object the loop's signals travel
//! in, maps the loop's PDOs ([`servo::mapping`]), sets the cycle time and mode and brings the
//! bus to OP;
//! [`Bus::exchange`] is one process data exchange; [`Bus::close`] takes the bus back to INIT.
//!
//! Frames travel on this crate's own frame thread, not ethercrab's task: a reply that comes
//! after its timeout is counted and dropped here, where ethercrab's task would end.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use ethercrab::error::TimeoutError;
use ethercrab::subdevice_group::Op;
use ethercrab::{
    MainDevice, MainDeviceConfig, PduRx, PduStorage, PduTx, RetryBehaviour, SubDeviceGroup,
    Timeouts,
};
use hil_drive_link::OperatingMode;
use hil_transport::clock::{now_ns, request_realtime};

use crate::esi;
use crate::od::Mapped;
use crate::servo;
pub use crate::servo::Carrier;
use crate::socket::{RawSocket, WakeFd, Woken};

mod cyclic;

const MAX_SUBDEVICES: usize = 2;
const MAX_PDI: usize = 512;
const MAX_FRAMES: usize = 16;
/// One frame slot, Ethernet header included: within a 1500-byte MTU.
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);
static PDU_STORAGE: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();
/// One SubDevice with inputs and outputs: +1 for the read, +2 for the write of the LRW.
pub const EXPECTED_WKC: u16 = 3;
/// The process data watchdog time register (ETG.1000.4 §6.3).
const WATCHDOG_TIME: u16 = 0x0420;

type Group = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, ethercrab::DefaultLock, Op>;
type DcGroup = SubDeviceGroup<
    MAX_SUBDEVICES,
    MAX_PDI,
    ethercrab::DefaultLock,
    Op,
    ethercrab::subdevice_group::HasDc,
>;
type Drive<'a> =
    ethercrab::SubDeviceRef<'a, ethercrab::SubDevicePdi<'a, MAX_PDI, ethercrab::DefaultLock>>;

/// The bus in OP, SM-synchronous or on distributed clocks (ethercrab types them apart).
enum OpGroup {
    Sm(Group),
    Dc(DcGroup),
}

impl OpGroup {
    fn drive<'a>(&'a self, md: &'a MainDevice<'a>) -> Result<Drive<'a>, ethercrab::error::Error> {
        match self {
            OpGroup::Sm(g) => g.subdevice(md, 0),
            OpGroup::Dc(g) => g.subdevice(md, 0),
        }
    }

    async fn into_init(self, md: &MainDevice<'_>) -> Result<(), ethercrab::error::Error> {
        match self {
            OpGroup::Sm(g) => g
                .into_safe_op(md)
                .await?
                .into_pre_op(md)
                .await?
                .into_init(md)
                .await
                .map(|_| ()),
            OpGroup::Dc(g) => g
                .into_safe_op(md)
                .await?
                .into_pre_op(md)
                .await?
                .into_init(md)
                .await
                .map(|_| ()),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("ethercat://{interface}: {source}")]
    Socket {
        interface: String,
        source: std::io::Error,
    },
    #[error("ethercat://{interface}: {what}: {detail}")]
    Bus {
        interface: String,
        what: &'static str,
        detail: String,
    },
    #[error("ethercat://{interface}: {reason}")]
    Drive { interface: String, reason: String },
}

/// How to open the bus, and what the loop needs of its drive.
#[derive(Debug, Clone)]
pub struct BusOptions {
    pub interface: String,
    /// What carries each sensor signal and each input, in the rig's layout order, and the
    /// signals' names (for what a refusal says).
    pub sensors: Vec<Carrier>,
    pub inputs: Vec<Carrier>,
    pub sensor_names: Vec<String>,
    pub input_names: Vec<String>,
    pub cycle_ns: u64,
    /// A frame of the cycle not back within this is lost; the way to OP waits at least
    /// [`BRING_UP_PDU_TIMEOUT`] for each of its frames.
    pub pdu_timeout: Duration,
    pub state_timeout: Duration,
    /// SCHED_FIFO priority of the frame thread (it is on the loop's critical path).
    pub fifo_priority: Option<i32>,
    /// Distributed clocks: SYNC0 at `cycle_ns` (0x1C32:01 = 2), else SM-synchronous.
    pub dc: bool,
    /// An emulated drive must say it stands for this rig (its name ends in `(rig)`).
    pub rig: String,
    /// The cyclic synchronous mode the drive is set to (0x6060); the inputs are its set point
    /// in CSV and CSP.
    pub mode: OperatingMode,
    /// The drive's ESI file: its PDOs are chosen from what the file says the drive has (fixed
    /// ones assigned as they are). Without one, the loop's PDOs are written to 0x1600/0x1A00.
    pub esi: Option<esi::EsiFile>,
}

/// What the MainDevice writes in one exchange.
#[derive(Debug, Clone, Copy)]
pub struct Outputs<'a> {
    pub controlword: u16,
    pub inputs: &'a [f64],
}

/// What one exchange brought back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Feedback {
    pub statusword: u16,
    pub error_code: u16,
    pub working_counter: u16,
    /// The drive's AL state as the same frame read it (8: OP), and its AL status code.
    pub al_state: u8,
    pub al_code: u16,
    /// The drive's distributed-clock system time as the frame passed it (0x0910).
    pub dc_time: u64,
}

/// Where the loop's values lie in the process images.
struct Layout {
    controlword: usize,
    inputs: Vec<(usize, Carrier)>,
    statusword: usize,
    /// A drive without 0x603F (CiA 402 makes it optional) reports its faults in the
    /// statusword only.
    error_code: Option<usize>,
    sensors: Vec<(usize, Carrier)>,
}

impl Layout {
    fn of(rx: &[Mapped], tx: &[Mapped], options: &BusOptions) -> Option<Layout> {
        let at = |image: &[Mapped], index, sub| servo::offset_of(image, index, sub).map(|o| o.0);
        let place = |image: &[Mapped], carriers: &[Carrier]| -> Option<Vec<(usize, Carrier)>> {
            carriers
                .iter()
                .map(|c| Some((at(image, c.object.index, c.object.sub)?, *c)))
                .collect()
        };
        let inputs = place(rx, &options.inputs)?;
        let sensors = place(tx, &options.sensors)?;
        Some(Layout {
            controlword: at(rx, servo::CONTROLWORD, 0)?,
            inputs,
            statusword: at(tx, servo::STATUSWORD, 0)?,
            error_code: at(tx, servo::ERROR_CODE, 0),
            sensors,
        })
    }
}

pub struct Bus {
    interface: String,
    /// The process data exchange, on this thread (set once the bus is in OP).
    cyclic: cyclic::CyclicFrame,
    md: &'static MainDevice<'static>,
    group: OpGroup,
    /// SYNC0 as the drive has it (first pulse in system time, period), on distributed clocks.
    pub sync0: Option<(u64, u64)>,
    /// The drive's configured station address (its AL control is written there).
    station: u16,
    layout: Layout,
    frames: Arc<FrameCounts>,
    /// The drive's name and identity, for summaries.
    pub subdevice: String,
    bring_up_retries: u32,
}

impl Bus {
    pub fn open(options: &BusOptions) -> Result<Bus, BusError> {
        let interface = options.interface.clone();
        let bus = |what: &'static str| {
            let interface = interface.clone();
            move |e: ethercrab::error::Error| BusError::Bus {
                interface,
                what,
                detail: e.to_string(),
            }
        };
        let drive = |reason: String| BusError::Drive {
            interface: interface.clone(),
            reason,
        };
        // ethercrab's frames are the bring-up's (and the closing's): the cycle's own frame has
        // its own timeout, so these may wait as long as a busy machine needs.
        let (pdu_loop, timeouts, frames) = open_frames(
            &interface,
            options.pdu_timeout.max(BRING_UP_PDU_TIMEOUT),
            options.state_timeout,
            options.fifo_priority,
        )?;
        let config = MainDeviceConfig {
            dc_static_sync_iterations: 0,
            retry_behaviour: RetryBehaviour::None,
        };
        // The bus's one PDU timeout is the cycle's, a few milliseconds; on a busy machine one
        // frame of the way to OP can take longer. Bring-up is a sequence of one PDU at a time,
        // so a timed-out one leaves nothing in flight once its timeout has passed: the bus is
        // then taken from the start again with a new MainDevice on the same storage and frame
        // thread (a new scan takes every SubDevice back to INIT first).
        let mut pdu_loop = pdu_loop;
        let mut retries = 0;
        loop {
            let md = Box::new(MainDevice::new(pdu_loop, timeouts, config));
            match smol::block_on(bring_up(&md, options)) {
                Ok((group, subdevice, (rx_map, tx_map))) => {
                    // The MainDevice lives as long as the process: the storage is static.
                    let md: &'static MainDevice<'static> = Box::leak(md);
                    let layout = Layout::of(&rx_map, &tx_map, options)
                        .ok_or_else(|| drive("the loop's mapping lacks an object".into()))?;
                    // The cyclic frame and SYNC0 are read from the drive; its borrow of the
                    // group ends before the group goes into the bus.
                    let (cyclic, sync0) = {
                        let sd = group.drive(md).map_err(bus("the drive"))?;
                        let cyclic = smol::block_on(cyclic::CyclicFrame::open(
                            &sd,
                            &interface,
                            options.pdu_timeout,
                            Arc::clone(&frames),
                        ))?;
                        let sync0 = match &group {
                            OpGroup::Sm(_) => None,
                            OpGroup::Dc(_) => Some(
                                smol::block_on(sync0_of(&sd))
                                    .map_err(bus("reading SYNC0 (0x0990)"))?,
                            ),
                        };
                        (cyclic, sync0)
                    };
                    let station = group
                        .drive(md)
                        .map_err(bus("the drive"))?
                        .configured_address();
                    return Ok(Bus {
                        station,
                        sync0,
                        cyclic,
                        interface,
                        md,
                        group,
                        layout,
                        frames,
                        subdevice,
                        bring_up_retries: retries,
                    });
                }
                Err(BringUp::Bus(what, ethercrab::error::Error::Timeout(TimeoutError::Pdu)))
                    if retries < BRING_UP_ATTEMPTS - 1 =>
                {
                    retries += 1;
                    eprintln!(
                        "ethercat://{interface}: {what}: a frame timed out; bringing the bus up again ({retries} of {})",
                        BRING_UP_ATTEMPTS - 1
                    );
                    std::thread::sleep(options.pdu_timeout.max(BRING_UP_PDU_TIMEOUT));
                    // SAFETY: the failed attempt's group went with its error and is never used
                    // again; nothing is in flight (its one PDU has timed out).
                    pdu_loop = unsafe { (*md).release() };
                }
                Err(BringUp::Bus(what, e)) => return Err(bus(what)(e)),
                Err(BringUp::Drive(reason)) => return Err(drive(reason)),
            }
        }
    }

    /// How often bring-up started again after a PDU timeout.
    pub fn bring_up_retries(&self) -> u32 {
        self.bring_up_retries
    }

    /// One process data exchange, one frame on this thread; `None`: the frame was lost (no
    /// reply within the PDU timeout). The sensor signals go to `sensors`.
    pub fn exchange(
        &mut self,
        outputs: &Outputs<'_>,
        sensors: &mut [f64],
    ) -> Result<Option<Feedback>, BusError> {
        {
            let out = self.cyclic.outputs();
            let l = &self.layout;
            put(out, l.controlword, &outputs.controlword.to_le_bytes());
            for ((at, carrier), v) in l.inputs.iter().zip(outputs.inputs) {
                put(out, *at, &carrier.kind.encode(*v, carrier.scale));
            }
        }
        let reply = match self.cyclic.exchange() {
            Ok(Some(reply)) => reply,
            Ok(None) => return Ok(None),
            Err(source) => {
                return Err(BusError::Socket {
                    interface: self.interface.clone(),
                    source,
                });
            }
        };
        let input = self.cyclic.inputs();
        let l = &self.layout;
        // The logical datagram's counter is 1 for the inputs read, 2 for the outputs written:
        // without the read the input image is what this frame carried out, not the drive's.
        let inputs_read = reply.working_counter & 1 == 1;
        for ((at, carrier), v) in l.sensors.iter().zip(sensors.iter_mut()) {
            if !inputs_read {
                break;
            }
            let n = usize::from(carrier.kind.bits() / 8);
            *v = carrier
                .kind
                .decode(input.get(*at..*at + n).unwrap_or(&[]), carrier.scale);
        }
        Ok(Some(Feedback {
            statusword: get_u16(input, l.statusword),
            error_code: l.error_code.map_or(0, |at| get_u16(input, at)),
            working_counter: reply.working_counter,
            al_state: reply.al_state,
            al_code: reply.al_code,
            dc_time: reply.dc_time,
        }))
    }

    /// Sets the drive's process data watchdog (0x0420, in the 100 µs units of the default
    /// divider): no output image for this long faults the drive. `None` turns it off.
    pub fn set_watchdog(&mut self, watchdog: Option<Duration>) -> Result<(), BusError> {
        let units = watchdog.map_or(0, |w| {
            u16::try_from(w.as_micros().div_ceil(100))
                .unwrap_or(u16::MAX)
                .max(1)
        });
        let sd = self.group.drive(self.md).map_err(|e| BusError::Bus {
            interface: self.interface.clone(),
            what: "the drive",
            detail: e.to_string(),
        })?;
        smol::block_on(sd.register_write(WATCHDOG_TIME, units))
            .map(|_| ())
            .map_err(|e| BusError::Bus {
                interface: self.interface.clone(),
                what: "writing the process data watchdog (0x0420)",
                detail: e.to_string(),
            })
    }

    /// Asks a drive that left OP back into it, acknowledging its error indication (AL control
    /// 0x0120 = OP | acknowledge); the cyclic frame's AL status says when it is back.
    pub fn request_op(&mut self) -> Result<(), BusError> {
        smol::block_on(ethercrab::Command::fpwr(self.station, 0x0120).send(self.md, 0x0018u16))
            .map_err(|e| BusError::Bus {
                interface: self.interface.clone(),
                what: "asking the drive back into OP (0x0120)",
                detail: e.to_string(),
            })
    }

    /// What the frame thread counted so far.
    pub fn frames(&self) -> FrameTally {
        FrameTally {
            sent: self.frames.sent.load(Ordering::Relaxed),
            replies: self.frames.replies.load(Ordering::Relaxed),
            late: self.frames.late.load(Ordering::Relaxed),
        }
    }

    /// Takes the bus back to INIT.
    pub fn close(self) -> Result<(), BusError> {
        smol::block_on(self.group.into_init(self.md)).map_err(|e| BusError::Bus {
            interface: self.interface.clone(),
            what: "taking the bus back to INIT",
            detail: e.to_string(),
        })
    }
}

/// The raw socket on `interface`, the frame thread on it and the one PDU storage of the
/// process: what a MainDevice runs on.
pub(crate) fn open_frames(
    interface: &str,
    pdu_timeout: Duration,
    state_timeout: Duration,
    fifo_priority: Option<i32>,
) -> Result<(ethercrab::PduLoop<'static>, Timeouts, Arc<FrameCounts>), BusError> {
    let socket = RawSocket::open(interface).map_err(|source| BusError::Socket {
        interface: interface.to_string(),
        source,
    })?;
    let (tx, rx, pdu_loop) = PDU_STORAGE.try_split().map_err(|_| BusError::Drive {
        interface: interface.to_string(),
        reason: "the bus is already open in this process".into(),
    })?;
    let timeouts = Timeouts {
        state_transition: state_timeout,
        pdu: pdu_timeout,
        eeprom: Duration::from_millis(200),
        wait_loop_delay: Duration::from_millis(1),
        mailbox_echo: Duration::from_millis(500),
        mailbox_response: Duration::from_millis(2000),
    };
    let frames = Arc::new(FrameCounts::default());
    spawn_frame_thread(socket, tx, rx, Arc::clone(&frames), fifo_priority).map_err(|source| {
        BusError::Socket {
            interface: interface.to_string(),
            source,
        }
    })?;
    Ok((pdu_loop, timeouts, frames))
}

/// How long a frame of the way to OP may take before it counts as lost.
pub const BRING_UP_PDU_TIMEOUT: Duration = Duration::from_millis(100);

/// How often [`Bus::open`] tries to bring the bus to OP when a PDU times out on the way.
const BRING_UP_ATTEMPTS: u32 = 3;

/// Why bringing the bus to OP failed: the bus (a PDU), or the drive (what it is or carries).
enum BringUp {
    Bus(&'static str, ethercrab::error::Error),
    Drive(String),
}

/// Scans the bus, checks the drive, maps the loop's PDOs and takes the bus to OP; the group
/// in OP and the drive's name and identity.
/// What the way to OP leaves: the group in OP, the drive's description, and the process
/// images the loop runs on (outputs, inputs).
type BroughtUp = (OpGroup, String, (Vec<Mapped>, Vec<Mapped>));

async fn bring_up(md: &MainDevice<'_>, options: &BusOptions) -> Result<BroughtUp, BringUp> {
    let bus = |what| move |e| BringUp::Bus(what, e);
    let group = md
        .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
        .await
        .map_err(bus("scanning the bus"))?;
    if group.is_empty() {
        return Err(BringUp::Drive(
            "no EtherCAT SubDevice answers on the bus".into(),
        ));
    }
    let (subdevice, station, images) = {
        let sd = group.subdevice(md, 0).map_err(bus("the first SubDevice"))?;
        let name = sd.name().to_string();
        let id = sd.identity();
        // This project's own emulated drive names the rig behind it; a drive an ESI file
        // describes is taken for the drive it is.
        let emulated =
            id.vendor_id == servo::EMULATED.vendor && id.product_id == servo::EMULATED.product;
        if emulated && !name.ends_with(&format!("({})", options.rig)) {
            return Err(BringUp::Drive(format!(
                "the drive is `{name}`, the loop is configured for rig `{}`",
                options.rig
            )));
        }
        // Off until the cycle starts: the loop's other processes may take a while to attach.
        sd.register_write(WATCHDOG_TIME, 0u16)
            .await
            .map_err(bus("writing the process data watchdog (0x0420)"))?;
        let who = format!("drive {:#x}:{:#x} (`{name}`)", id.vendor_id, id.product_id);
        let images = configure(&sd, options, &who).await.map_err(|e| match e {
            Configure::Bus(what, e) => BringUp::Bus(what, e),
            Configure::Drive(reason) => BringUp::Drive(reason),
        })?;
        (
            format!(
                "{name} (vendor {:#010x}, product {:#010x})",
                id.vendor_id, id.product_id
            ),
            sd.configured_address(),
            images,
        )
    };
    if !options.dc {
        let group = match group.into_op(md).await {
            Ok(group) => group,
            Err(e) => return Err(refusal(md, station, "bringing the bus to OP", e).await),
        };
        return Ok((OpGroup::Sm(group), subdevice, images));
    }
    // SYNC0 at the loop's period, its first pulse 100 ms after now on the bus's clock.
    let mut group = group;
    for mut sd in group.iter_mut(md) {
        sd.set_dc_sync(ethercrab::DcSync::Sync0);
    }
    let group = group
        .into_pre_op_pdi(md)
        .await
        .map_err(bus("mapping the process data"))?
        .configure_dc_sync(
            md,
            ethercrab::subdevice_group::DcConfiguration {
                start_delay: Duration::from_millis(100),
                sync0_period: Duration::from_nanos(options.cycle_ns),
                sync0_shift: Duration::ZERO,
            },
        )
        .await
        .map_err(bus("configuring SYNC0"))?
        .into_safe_op(md)
        .await
        .map_err(bus("bringing the bus to SAFE-OP"))?;
    let group = match group.into_op(md).await {
        Ok(group) => group,
        Err(e) => return Err(refusal(md, station, "bringing the bus to OP", e).await),
    };
    Ok((OpGroup::Dc(group), subdevice, images))
}

/// A state transition that failed: when the drive refused it, its AL status code says why
/// (ethercrab only says the transition timed out).
async fn refusal(
    md: &MainDevice<'_>,
    station: u16,
    what: &'static str,
    e: ethercrab::error::Error,
) -> BringUp {
    let status = ethercrab::Command::fprd(station, 0x0130)
        .receive::<u16>(md)
        .await;
    let code = ethercrab::Command::fprd(station, 0x0134)
        .receive::<u16>(md)
        .await;
    match (status, code) {
        (Ok(status), Ok(code)) if status & 0x0010 != 0 || code != 0 => {
            let state = crate::esc::AlState::from_code((status & 0x0F) as u8).map_or_else(
                || format!("AL state {:#04x}", status & 0x0F),
                |s| s.to_string(),
            );
            BringUp::Drive(format!(
                "{what}: the drive refused, staying in {state} with AL status code {code:#06x} ({})",
                crate::esc::al_code::name(code)
            ))
        }
        _ => BringUp::Bus(what, e),
    }
}

/// The drive's SYNC0 start time (0x0990, system time) and period (0x09A0).
async fn sync0_of(sd: &Drive<'_>) -> Result<(u64, u64), ethercrab::error::Error> {
    let start: u64 = sd.register_read(0x0990u16).await?;
    let period: u32 = sd.register_read(0x09A0u16).await?;
    Ok((start, u64::from(period)))
}

pub(crate) enum Configure {
    Bus(&'static str, ethercrab::error::Error),
    /// What the drive is or offers does not fit the loop.
    Drive(String),
}

impl Configure {
    pub(crate) fn into_bus_error(self, interface: &str) -> BusError {
        match self {
            Configure::Bus(what, e) => BusError::Bus {
                interface: interface.to_string(),
                what,
                detail: e.to_string(),
            },
            Configure::Drive(reason) => BusError::Drive {
                interface: interface.to_string(),
                reason,
            },
        }
    }
}

/// The drive answered an SDO with an abort: it has not got, or will not take, what was asked.
fn refused(e: &ethercrab::error::Error) -> bool {
    matches!(
        e,
        ethercrab::error::Error::Mailbox(ethercrab::error::MailboxError::Aborted { .. })
    )
}

/// PRE-OP, standard objects only: checks the drive offers cyclic synchronous torque and has
/// every object the loop's signals travel in, maps the loop's PDOs and sets the cycle time and
/// the mode.
pub(crate) async fn configure<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    options: &BusOptions,
    who: &str,
) -> Result<(Vec<Mapped>, Vec<Mapped>), Configure>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    let bus = |what| move |e| Configure::Bus(what, e);
    let drive = |what: String| {
        move |e: ethercrab::error::Error| {
            // A refusal is the drive's answer; anything else (a frame that timed out) is the
            // bus's, and a bring-up whose frame timed out starts again.
            if refused(&e) {
                Configure::Drive(format!("{who} {what}: {e}"))
            } else {
                Configure::Bus("configuring the drive in PRE-OP", e)
            }
        }
    };
    let modes: u32 = sd
        .sdo_read(servo::SUPPORTED_MODES, 0)
        .await
        .map_err(drive("has no supported drive modes (0x6502)".into()))?;
    let mode = options.mode;
    if modes & mode.supported_bit() == 0 {
        return Err(Configure::Drive(format!(
            "{who} does not offer {} (0x6502 = {modes:#010x}, bit {} clear)",
            mode.name(),
            mode.supported_bit().trailing_zeros()
        )));
    }
    let signals = options
        .sensor_names
        .iter()
        .zip(&options.sensors)
        .map(|(n, c)| ("sensor signal", n, c))
        .chain(
            options
                .input_names
                .iter()
                .zip(&options.inputs)
                .map(|(n, c)| ("input", n, c)),
        );
    for (what, name, carrier) in signals {
        let o = carrier.object;
        let missing = format!(
            "has no object {:#06x}:{:02x} ({}) for {what} `{name}`; rig `{}` needs it",
            o.index,
            o.sub,
            servo::object_name(o.index),
            options.rig
        );
        let probe = match o.bits {
            8 => sd.sdo_read::<u8>(o.index, o.sub).await.map(|_| ()),
            16 => sd.sdo_read::<u16>(o.index, o.sub).await.map(|_| ()),
            32 => sd.sdo_read::<u32>(o.index, o.sub).await.map(|_| ()),
            _ => sd.sdo_read::<u64>(o.index, o.sub).await.map(|_| ()),
        };
        probe.map_err(drive(missing))?;
    }
    let id = sd.identity();
    let plan = match &options.esi {
        Some(file) => pdos_from_esi(file, options, id).map_err(Configure::Drive)?,
        None => written_pdos(options),
    };
    for assignment in [&plan.outputs, &plan.inputs] {
        write_assignment(sd, assignment, plan.assign, &drive).await?;
    }
    let images = (plan.outputs.image(), plan.inputs.image());
    // SM-synchronous or on SYNC0 at the loop's cycle, where the drive has its sync manager
    // parameters (0x1C32 is optional for a drive that runs on the SM2 event only).
    let sync_type = if options.dc {
        servo::SYNC_DC
    } else {
        servo::SYNC_SM2
    };
    let sync = sd.sdo_write(servo::SM2_PARAMETERS, 1, sync_type).await;
    match sync {
        Err(e) if refused(&e) => {}
        other => {
            other.map_err(bus("writing the sync manager parameters (0x1C32)"))?;
            sd.sdo_write(servo::SM2_PARAMETERS, 2, options.cycle_ns as u32)
                .await
                .map_err(drive("refuses the cycle time in 0x1C32:02".into()))?;
        }
    }
    sd.sdo_write(servo::MODES_OF_OPERATION, 0, mode.code())
        .await
        .map_err(drive(format!(
            "refuses {} in its mode of operation (0x6060)",
            mode.name()
        )))?;
    Ok(images)
}

/// The PDOs a loop runs on, and whether their assignment is written (a drive whose file says
/// it cannot be reassigned runs on its default assignment, which the choice then is).
pub(crate) struct PdoPlan {
    pub outputs: esi::Assignment,
    pub inputs: esi::Assignment,
    pub assign: bool,
}

/// Without a file: the loop's mapping written to the first PDO of each direction, as every
/// drive with configurable PDOs takes it.
pub(crate) fn written_pdos(options: &BusOptions) -> PdoPlan {
    let (rx, tx) = loop_mapping(options);
    let one = |assign, index, entries| esi::Assignment {
        assign,
        pdos: vec![esi::ChosenPdo {
            index,
            how: esi::PdoUse::Write,
            entries,
        }],
    };
    PdoPlan {
        outputs: one(servo::RXPDO_ASSIGN, servo::RXPDO, rx),
        inputs: one(servo::TXPDO_ASSIGN, servo::TXPDO, tx),
        assign: true,
    }
}

/// From the drive's file: the device of the identity on the bus, and the PDOs that carry the
/// controlword and the inputs out, the statusword, the error code (where the drive has one)
/// and the sensor signals in.
pub(crate) fn pdos_from_esi(
    file: &esi::EsiFile,
    options: &BusOptions,
    id: ethercrab::SubDeviceIdentity,
) -> Result<PdoPlan, String> {
    let device = file
        .device(id.product_id, Some(id.revision))
        .map_err(|e| e.to_string())?;
    if device.id.vendor != id.vendor_id {
        return Err(format!(
            "{}: the drive on the bus is of vendor {:#x}, the file's of {:#x}",
            file.file, id.vendor_id, device.id.vendor
        ));
    }
    let objects = |first: &[(u16, u8)], carriers: &[Carrier]| {
        let mut all = first.to_vec();
        for c in carriers {
            let o = (c.object.index, c.object.sub);
            if !all.contains(&o) {
                all.push(o);
            }
        }
        all
    };
    let mut state = vec![(servo::STATUSWORD, 0)];
    if device.entry(servo::ERROR_CODE, 0).is_some() {
        state.push((servo::ERROR_CODE, 0));
    }
    let outputs = objects(&[(servo::CONTROLWORD, 0)], &options.inputs);
    let inputs = objects(&state, &options.sensors);
    let choice = esi::choose_pdos(device, &outputs, &inputs).map_err(|e| e.to_string())?;
    Ok(PdoPlan {
        outputs: choice.outputs,
        inputs: choice.inputs,
        assign: device.coe.as_ref().is_some_and(|c| c.pdo_assign),
    })
}

/// Writes what `assignment` says: the mapping of each PDO to be written, then the sync
/// manager's assignment (unless the drive keeps its default one).
async fn write_assignment<S, E>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    assignment: &esi::Assignment,
    assign_it: bool,
    drive: &impl Fn(String) -> E,
) -> Result<(), Configure>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
    E: FnOnce(ethercrab::error::Error) -> Configure,
{
    let assign = assignment.assign;
    let map = |what: String| drive(format!("refuses {what}"));
    if assign_it {
        sd.sdo_write(assign, 0, 0u8)
            .await
            .map_err(map(format!("to clear its assignment {assign:#06x}")))?;
    }
    for chosen in &assignment.pdos {
        let pdo = chosen.index;
        let pdo_name = format!("PDO {pdo:#06x}");
        if chosen.how != esi::PdoUse::Write {
            continue;
        }
        sd.sdo_write(pdo, 0, 0u8)
            .await
            .map_err(map(format!("to clear {pdo_name}")))?;
        for (i, m) in chosen.entries.iter().enumerate() {
            sd.sdo_write(pdo, i as u8 + 1, m.word())
                .await
                .map_err(map(format!(
                    "to map {:#06x}:{:02x} ({}) into {pdo_name}",
                    m.index,
                    m.sub,
                    servo::object_name(m.index)
                )))?;
        }
        sd.sdo_write(pdo, 0, chosen.entries.len() as u8)
            .await
            .map_err(map(format!(
                "{pdo_name} with {} entries",
                chosen.entries.len()
            )))?;
    }
    if !assign_it {
        return Ok(());
    }
    for (i, chosen) in assignment.pdos.iter().enumerate() {
        sd.sdo_write(assign, i as u8 + 1, chosen.index)
            .await
            .map_err(map(format!(
                "to assign PDO {:#06x} in {assign:#06x}",
                chosen.index
            )))?;
    }
    let n = assignment.pdos.len();
    sd.sdo_write(assign, 0, n as u8)
        .await
        .map_err(map(format!("to assign {n} PDOs in {assign:#06x}")))?;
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

/// The loop's PDOs: the drive's state words and what carries each signal.
pub(crate) fn loop_mapping(options: &BusOptions) -> (Vec<Mapped>, Vec<Mapped>) {
    let objects = |c: &[Carrier]| c.iter().map(|c| c.object).collect::<Vec<_>>();
    servo::mapping(&objects(&options.sensors), &objects(&options.inputs))
}

/// The frame thread's counts, shared with the bus.
#[derive(Debug, Default)]
pub(crate) struct FrameCounts {
    sent: AtomicU64,
    replies: AtomicU64,
    late: AtomicU64,
}

/// Frames sent and replies received on the bus since it was opened; `late` replies came after
/// their exchange had timed out and were dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameTally {
    pub sent: u64,
    pub replies: u64,
    pub late: u64,
}

impl FrameTally {
    /// Frames sent that no reply ever answered: lost on the bus or by the drive.
    pub fn lost(&self) -> u64 {
        self.sent.saturating_sub(self.replies)
    }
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
fn spawn_frame_thread(
    socket: RawSocket,
    mut tx: PduTx<'static>,
    mut rx: PduRx<'static>,
    counts: Arc<FrameCounts>,
    fifo_priority: Option<i32>,
) -> std::io::Result<()> {
    let waker = Arc::new(EventWaker(WakeFd::new()?));
    let started = Arc::new(AtomicBool::new(false));
    let ready = Arc::clone(&started);
    std::thread::Builder::new()
        .name("ethercat-frames".into())
        .spawn(move || {
            if let Some(priority) = fifo_priority {
                let grant = request_realtime(priority);
                if grant.fifo_priority.is_none() {
                    eprintln!("ethercat frame thread: {}", grant.note);
                }
            }
            let wake = std::task::Waker::from(Arc::clone(&waker));
            ready.store(true, Ordering::Release);
            let mut buf = vec![0u8; 1536];
            loop {
                // ethercrab takes the waker when it wakes it: register it again every round.
                tx.replace_waker(&wake);
                if tx.should_exit() {
                    return;
                }
                while let Some(frame) = tx.next_sendable_frame() {
                    // A frame that cannot be sent times out on ethercrab's side: lost.
                    let sent = frame.send_blocking(|bytes| {
                        socket
                            .send(bytes)
                            .map(|()| bytes.len())
                            .map_err(|_| ethercrab::error::Error::SendFrame)
                    });
                    if sent.is_ok() {
                        counts.sent.fetch_add(1, Ordering::Relaxed);
                    }
                }
                match socket.recv_or_wake(&mut buf, waker.0.fd(), now_ns() + 100_000_000) {
                    // The cyclic frames and their replies are the bus's own thread's.
                    Ok(Woken::Frame(n)) if cyclic::is_ours(&buf[..n]) => {}
                    Ok(Woken::Frame(n)) => {
                        counts.replies.fetch_add(1, Ordering::Relaxed);
                        if rx.receive_frame(&buf[..n]).is_err() {
                            counts.late.fetch_add(1, Ordering::Relaxed);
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
