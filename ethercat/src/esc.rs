//! An EtherCAT SubDevice controller (ESC) in software: the 64 KiB address space a MainDevice
//! reads and writes, with the registers it uses at start-up (ETG.1000.4 §6, ETG.1000.6 §5),
//! the SII interface, sync managers with mailbox handshakes, FMMUs for logical addressing,
//! the AL state machine with its status codes, distributed-clock time registers, and the
//! CoE SDO server on the mailbox. What the device *does* with its process data is an
//! [`Application`]'s.
//!
//! Every datagram of a frame is served in order; mailbox requests, AL transitions and new
//! outputs are handled when the frame has passed, as a device's firmware would see them
//! after the ESC.

use hil_transport::clock::now_ns;

use crate::coe;
use crate::od::{self, Mapped, Mapping, ObjectDictionary};
use crate::sdo_info;
use crate::sii::{self, Identity, SiiLayout, SyncManagerInfo};
use crate::wire::{self, Command, Datagram, WireError};

/// AL states (ETG.1000.6, Table 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum AlState {
    Init = 1,
    PreOp = 2,
    Bootstrap = 3,
    SafeOp = 4,
    Op = 8,
}

impl AlState {
    pub fn from_code(code: u8) -> Option<AlState> {
        Some(match code {
            1 => AlState::Init,
            2 => AlState::PreOp,
            3 => AlState::Bootstrap,
            4 => AlState::SafeOp,
            8 => AlState::Op,
            _ => return None,
        })
    }
}

impl std::fmt::Display for AlState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AlState::Init => "INIT",
            AlState::PreOp => "PRE-OP",
            AlState::Bootstrap => "BOOT",
            AlState::SafeOp => "SAFE-OP",
            AlState::Op => "OP",
        })
    }
}

/// AL status codes (ETG.1000.6, Table 11) the device refuses a transition with.
pub mod al_code {
    pub const INVALID_STATE_CHANGE: u16 = 0x0011;
    pub const UNKNOWN_STATE: u16 = 0x0012;
    pub const BOOTSTRAP_NOT_SUPPORTED: u16 = 0x0013;
    pub const INVALID_MAILBOX_CONFIG: u16 = 0x0016;
    pub const SYNC_ERROR: u16 = 0x001A;
    pub const SYNC_WATCHDOG: u16 = 0x001B;
    pub const INVALID_OUTPUT_CONFIG: u16 = 0x001D;
    pub const INVALID_INPUT_CONFIG: u16 = 0x001E;
    pub const INVALID_SYNC_CONFIG: u16 = 0x0030;
    pub const INVALID_SYNC_CYCLE_TIME: u16 = 0x0035;

    /// What ETG.1000.6 calls a code, for what a line says.
    pub fn name(code: u16) -> &'static str {
        match code {
            0x0000 => "no error",
            0x0001 => "unspecified error",
            INVALID_STATE_CHANGE => "invalid requested state change",
            UNKNOWN_STATE => "unknown requested state",
            BOOTSTRAP_NOT_SUPPORTED => "bootstrap not supported",
            INVALID_MAILBOX_CONFIG => "invalid mailbox configuration",
            0x001A => "synchronisation error",
            SYNC_WATCHDOG => "sync manager watchdog",
            INVALID_OUTPUT_CONFIG => "invalid output configuration",
            INVALID_INPUT_CONFIG => "invalid input configuration",
            INVALID_SYNC_CONFIG => "invalid DC SYNC configuration",
            INVALID_SYNC_CYCLE_TIME => "invalid sync cycle time",
            _ => "a code of the device's",
        }
    }
}

/// What the device does with its process data.
pub trait Application {
    /// New outputs came (decoded into the dictionary's RxPDO objects); `operational` is
    /// true in OP only. Sets the TxPDO objects the next read returns.
    fn outputs(&mut self, od: &mut ObjectDictionary, operational: bool);
    /// The AL state changed; on SAFE-OP the TxPDO objects set here are the first inputs.
    fn state_changed(&mut self, od: &mut ObjectDictionary, state: AlState);
    /// A SYNC0 pulse (distributed clocks): a drive synchronised to it runs its cycle on the
    /// outputs it has; the TxPDO objects set here are latched for the next read.
    fn sync0(&mut self, _od: &mut ObjectDictionary, _operational: bool) {}
    /// Whether the device may enter OP with the synchronisation it was given (`sync0`: the
    /// first pulse in system time and the period, when SYNC0 is active); the AL status code
    /// it refuses with otherwise (0x0030, 0x0035).
    fn may_enter_op(&self, _od: &ObjectDictionary, _sync0: Option<(u64, u64)>) -> Result<(), u16> {
        Ok(())
    }
}

/// The fixed memory layout of this device.
pub const MAILBOX_OUT: u16 = 0x1000;
pub const MAILBOX_IN: u16 = 0x1080;
pub const MAILBOX_BYTES: u16 = 128;
pub const OUTPUTS: u16 = 0x1100;
pub const INPUTS: u16 = 0x1200;
/// Process data per direction, at most.
pub const PROCESS_BYTES: usize = od::MAX_PDO_BYTES;

const SM_COUNT: usize = 16;
const FMMU_COUNT: usize = 16;
const REG_FEATURES: usize = 0x0008;
const REG_STATION: usize = 0x0010;
const REG_DL_STATUS: usize = 0x0110;
const REG_AL_CONTROL: usize = 0x0120;
const REG_AL_STATUS: usize = 0x0130;
const REG_AL_CODE: usize = 0x0134;
const REG_WATCHDOG_DIVIDER: usize = 0x0400;
const REG_PD_WATCHDOG: usize = 0x0420;
const REG_SII_CONTROL: usize = 0x0502;
const REG_SII_ADDRESS: usize = 0x0504;
const REG_SII_DATA: usize = 0x0508;
const REG_FMMU: usize = 0x0600;
const REG_SM: usize = 0x0800;
/// SM1's activate byte (the MainDevice's) and PDI control byte (the device's).
const REG_SM1_ACTIVATE: usize = REG_SM + 8 + 6;
const REG_SM1_PDI_CONTROL: usize = REG_SM + 8 + 7;
/// The mailbox repeat request (activate) and its acknowledgement (PDI control).
const SM_REPEAT: u8 = 0x02;
const REG_DC_RECEIVE: usize = 0x0900;
const REG_DC_SYSTEM_TIME: usize = 0x0910;
const REG_DC_RECEIVE_EPU: usize = 0x0918;
const REG_DC_OFFSET: usize = 0x0920;
/// Cyclic unit activation: bit 0 cyclic operation, bit 1 SYNC0 (ETG.1000.4 §6.8.5).
const REG_DC_ACTIVATION: usize = 0x0981;
const REG_DC_START_TIME: usize = 0x0990;
const REG_DC_SYNC0_CYCLE: usize = 0x09A0;
/// SII status after every command: 8-byte reads, never busy, no error.
const SII_IDLE: u16 = 0x0040;

#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EscCounts {
    pub frames: u64,
    /// Frames refused as malformed (not answered).
    pub malformed: u64,
    pub mailbox_requests: u64,
    /// Mailbox requests that were not CoE SDO requests (answered with a mailbox error).
    pub mailbox_refused: u64,
    /// Answers offered again on the MainDevice's repeat request.
    pub mailbox_repeats: u64,
    pub output_writes: u64,
    /// AL transitions refused, with the code of the last.
    pub refused_transitions: u64,
    pub last_al_code: u16,
    /// Logical datagrams left unserved on purpose ([`Esc::pass_logical_once`]).
    pub logical_passed: u64,
}

pub struct EscConfig {
    pub identity: Identity,
    pub name: String,
    /// Advertise distributed clocks (64-bit system time).
    pub dc: bool,
    /// Run the application on new outputs before a logical datagram's inputs are read, so
    /// that a frame reads the inputs after the outputs it wrote: a drive whose cycle takes no
    /// time. An ESC in silicon reads as the frame passes and its application runs after it;
    /// an emulated drive in SM-synchronous mode may be ideal, and a loop through it is then
    /// the simulated plant's, one frame per tick.
    pub cycle_within_frame: bool,
    /// Serve CoE SDO Information (the dictionary's list and descriptions).
    pub sdo_info: bool,
}

pub struct Esc<A: Application> {
    mem: Box<[u8]>,
    sii: Vec<u16>,
    pub od: ObjectDictionary,
    pub app: A,
    state: AlState,
    error: bool,
    mailbox_full: [bool; SM_COUNT],
    mailbox_request: bool,
    outputs_written: bool,
    cycle_within_frame: bool,
    outputs_image: Vec<Mapped>,
    inputs_image: Vec<Mapped>,
    /// When outputs were last written in OP (the process data watchdog's reference).
    last_outputs_ns: u64,
    /// The next frame's logical datagrams pass unserved, their working counter untouched: a
    /// working-counter error injected alone (the frame comes back, the other datagrams
    /// served).
    pub pass_logical_once: bool,
    /// Whether the mailbox serves SDO Information (the ESI's `SdoInfo`).
    sdo_info: bool,
    /// Answers waiting for SM1 (the fragments of a long SDO Information answer).
    mailbox_pending: std::collections::VecDeque<Vec<u8>>,
    pub counts: EscCounts,
}

/// The device's sync managers as its SII describes them.
pub fn sync_managers() -> [SyncManagerInfo; 4] {
    let sm = |start, len, control, kind| SyncManagerInfo {
        start,
        len,
        control,
        enable: 1,
        kind,
    };
    [
        sm(MAILBOX_OUT, MAILBOX_BYTES, 0x26, 1),
        sm(MAILBOX_IN, MAILBOX_BYTES, 0x22, 2),
        sm(OUTPUTS, 0, 0x64, 3),
        sm(INPUTS, 0, 0x20, 4),
    ]
}

#[derive(Debug, Clone, Copy)]
struct SmRegister {
    start: u16,
    len: u16,
    enabled: bool,
}

#[derive(Debug, Clone, Copy)]
struct FmmuRegister {
    logical: u32,
    len: u16,
    physical: u16,
    read: bool,
    write: bool,
    active: bool,
}

impl<A: Application> Esc<A> {
    pub fn new(config: &EscConfig, od: ObjectDictionary, app: A) -> Self {
        let [mailbox_out, mailbox_in, outputs, inputs] = sync_managers();
        let sii = sii::build(&SiiLayout {
            identity: config.identity,
            name: &config.name,
            mailbox_out,
            mailbox_in,
            outputs,
            inputs,
        });
        let mut esc = Esc {
            mem: vec![0u8; 0x1_0000].into_boxed_slice(),
            sii,
            od,
            app,
            state: AlState::Init,
            error: false,
            mailbox_full: [false; SM_COUNT],
            mailbox_request: false,
            outputs_written: false,
            pass_logical_once: false,
            sdo_info: config.sdo_info,
            mailbox_pending: std::collections::VecDeque::new(),
            cycle_within_frame: config.cycle_within_frame,
            outputs_image: Vec::new(),
            inputs_image: Vec::new(),
            last_outputs_ns: 0,
            counts: EscCounts::default(),
        };
        // ESC information: type, revision, build, 16 FMMUs, 16 SMs, 60 KiB RAM, 4 ports.
        esc.mem[..8].copy_from_slice(&[0x11, 0x00, 0x01, 0x00, 16, 16, 60, 0x0F]);
        // Distributed clocks with 64-bit time and the enhanced SYNC activation (0x0981).
        let features: u16 = if config.dc {
            0x0004 | 0x0008 | 0x0100
        } else {
            0
        };
        esc.put_u16(REG_FEATURES, features);
        // Port 0 has a link and communication, ports 1–3 are closed: a line's last device.
        esc.put_u16(REG_DL_STATUS, 0x5613);
        esc.put_u16(REG_SII_CONTROL, SII_IDLE);
        // Power-on watchdog: 100 µs units ((2498 + 2) × 40 ns), 1000 of them: 100 ms.
        esc.put_u16(REG_WATCHDOG_DIVIDER, 2498);
        esc.put_u16(REG_PD_WATCHDOG, 1000);
        esc.set_status(AlState::Init, false, 0);
        esc
    }

    pub fn state(&self) -> AlState {
        self.state
    }

    pub fn station_address(&self) -> u16 {
        self.get_u16(REG_STATION)
    }

    /// Serves one received frame in place; the reply is the same bytes, with the source MAC
    /// marked as a SubDevice's (the locally administered bit). A malformed frame is refused
    /// whole: it is not answered, as a real ESC would drop it.
    pub fn process(&mut self, frame: &mut [u8]) -> Result<(), WireError> {
        let list = match wire::datagrams(frame) {
            Ok(list) => list,
            Err(e) => {
                self.counts.malformed += 1;
                self.pass_logical_once = false;
                return Err(e);
            }
        };
        self.counts.frames += 1;
        for d in &list {
            self.datagram(frame, d);
        }
        self.pass_logical_once = false;
        self.after_frame();
        frame[6] |= 0x02;
        Ok(())
    }

    /// The process data watchdog as the MainDevice set it (0x0400 divider, 0x0420 time;
    /// ETG.1000.4 §6.3): `None` when disabled (time 0).
    pub fn watchdog_ns(&self) -> Option<u64> {
        let unit_ns = (u64::from(self.get_u16(REG_WATCHDOG_DIVIDER)) + 2) * 40;
        let time = u64::from(self.get_u16(REG_PD_WATCHDOG));
        (time > 0).then_some(unit_ns * time)
    }

    /// Whether the process data watchdog expired: in OP, no output image for its time.
    pub fn watchdog_expired(&self) -> bool {
        self.state == AlState::Op
            && self
                .watchdog_ns()
                .is_some_and(|limit| now_ns().saturating_sub(self.last_outputs_ns) > limit)
    }

    /// The device's own fault (its process data watchdog, ETG.1000.6 §5.3.3): it drops to
    /// `state` with the error flag and `code`, as a MainDevice then reads in AL status.
    pub fn drop_to(&mut self, state: AlState, code: u16) {
        if state < self.state {
            self.state = state;
            self.enter(state);
        }
        self.counts.last_al_code = code;
        self.set_status(self.state, true, code);
    }

    fn datagram(&mut self, frame: &mut [u8], d: &Datagram) {
        let data = d.data_at..d.data_at + d.len;
        let station = self.station_address();
        let (addressed, auto_increment) = match d.command {
            Command::Nop => return,
            Command::Aprd | Command::Apwr | Command::Aprw | Command::Armw => (d.adp == 0, true),
            Command::Fprd | Command::Fpwr | Command::Fprw | Command::Frmw => {
                (d.adp == station, false)
            }
            Command::Brd | Command::Bwr | Command::Brw => (true, true),
            Command::Lrd | Command::Lwr | Command::Lrw => {
                if self.pass_logical_once {
                    self.counts.logical_passed += 1;
                } else {
                    self.logical(frame, d);
                }
                return;
            }
        };
        if auto_increment {
            let at = d.adp_at();
            let adp = d.adp.wrapping_add(1);
            frame[at..at + 2].copy_from_slice(&adp.to_le_bytes());
        }
        let address = usize::from(d.ado);
        let (read, write) = match d.command {
            Command::Aprd | Command::Fprd | Command::Brd => (addressed, false),
            Command::Apwr | Command::Fpwr | Command::Bwr => (false, addressed),
            Command::Aprw | Command::Fprw | Command::Brw => (addressed, addressed),
            // Read-multiple-write: the addressed device reads, every other one writes.
            Command::Armw | Command::Frmw => (addressed, !addressed),
            _ => (false, false),
        };
        let mut wkc = 0;
        let incoming = frame[data.clone()].to_vec();
        if read && let Some(bytes) = self.read(address, d.len) {
            if d.command == Command::Brd {
                for (out, b) in frame[data.clone()].iter_mut().zip(&bytes) {
                    *out |= b;
                }
            } else {
                frame[data.clone()].copy_from_slice(&bytes);
            }
            wkc += 1;
        }
        if write && self.write(address, &incoming) {
            wkc += if read { 2 } else { 1 };
        }
        wire::add_wkc(frame, d, wkc);
    }

    /// LRD/LWR/LRW through the FMMUs: +1 if any reading FMMU matched, +2 (LRW; +1 for LWR) if
    /// any writing one did.
    fn logical(&mut self, frame: &mut [u8], d: &Datagram) {
        let start = u64::from(d.logical());
        let end = start + d.len as u64;
        let reads = matches!(d.command, Command::Lrd | Command::Lrw);
        let writes = matches!(d.command, Command::Lwr | Command::Lrw);
        let (mut read_hit, mut write_hit) = (false, false);
        let mut pending = Vec::new();
        let mut reading = Vec::new();
        for n in 0..FMMU_COUNT {
            let f = self.fmmu(n);
            if !f.active || f.len == 0 {
                continue;
            }
            let (fs, fe) = (
                u64::from(f.logical),
                u64::from(f.logical) + u64::from(f.len),
            );
            let (from, to) = (start.max(fs), end.min(fe));
            if from >= to {
                continue;
            }
            let phys = usize::from(f.physical) + (from - fs) as usize;
            let n_bytes = (to - from) as usize;
            let at = d.data_at + (from - start) as usize;
            if phys + n_bytes > self.mem.len() {
                continue;
            }
            if f.read && reads {
                reading.push((phys, at, n_bytes));
                read_hit = true;
            }
            // Outputs are taken in OP only: in SAFE-OP they stay in their safe state, and the
            // working counter says so (a MainDevice sees 1 instead of 3).
            if f.write && writes && self.state == AlState::Op {
                pending.push((phys, frame[at..at + n_bytes].to_vec()));
                write_hit = true;
            }
        }
        // A frame's reads see the memory as it passes, before its writes land.
        let read_now = |esc: &Self, frame: &mut [u8]| {
            for &(phys, at, n) in &reading {
                frame[at..at + n].copy_from_slice(&esc.mem[phys..phys + n]);
            }
        };
        if !self.cycle_within_frame {
            read_now(self, frame);
        }
        for (phys, bytes) in pending {
            self.mem[phys..phys + bytes.len()].copy_from_slice(&bytes);
            self.outputs_written = true;
        }
        if self.cycle_within_frame {
            self.take_outputs();
            read_now(self, frame);
        }
        let wkc = u16::from(read_hit)
            + match (write_hit, d.command) {
                (true, Command::Lrw) => 2,
                (true, _) => 1,
                _ => 0,
            };
        wire::add_wkc(frame, d, wkc);
    }

    /// The bytes at `address`, or `None` where the device gives no access (an empty read
    /// mailbox, the write mailbox, beyond the address space).
    fn read(&mut self, address: usize, len: usize) -> Option<Vec<u8>> {
        let end = address.checked_add(len)?;
        if end > self.mem.len() {
            return None;
        }
        for n in [0usize, 1] {
            let Some((s, e)) = self.mailbox_window(n) else {
                continue;
            };
            if address < e && end > s {
                if n == 0 || !self.mailbox_full[1] {
                    return None;
                }
                if end >= e {
                    self.mailbox_full[1] = false;
                }
            }
        }
        if address < REG_DC_RECEIVE_EPU && end > REG_DC_SYSTEM_TIME {
            let t = self.system_time();
            self.mem[REG_DC_SYSTEM_TIME..REG_DC_SYSTEM_TIME + 8].copy_from_slice(&t.to_le_bytes());
        }
        for n in 0..SM_COUNT {
            let status = if self.mailbox_full[n] { 0x08 } else { 0x00 };
            self.mem[REG_SM + 8 * n + 5] = status;
        }
        Some(self.mem[address..end].to_vec())
    }

    /// Writes what the MainDevice may write; `false` where the device gives no access.
    fn write(&mut self, address: usize, data: &[u8]) -> bool {
        let Some(end) = address.checked_add(data.len()) else {
            return false;
        };
        if end > self.mem.len() {
            return false;
        }
        for n in [0usize, 1] {
            let Some((s, e)) = self.mailbox_window(n) else {
                continue;
            };
            if address < e && end > s {
                if n == 1 || self.mailbox_full[0] {
                    return false;
                }
                if end >= e {
                    self.mailbox_full[0] = true;
                    self.mailbox_request = true;
                }
            }
        }
        let repeat_before = self.mem[REG_SM1_ACTIVATE] & SM_REPEAT;
        for (i, &b) in data.iter().enumerate() {
            let a = address + i;
            if !read_only(a) {
                self.mem[a] = b;
            }
        }
        let touches = |from: usize, to: usize| address < to && end > from;
        // A sync manager configured anew (its start, length or control) starts with an empty
        // mailbox.
        for n in 0..SM_COUNT {
            if touches(REG_SM + 8 * n, REG_SM + 8 * n + 5) {
                self.mailbox_full[n] = false;
            }
        }
        // The MainDevice that missed an answer toggles SM1's repeat bit: the answer is offered
        // again, and the toggle acknowledged in SM1's PDI control byte (ETG.1000.4 §6.7.2).
        let repeat = self.mem[REG_SM1_ACTIVATE] & SM_REPEAT;
        if touches(REG_SM1_ACTIVATE, REG_SM1_ACTIVATE + 1) && repeat != repeat_before {
            self.counts.mailbox_repeats += 1;
            self.mailbox_full[1] = true;
            self.mem[REG_SM1_PDI_CONTROL] = (self.mem[REG_SM1_PDI_CONTROL] & !SM_REPEAT) | repeat;
        }
        let outputs = self.sm(2);
        if outputs.enabled
            && touches(
                usize::from(outputs.start),
                usize::from(outputs.start) + usize::from(outputs.len),
            )
        {
            self.outputs_written = true;
        }
        if touches(REG_SII_CONTROL + 1, REG_SII_CONTROL + 2) {
            self.sii_command();
        }
        if touches(REG_DC_RECEIVE, REG_DC_RECEIVE + 4) {
            self.latch_receive_times();
        }
        if touches(REG_WATCHDOG_DIVIDER, REG_WATCHDOG_DIVIDER + 2)
            || touches(REG_PD_WATCHDOG, REG_PD_WATCHDOG + 2)
        {
            // A watchdog counts from when it is set, not from an output image written while
            // it was off (seconds before, when the loop's processes were still attaching).
            self.last_outputs_ns = now_ns();
        }
        if touches(REG_AL_CONTROL, REG_AL_CONTROL + 2) {
            let control = self.get_u16(REG_AL_CONTROL);
            self.al_control(control);
        }
        true
    }

    fn sii_command(&mut self) {
        let control = self.get_u16(REG_SII_CONTROL);
        if (control >> 8) & 0x07 == 0x01 {
            let word = self.get_u32(REG_SII_ADDRESS);
            let bytes = sii::read(&self.sii, word, 8);
            self.mem[REG_SII_DATA..REG_SII_DATA + 8].copy_from_slice(&bytes);
        }
        // Writes and reloads are not served: the image is the device's own.
        self.put_u16(REG_SII_CONTROL, SII_IDLE);
    }

    /// SYNC0 as the MainDevice configured it: the first pulse in system time and the period,
    /// when cyclic operation and SYNC0 are both active.
    pub fn sync0(&self) -> Option<(u64, u64)> {
        let active = self.mem[REG_DC_ACTIVATION] & 0x03 == 0x03;
        let start = u64::from_le_bytes(
            self.mem[REG_DC_START_TIME..REG_DC_START_TIME + 8]
                .try_into()
                .unwrap_or([0; 8]),
        );
        let period = u64::from(self.get_u32(REG_DC_SYNC0_CYCLE));
        (active && period > 0).then_some((start, period))
    }

    /// The n-th SYNC0 pulse on this device's monotonic clock (`now_ns`).
    pub fn sync0_at(&self, n: u64) -> Option<u64> {
        let (start, period) = self.sync0()?;
        let offset = self.dc_offset();
        Some((start + n * period).wrapping_add_signed(offset.wrapping_neg()))
    }

    /// A SYNC0 pulse: in SAFE-OP and OP the application runs its cycle, and its inputs are
    /// latched for the next read.
    pub fn pulse_sync0(&mut self) {
        if self.state >= AlState::SafeOp {
            self.app.sync0(&mut self.od, self.state == AlState::Op);
            self.encode_inputs();
        }
    }

    fn dc_offset(&self) -> i64 {
        i64::from_le_bytes(
            self.mem[REG_DC_OFFSET..REG_DC_OFFSET + 8]
                .try_into()
                .unwrap_or([0; 8]),
        )
    }

    /// The device's clock is the machine's monotonic clock, so it needs no drift correction;
    /// its system time is that plus the offset the MainDevice wrote.
    fn system_time(&self) -> u64 {
        now_ns().wrapping_add_signed(self.dc_offset())
    }

    fn latch_receive_times(&mut self) {
        let t = now_ns();
        for port in 0..4 {
            let at = REG_DC_RECEIVE + 4 * port;
            self.mem[at..at + 4].copy_from_slice(&(t as u32).to_le_bytes());
        }
        self.mem[REG_DC_RECEIVE_EPU..REG_DC_RECEIVE_EPU + 8].copy_from_slice(&t.to_le_bytes());
    }

    fn al_control(&mut self, control: u16) {
        let acknowledge = control & 0x0010 != 0;
        let requested = (control & 0x000F) as u8;
        // While the error indication is set only an acknowledged request is taken, or one for
        // INIT, which clears it (as SOES does: a MainDevice closing the bus asks for INIT).
        if self.error && !acknowledge && AlState::from_code(requested) != Some(AlState::Init) {
            return;
        }
        match self.transition(requested) {
            Ok(state) => {
                let changed = state != self.state;
                self.state = state;
                self.set_status(state, false, 0);
                if changed {
                    self.enter(state);
                }
            }
            Err(code) => {
                self.counts.refused_transitions += 1;
                self.counts.last_al_code = code;
                self.set_status(self.state, true, code);
            }
        }
    }

    /// The state a request leads to, or the AL status code it is refused with.
    fn transition(&mut self, requested: u8) -> Result<AlState, u16> {
        use AlState::*;
        let to = AlState::from_code(requested).ok_or(al_code::UNKNOWN_STATE)?;
        match (self.state, to) {
            (from, to) if from == to => Ok(to),
            (_, Init) => Ok(Init),
            (_, Bootstrap) => Err(al_code::BOOTSTRAP_NOT_SUPPORTED),
            (Init, PreOp) => self.check_mailboxes().map(|()| PreOp),
            (SafeOp | Op, PreOp) => Ok(PreOp),
            (PreOp, SafeOp) => self.configure_process_data().map(|()| SafeOp),
            (Op, SafeOp) => Ok(SafeOp),
            (SafeOp, Op) => self.app.may_enter_op(&self.od, self.sync0()).map(|()| Op),
            _ => Err(al_code::INVALID_STATE_CHANGE),
        }
    }

    fn check_mailboxes(&self) -> Result<(), u16> {
        let expected = sync_managers();
        for n in [0usize, 1] {
            let sm = self.sm(n);
            if !(sm.enabled && sm.start == expected[n].start && sm.len == expected[n].len) {
                return Err(al_code::INVALID_MAILBOX_CONFIG);
            }
        }
        Ok(())
    }

    /// PRE-OP → SAFE-OP: the PDO mapping must be valid and the process data sync managers
    /// must hold exactly its bytes.
    fn configure_process_data(&mut self) -> Result<(), u16> {
        let outputs = od::process_image(&self.od, 0x1C12, Mapping::Rx)
            .map_err(|_| al_code::INVALID_OUTPUT_CONFIG)?;
        let inputs = od::process_image(&self.od, 0x1C13, Mapping::Tx)
            .map_err(|_| al_code::INVALID_INPUT_CONFIG)?;
        for (n, image, start, code) in [
            (2, &outputs, OUTPUTS, al_code::INVALID_OUTPUT_CONFIG),
            (3, &inputs, INPUTS, al_code::INVALID_INPUT_CONFIG),
        ] {
            let bytes = od::image_bytes(image);
            let sm = self.sm(n);
            if bytes > PROCESS_BYTES
                || usize::from(sm.len) != bytes
                || (bytes > 0 && (!sm.enabled || sm.start != start))
            {
                return Err(code);
            }
        }
        self.outputs_image = outputs;
        self.inputs_image = inputs;
        Ok(())
    }

    fn enter(&mut self, state: AlState) {
        if state <= AlState::PreOp {
            self.outputs_image.clear();
            self.inputs_image.clear();
        }
        if state == AlState::Init {
            self.mailbox_full = [false; SM_COUNT];
            self.mailbox_request = false;
        }
        // The watchdog runs from the moment the device enters OP.
        self.last_outputs_ns = now_ns();
        self.app.state_changed(&mut self.od, state);
        if state >= AlState::SafeOp {
            self.encode_inputs();
        }
    }

    fn after_frame(&mut self) {
        if std::mem::take(&mut self.mailbox_request) && self.mailbox_full[0] {
            self.mailbox_full[0] = false;
            self.counts.mailbox_requests += 1;
            let request = self.window(MAILBOX_OUT, MAILBOX_BYTES).to_vec();
            let pre_op = self.state == AlState::PreOp;
            let window = usize::from(MAILBOX_BYTES);
            let information = if self.sdo_info {
                sdo_info::serve(&request, window, &self.od)
            } else {
                None
            };
            let answers = information.unwrap_or_else(|| {
                vec![
                    coe::serve(&request, window, &mut self.od, pre_op).unwrap_or_else(|error| {
                        self.counts.mailbox_refused += 1;
                        coe::refusal(&request, window, &error)
                    }),
                ]
            });
            self.mailbox_pending = answers.into();
        }
        // One answer (or fragment of one) in SM1 at a time: the next when the MainDevice has
        // read the last.
        if !self.mailbox_full[1]
            && let Some(answer) = self.mailbox_pending.pop_front()
        {
            let window = usize::from(MAILBOX_BYTES);
            let at = usize::from(MAILBOX_IN);
            let n = answer.len().min(window);
            self.mem[at..at + n].copy_from_slice(&answer[..n]);
            self.mailbox_full[1] = true;
        }
        self.take_outputs();
    }

    /// New outputs in SAFE-OP or OP go to the dictionary and the application, whose inputs
    /// are then encoded for the next read.
    fn take_outputs(&mut self) {
        if std::mem::take(&mut self.outputs_written) && self.state >= AlState::SafeOp {
            self.counts.output_writes += 1;
            self.last_outputs_ns = now_ns();
            let mut at = usize::from(OUTPUTS);
            for m in &self.outputs_image {
                let n = usize::from(m.bits) / 8;
                let value = self.mem[at..at + n].to_vec();
                self.od.set(m.index, m.sub, &value);
                at += n;
            }
            self.app.outputs(&mut self.od, self.state == AlState::Op);
            self.encode_inputs();
        }
    }

    fn encode_inputs(&mut self) {
        let mut at = usize::from(INPUTS);
        for m in &self.inputs_image {
            let n = usize::from(m.bits) / 8;
            if let Ok(value) = self.od.read(m.index, m.sub) {
                self.mem[at..at + n].copy_from_slice(&value[..n]);
            }
            at += n;
        }
    }

    /// The address range of mailbox sync manager `n` (0 out, 1 in), when it is enabled.
    fn mailbox_window(&self, n: usize) -> Option<(usize, usize)> {
        let sm = self.sm(n);
        (sm.enabled && sm.len > 0).then(|| {
            let start = usize::from(sm.start);
            (start, start + usize::from(sm.len))
        })
    }

    fn window(&self, start: u16, len: u16) -> &[u8] {
        &self.mem[usize::from(start)..usize::from(start) + usize::from(len)]
    }

    fn sm(&self, n: usize) -> SmRegister {
        let at = REG_SM + 8 * n;
        SmRegister {
            start: self.get_u16(at),
            len: self.get_u16(at + 2),
            enabled: self.mem[at + 6] & 0x01 != 0,
        }
    }

    fn fmmu(&self, n: usize) -> FmmuRegister {
        let at = REG_FMMU + 16 * n;
        let kind = self.mem[at + 11];
        FmmuRegister {
            logical: self.get_u32(at),
            len: self.get_u16(at + 4),
            physical: self.get_u16(at + 8),
            read: kind & 0x01 != 0,
            write: kind & 0x02 != 0,
            active: self.mem[at + 12] & 0x01 != 0,
        }
    }

    fn set_status(&mut self, state: AlState, error: bool, code: u16) {
        self.error = error;
        let status = state as u16 | if error { 0x0010 } else { 0 };
        self.put_u16(REG_AL_STATUS, status);
        self.put_u16(REG_AL_CODE, code);
    }

    fn get_u16(&self, at: usize) -> u16 {
        u16::from_le_bytes([self.mem[at], self.mem[at + 1]])
    }

    fn get_u32(&self, at: usize) -> u32 {
        u32::from_le_bytes([
            self.mem[at],
            self.mem[at + 1],
            self.mem[at + 2],
            self.mem[at + 3],
        ])
    }

    fn put_u16(&mut self, at: usize, v: u16) {
        self.mem[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }
}

/// Registers the MainDevice cannot write: ESC information, DL and AL status, sync manager
/// status bytes, and the time registers that writes only trigger.
fn read_only(a: usize) -> bool {
    a < 0x0010
        || (REG_DL_STATUS..REG_DL_STATUS + 2).contains(&a)
        || (REG_AL_STATUS..REG_AL_STATUS + 6).contains(&a)
        || (REG_SM..REG_SM + 8 * SM_COUNT).contains(&a) && matches!((a - REG_SM) % 8, 5 | 7)
        || (REG_DC_RECEIVE..REG_DC_OFFSET).contains(&a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo;
    use crate::wire::{build, datagrams};

    /// Echoes output image writes into the statusword so that a test sees them come back.
    #[derive(Default)]
    struct Echo {
        outputs: u32,
        states: Vec<AlState>,
        /// Refuses OP without SYNC0, as a device on distributed clocks only does.
        wants_sync0: bool,
        pulses: u32,
    }

    impl Application for Echo {
        fn outputs(&mut self, od: &mut ObjectDictionary, operational: bool) {
            if operational {
                self.outputs += 1;
                let word = od.u16(servo::CONTROLWORD, 0);
                od.set(servo::STATUSWORD, 0, &word.to_le_bytes());
            }
        }
        fn state_changed(&mut self, od: &mut ObjectDictionary, state: AlState) {
            self.states.push(state);
            od.set(servo::STATUSWORD, 0, &0x0250u16.to_le_bytes());
        }
        fn sync0(&mut self, _od: &mut ObjectDictionary, operational: bool) {
            self.pulses += u32::from(operational);
        }
        fn may_enter_op(
            &self,
            _od: &ObjectDictionary,
            sync0: Option<(u64, u64)>,
        ) -> Result<(), u16> {
            match (self.wants_sync0, sync0) {
                (true, None) => Err(al_code::INVALID_SYNC_CONFIG),
                _ => Ok(()),
            }
        }
    }

    const STATION: u16 = 0x1000;

    fn device() -> Esc<Echo> {
        device_with(false)
    }

    /// A drive carrying one position (0x6064) and one target torque (0x6071).
    fn device_with(cycle_within_frame: bool) -> Esc<Echo> {
        use hil_drive_link::ObjectType;
        let od = servo::dictionary(
            servo::EMULATED,
            "test servo",
            &[servo::Carrier::new(
                servo::POSITION_ACTUAL,
                ObjectType::I32,
                1e-7,
            )],
            &[servo::Carrier::new(
                servo::TARGET_TORQUE,
                ObjectType::I16,
                1e-3,
            )],
        );
        let config = EscConfig {
            identity: servo::EMULATED,
            name: "test servo".into(),
            dc: false,
            cycle_within_frame,
            sdo_info: true,
        };
        let mut esc = Esc::new(&config, od, Echo::default());
        let mut f = build(
            [0x10; 6],
            &[(
                Command::Apwr,
                0,
                0,
                REG_STATION as u16,
                &STATION.to_le_bytes(),
            )],
        );
        esc.process(&mut f).unwrap();
        esc
    }

    /// One datagram to the device; its data and working counter.
    fn send(esc: &mut Esc<Echo>, cmd: Command, ado: u16, data: &[u8]) -> (Vec<u8>, u16) {
        let adp = match cmd {
            Command::Lrw | Command::Lrd | Command::Lwr => 0,
            _ => STATION,
        };
        let mut f = build([0x10; 6], &[(cmd, 1, adp, ado, data)]);
        esc.process(&mut f).unwrap();
        let d = datagrams(&f).unwrap()[0];
        let wkc = u16::from_le_bytes([f[d.wkc_at()], f[d.wkc_at() + 1]]);
        (f[d.data_at..d.data_at + d.len].to_vec(), wkc)
    }

    fn al(esc: &mut Esc<Echo>, control: u16) -> (u16, u16) {
        send(
            esc,
            Command::Fpwr,
            REG_AL_CONTROL as u16,
            &control.to_le_bytes(),
        );
        let (status, _) = send(esc, Command::Fprd, REG_AL_STATUS as u16, &[0; 6]);
        (
            u16::from_le_bytes([status[0], status[1]]),
            u16::from_le_bytes([status[4], status[5]]),
        )
    }

    fn sm(esc: &mut Esc<Echo>, n: u16, start: u16, len: u16, control: u8) {
        let mut b = start.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[control, 0, u8::from(len > 0), 0]);
        send(esc, Command::Fpwr, 0x0800 + 8 * n, &b);
    }

    fn fmmu(esc: &mut Esc<Echo>, n: u16, logical: u32, len: u16, physical: u16, kind: u8) {
        let mut b = logical.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[0, 7]);
        b.extend_from_slice(&physical.to_le_bytes());
        b.extend_from_slice(&[0, kind, 1, 0, 0, 0]);
        send(esc, Command::Fpwr, 0x0600 + 16 * n, &b);
    }

    fn mailboxes(esc: &mut Esc<Echo>) {
        sm(esc, 0, MAILBOX_OUT, MAILBOX_BYTES, 0x26);
        sm(esc, 1, MAILBOX_IN, MAILBOX_BYTES, 0x22);
    }

    #[test]
    fn a_broadcast_read_counts_the_device_and_addresses_stick() {
        let mut esc = device();
        let mut f = build([0x10; 6], &[(Command::Brd, 0, 0, 0, &[0])]);
        esc.process(&mut f).unwrap();
        let d = datagrams(&f).unwrap()[0];
        assert_eq!(f[d.data_at], 0x11, "ESC type ORed in");
        assert_eq!(wire::wkc_of(&f, 0), Some(1));
        assert_eq!(u16::from_le_bytes([f[d.adp_at()], f[d.adp_at() + 1]]), 1);
        assert_eq!(f[6], 0x12, "source MAC marked as a SubDevice's");
        assert_eq!(esc.station_address(), STATION);
        let (_, wkc) = send(&mut esc, Command::Fprd, 0x0130, &[0, 0]);
        assert_eq!(wkc, 1);
        // Another station address is not this device.
        let mut f = build([0x10; 6], &[(Command::Fprd, 0, 0x1001, 0x0130, &[0, 0])]);
        esc.process(&mut f).unwrap();
        assert_eq!(wire::wkc_of(&f, 0), Some(0));
    }

    #[test]
    fn the_sii_hands_out_the_identity_eight_bytes_at_a_time() {
        let mut esc = device();
        send(
            &mut esc,
            Command::Fpwr,
            0x0502,
            &[0x00, 0x01, 0x08, 0x00, 0, 0],
        );
        let (status, _) = send(&mut esc, Command::Fprd, 0x0502, &[0, 0]);
        assert_eq!(
            u16::from_le_bytes([status[0], status[1]]),
            0x0040,
            "8-byte reads, idle"
        );
        let (data, wkc) = send(&mut esc, Command::Fprd, 0x0508, &[0; 8]);
        assert_eq!(wkc, 1);
        assert_eq!(&data[..4], &servo::EMULATED.vendor.to_le_bytes());
        assert_eq!(&data[4..], &servo::EMULATED.product.to_le_bytes());
    }

    #[test]
    fn transitions_are_refused_with_their_al_status_codes() {
        let mut esc = device();
        // No mailbox configured: PRE-OP is refused, and the error holds until acknowledged.
        assert_eq!(
            al(&mut esc, 0x0002),
            (0x0011, al_code::INVALID_MAILBOX_CONFIG)
        );
        mailboxes(&mut esc);
        assert_eq!(
            al(&mut esc, 0x0002),
            (0x0011, al_code::INVALID_MAILBOX_CONFIG)
        );
        assert_eq!(al(&mut esc, 0x0012), (0x0002, 0));
        assert_eq!(
            al(&mut esc, 0x0003),
            (0x0012, al_code::BOOTSTRAP_NOT_SUPPORTED)
        );
        assert_eq!(al(&mut esc, 0x0015), (0x0012, al_code::UNKNOWN_STATE));
        assert_eq!(
            al(&mut esc, 0x0018),
            (0x0012, al_code::INVALID_STATE_CHANGE)
        );
        // SAFE-OP needs the process data sync managers to hold the mapped bytes exactly.
        assert_eq!(
            al(&mut esc, 0x0014),
            (0x0012, al_code::INVALID_OUTPUT_CONFIG)
        );
        assert_eq!(
            esc.counts.refused_transitions, 5,
            "the unacknowledged request was ignored"
        );
        assert_eq!(
            al(&mut esc, 0x0011),
            (0x0001, 0),
            "INIT with acknowledge is always taken"
        );
        assert_eq!(esc.state(), AlState::Init);
    }

    #[test]
    fn an_sdo_travels_through_the_mailbox_handshake() {
        let mut esc = device();
        mailboxes(&mut esc);
        al(&mut esc, 0x0002);
        let mut request = vec![0u8; usize::from(MAILBOX_BYTES)];
        request[..16].copy_from_slice(&[
            0x0A, 0, 0, 0, 0, 0x13, 0, 0x20, 0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0,
        ]);
        let (_, wkc) = send(&mut esc, Command::Fpwr, MAILBOX_OUT, &request);
        assert_eq!(wkc, 1);
        let (status, _) = send(&mut esc, Command::Fprd, 0x080D, &[0]);
        assert_eq!(status[0] & 0x08, 0x08, "the answer is in the read mailbox");
        let (answer, wkc) = send(&mut esc, Command::Fprd, MAILBOX_IN, &request);
        assert_eq!(wkc, 1);
        assert_eq!(answer[8], 0x43, "expedited upload of 4 bytes");
        assert_eq!(&answer[12..16], &servo::EMULATED.vendor.to_le_bytes());
        let (status, _) = send(&mut esc, Command::Fprd, 0x080D, &[0]);
        assert_eq!(status[0] & 0x08, 0, "reading the last byte empties it");
        let (_, wkc) = send(&mut esc, Command::Fprd, MAILBOX_IN, &request);
        assert_eq!(wkc, 0, "an empty mailbox gives no access");
        // A MainDevice that lost the answer toggles the repeat bit (SOEM writes the status
        // and activate bytes as one word): the answer comes again, the toggle acknowledged.
        let (sm1, _) = send(&mut esc, Command::Fprd, 0x080D, &[0, 0, 0]);
        send(&mut esc, Command::Fpwr, 0x080D, &[sm1[0], sm1[1] ^ 0x02]);
        let (sm1_after, _) = send(&mut esc, Command::Fprd, 0x080D, &[0, 0, 0]);
        assert_eq!(sm1_after[0] & 0x08, 0x08, "the answer is offered again");
        assert_eq!(
            sm1_after[2] & 0x02,
            (sm1[1] ^ 0x02) & 0x02,
            "the toggle acknowledged"
        );
        let (again, wkc) = send(&mut esc, Command::Fprd, MAILBOX_IN, &request);
        assert_eq!((wkc, &again[..16]), (1, &answer[..16]));
        assert_eq!(esc.counts.mailbox_repeats, 1);
    }

    /// While a refusal's error indication is set, a request for INIT without acknowledge is
    /// taken and clears it (SOES's behaviour; a MainDevice closing the bus sends it).
    #[test]
    fn a_request_for_init_clears_the_error_indication() {
        let mut esc = device();
        assert_eq!(
            al(&mut esc, 0x0002),
            (0x0011, al_code::INVALID_MAILBOX_CONFIG)
        );
        assert_eq!(al(&mut esc, 0x0001), (0x0001, 0));
    }

    /// The loop's mapping of one input, one sensor: controlword and target torque out;
    /// statusword, error code and position actual in.
    const OUT_BYTES: u16 = 2 + 2;
    const IN_BYTES: u16 = 2 + 2 + 4;

    /// PRE-OP with the sync managers and FMMUs of the default mapping: ready for SAFE-OP.
    fn process_data_configured() -> Esc<Echo> {
        process_data_configured_with(false)
    }

    fn process_data_configured_with(cycle_within_frame: bool) -> Esc<Echo> {
        let mut esc = device_with(cycle_within_frame);
        mailboxes(&mut esc);
        al(&mut esc, 0x0002);
        sm(&mut esc, 2, OUTPUTS, OUT_BYTES, 0x64);
        sm(&mut esc, 3, INPUTS, IN_BYTES, 0x20);
        fmmu(&mut esc, 0, u32::from(IN_BYTES), OUT_BYTES, OUTPUTS, 0x02);
        fmmu(&mut esc, 1, 0, IN_BYTES, INPUTS, 0x01);
        esc
    }

    #[test]
    fn process_data_crosses_the_fmmus_with_a_working_counter_of_three() {
        let mut esc = process_data_configured();
        let (out_bytes, in_bytes) = (OUT_BYTES, IN_BYTES);
        assert_eq!(al(&mut esc, 0x0004), (0x0004, 0));
        assert_eq!(al(&mut esc, 0x0008), (0x0008, 0));
        assert_eq!(
            esc.app.states,
            vec![AlState::PreOp, AlState::SafeOp, AlState::Op]
        );
        let mut image = vec![0u8; usize::from(in_bytes + out_bytes)];
        image[usize::from(in_bytes)..usize::from(in_bytes) + 2]
            .copy_from_slice(&0x000Fu16.to_le_bytes());
        let (first, wkc) = send(&mut esc, Command::Lrw, 0, &image);
        assert_eq!(wkc, 3);
        assert_eq!(
            &first[..2],
            &0x0250u16.to_le_bytes(),
            "inputs as before this write"
        );
        let (second, _) = send(&mut esc, Command::Lrw, 0, &image);
        assert_eq!(
            &second[..2],
            &0x000Fu16.to_le_bytes(),
            "the write came back"
        );
        assert_eq!(esc.app.outputs, 2);
        // Back to INIT: the cyclic set-up is gone.
        al(&mut esc, 0x0001);
        assert_eq!(esc.state(), AlState::Init);
    }

    /// SYNC0 as a MainDevice sets it (ETG.1000.4 §6.8.5): on only with cyclic operation and
    /// SYNC0 both active and a period; its pulses on the device's clock are the start plus
    /// whole periods, less the system time offset; a device that wants SYNC0 refuses OP
    /// without it (0x0030), and a pulse in OP runs the application.
    #[test]
    fn sync0_comes_from_its_registers_and_gates_op() {
        let mut esc = process_data_configured();
        esc.app.wants_sync0 = true;
        assert_eq!(al(&mut esc, 0x0004), (0x0004, 0));
        assert_eq!(
            al(&mut esc, 0x0008),
            (0x0014, al_code::INVALID_SYNC_CONFIG),
            "SAFE-OP with the error indication"
        );
        let write = |esc: &mut Esc<Echo>, at: usize, bytes: &[u8]| {
            send(esc, Command::Fpwr, at as u16, bytes);
        };
        // The system time runs 1 µs ahead of the device's clock.
        write(&mut esc, REG_DC_OFFSET, &1000i64.to_le_bytes());
        write(&mut esc, REG_DC_START_TIME, &5_000_000u64.to_le_bytes());
        write(&mut esc, REG_DC_SYNC0_CYCLE, &1_000_000u32.to_le_bytes());
        assert_eq!(esc.sync0(), None, "not active yet");
        write(&mut esc, REG_DC_ACTIVATION, &[0x01]);
        assert_eq!(esc.sync0(), None, "cyclic operation without SYNC0");
        write(&mut esc, REG_DC_ACTIVATION, &[0x03]);
        assert_eq!(esc.sync0(), Some((5_000_000, 1_000_000)));
        assert_eq!(esc.sync0_at(2), Some(7_000_000 - 1000));
        esc.pulse_sync0();
        assert_eq!(esc.app.pulses, 0, "in SAFE-OP the outputs are not taken");
        assert_eq!(al(&mut esc, 0x0018), (0x0008, 0), "acknowledged, now OP");
        esc.pulse_sync0();
        assert_eq!(esc.app.pulses, 1);
    }

    /// An emulated drive whose cycle takes no time: the frame that writes the outputs reads
    /// the inputs the application set for them.
    #[test]
    fn a_cycle_within_the_frame_answers_with_the_inputs_after_the_outputs() {
        let mut esc = process_data_configured_with(true);
        al(&mut esc, 0x0004);
        al(&mut esc, 0x0008);
        let mut image = vec![0u8; usize::from(IN_BYTES + OUT_BYTES)];
        let at = usize::from(IN_BYTES);
        image[at..at + 2].copy_from_slice(&0x000Fu16.to_le_bytes());
        let (first, wkc) = send(&mut esc, Command::Lrw, 0, &image);
        assert_eq!(wkc, 3);
        assert_eq!(&first[..2], &0x000Fu16.to_le_bytes(), "the inputs after it");
        assert_eq!(esc.app.outputs, 1, "one application run per frame");
    }

    /// A MainDevice that keeps the watchdog off until its cycle starts (as the bridge does
    /// while the loop's processes attach) and then sets it: the watchdog counts from there,
    /// not from the last output image, seconds before. It counted from that image once, and
    /// a loop slow to attach found its drive dropped to SAFE-OP before the first cycle.
    #[test]
    fn a_watchdog_counts_from_when_it_is_set() {
        let mut esc = process_data_configured();
        let off = 0u16.to_le_bytes();
        send(&mut esc, Command::Fpwr, REG_PD_WATCHDOG as u16, &off);
        al(&mut esc, 0x0004);
        al(&mut esc, 0x0008);
        assert_eq!(esc.state(), AlState::Op);
        esc.last_outputs_ns = now_ns() - 5_000_000_000;
        assert!(!esc.watchdog_expired(), "off");
        let two_ms = 20u16.to_le_bytes();
        send(&mut esc, Command::Fpwr, REG_PD_WATCHDOG as u16, &two_ms);
        assert!(!esc.watchdog_expired(), "counting from when it was set");
        esc.last_outputs_ns = now_ns() - 3_000_000;
        assert!(esc.watchdog_expired(), "3 ms without an output image");
    }

    #[test]
    fn the_process_data_watchdog_is_the_masters_to_set() {
        let mut esc = device();
        assert_eq!(
            esc.watchdog_ns(),
            Some(100_000_000),
            "power-on: 1000 × 100 µs"
        );
        send(
            &mut esc,
            Command::Fpwr,
            REG_PD_WATCHDOG as u16,
            &0u16.to_le_bytes(),
        );
        assert_eq!(esc.watchdog_ns(), None, "0 turns it off");
        send(
            &mut esc,
            Command::Fpwr,
            REG_PD_WATCHDOG as u16,
            &20u16.to_le_bytes(),
        );
        assert_eq!(esc.watchdog_ns(), Some(2_000_000));
        assert!(!esc.watchdog_expired(), "only OP has a watchdog");

        esc.drop_to(AlState::Init, al_code::SYNC_WATCHDOG);
        let (status, _) = send(&mut esc, Command::Fprd, REG_AL_STATUS as u16, &[0; 6]);
        assert_eq!(
            &status[..2],
            &0x0011u16.to_le_bytes(),
            "INIT with the error flag"
        );
        assert_eq!(&status[4..6], &al_code::SYNC_WATCHDOG.to_le_bytes());
    }
}
