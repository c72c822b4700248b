//! The emulated drive on EtherCAT: a CiA 402 servo SubDevice (`hil_ethercat::esc`) of
//! standard objects only, whose application is a rig's plant model. It runs synchronous with
//! the SM2 event (0x1C32:01 = 1): each new output image is one drive cycle, so the
//! MainDevice's cycle is the drive's. Its cycle takes no time: a frame reads the actual
//! values after the target it wrote (`EscConfig::cycle_within_frame`), so that one frame per
//! tick carries command k out and sensor k+1 back, and a loop through the drive is the
//! simulated plant's, sample for sample.
//!
//! Time starts with the drive: the output images that walk the state machine to "operation
//! enabled" move no plant, and every image after that is one cycle k: the controlword moves
//! the state machine; the target drives the plant over `[t_k, t_k+1)` while the drive is
//! enabled (no force otherwise); then the actual values of cycle k+1 are set.
//!
//! The mode of operation (0x6060, set in PRE-OP) says what the target is: in CST the rig's
//! input itself (0x6071), in CSV and CSP a set point (0x60FF, 0x607A) that the drive's own
//! loops (`hil_sim::servo`, on the rig's tuning) turn into the rig's input, closed on the
//! position it reports in 0x6064.

use hil_contract::{Layout, MAX_SIGNALS};
use hil_drive_link::OperatingMode;
use hil_drive_link::cia402::{DriveStateMachine, ERROR_WATCHDOG, State};
use hil_ethercat::esc::{AlState, Application, Esc, EscConfig, al_code};
use hil_ethercat::od::{Mapping, ObjectDictionary};
use hil_ethercat::servo::{self, Carrier};
use hil_ethercat::socket::RawSocket;
use hil_ethercat::wire;
use hil_ethercat::{described, esi};
use hil_rig::RigConfig;
use hil_sim::Plant;
use hil_sim::servo::{DriveLoops, ServoTuning, SetPoint};
use hil_transport::clock::now_ns;
use hil_transport::stop::StopFlag;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// CiA 402 error code (0x603F) of a drive that lost its synchronisation: "sync controller".
const ERROR_SYNC_CONTROLLER: u16 = 0x8700;

/// Faults the EtherCAT drive injects.
#[derive(Debug, Clone, Default)]
pub struct EthercatFaults {
    /// Probability that a frame is lost on its way to the drive (neither served nor
    /// answered: the MainDevice times out on it).
    pub drop: f64,
    /// Probability that a frame in OP comes back with its process data unserved: the drive
    /// takes no outputs and runs no cycle, the working counter stays 0 (the AL status and the
    /// time are read as ever).
    pub wkc_error: f64,
    /// From this drive cycle on, the drive answers nothing for `stall_cycles` frames.
    pub stall_at: Option<u64>,
    pub stall_frames: u64,
    /// At this cycle the drive faults with `fault_code` (CiA 402 fault, torque off).
    pub fault_at: Option<u64>,
    pub fault_code: u16,
    /// The drive answers not the n-th frame it gets before it is in OP (from 1): a frame of the
    /// MainDevice's way to OP is lost, as on a machine too busy to answer in time.
    pub lose_bring_up_frame: Option<u64>,
    /// At this drive cycle the drive leaves OP for SAFE-OP (AL status code 0x001A).
    pub leave_op_at: Option<u64>,
    /// The drive runs on distributed clocks only: it refuses OP unless SYNC0 runs at its
    /// cycle time (AL status code 0x0030), as drives whose ESI has a DC op mode only do.
    pub dc_only: bool,
    pub seed: u64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct EthercatReport {
    pub interface: String,
    pub frames: u64,
    pub malformed: u64,
    pub mailbox_requests: u64,
    pub cycles: u64,
    /// Output images before the drive was first enabled (the state machine's walk, no cycle).
    pub images_before_start: u64,
    pub refused_transitions: u64,
    pub last_al_code: u16,
    pub reached_op: bool,
    /// Frames lost by injection, by the drive cycle they were lost in.
    pub dropped: Vec<u64>,
    /// Frames whose process data was left unserved by injection, by the drive cycle.
    pub wkc_errors: Vec<u64>,
    /// Frames before OP lost by injection, by their number among those frames.
    pub dropped_bring_up: Vec<u64>,
    pub stalled_frames: u64,
    pub faults: Vec<u64>,
    pub watchdog_faults: u64,
    /// The cycle at which the drive left OP by injection.
    pub left_op: Option<u64>,
    /// SYNC0 pulses served (distributed clocks), and those served more than half a period
    /// after their time (this process was kept off the cores).
    pub sync0_pulses: u64,
    pub sync0_late: u64,
    /// The mode of operation the MainDevice set (0x6060) when the drive last entered SAFE-OP.
    pub mode_of_operation: i8,
    #[serde(flatten)]
    pub changes: crate::StateChanges,
    pub ended_by: String,
}

/// The objects the drive's signals travel in, in the rig's layout order, and those of the set
/// points of CSV and CSP (none for a rig without a position its loops could close on).
#[derive(Debug, Clone)]
pub struct DriveObjects {
    pub sensors: Vec<Carrier>,
    pub inputs: Vec<Carrier>,
    pub target_position: Option<Carrier>,
    pub target_velocity: Option<Carrier>,
}

/// What drive to be: the rig behind it, the objects its signals travel in, and the ESI file's
/// device it is (`None`: this project's own standard drive).
#[derive(Debug, Clone)]
pub struct DriveSpec {
    pub rig: RigConfig,
    pub objects: DriveObjects,
    pub esi: Option<esi::Device>,
}

/// The drive's own loops in CSV or CSP: what it reads its set point from, and which sensor
/// signal is its position.
struct OwnLoops {
    loops: DriveLoops,
    set_point: Carrier,
    position: usize,
}

/// The servo behind the ESC.
pub struct ServoDrive {
    rig: RigConfig,
    plant: Option<Box<dyn Plant>>,
    machine: DriveStateMachine,
    cycle: u64,
    /// The drive has been enabled since it entered SAFE-OP: every output image is a cycle.
    started: bool,
    fault_at: Option<(u64, u16)>,
    /// What carries each sensor signal and input, in the rig's layout order.
    sensors: Vec<Carrier>,
    inputs: Vec<Carrier>,
    set_points: [Option<Carrier>; 2],
    tuning: Option<ServoTuning>,
    /// In CSV or CSP, from SAFE-OP on.
    loops: Option<OwnLoops>,
    dc_only: bool,
    pub report: EthercatReport,
}

impl ServoDrive {
    pub fn new(rig: RigConfig, fault_at: Option<(u64, u16)>, objects: DriveObjects) -> ServoDrive {
        // Loops need a tuning for the axis and a position to close on.
        let has_position = objects
            .sensors
            .iter()
            .any(|c| c.object.index == servo::POSITION_ACTUAL);
        let tuning = ServoTuning::for_rig(&rig).filter(|_| has_position);
        ServoDrive {
            sensors: objects.sensors,
            inputs: objects.inputs,
            set_points: [objects.target_velocity, objects.target_position],
            tuning,
            loops: None,
            rig,
            plant: None,
            machine: DriveStateMachine::default(),
            cycle: 0,
            started: false,
            fault_at,
            dc_only: false,
            report: EthercatReport::default(),
        }
    }

    /// The ESC and dictionary of the drive `device` describes, its signals in the objects the
    /// rig's carriers name (each must be in the file, mappable the way it travels), and the
    /// modes the file's drive offers of those this one can run.
    fn described_by(
        &mut self,
        device: &esi::Device,
    ) -> std::io::Result<(EscConfig, ObjectDictionary)> {
        let refuse = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, why);
        let mut od = described::dictionary(device).map_err(refuse)?;
        let label = format!(
            "drive {:#x}:{:#x} ({})",
            device.id.vendor, device.id.product, device.name
        );
        let set_points = self.set_points.iter().flatten();
        let travels = self.sensors.iter().map(|c| (c, Mapping::Tx)).chain(
            self.inputs
                .iter()
                .chain(set_points)
                .map(|c| (c, Mapping::Rx)),
        );
        for (c, direction) in travels {
            let o = c.object;
            match od.entry(o.index, o.sub) {
                Some(e)
                    if e.mapping.allows(direction)
                        && e.data_type.bytes() * 8 == usize::from(o.bits) => {}
                _ => {
                    return Err(refuse(format!(
                        "{label} has no {}-bit object {:#06x}:{:02x} ({}) mappable {}; rig `{}` needs it",
                        o.bits,
                        o.index,
                        o.sub,
                        servo::object_name(o.index),
                        if direction == Mapping::Tx {
                            "into a TxPDO"
                        } else {
                            "into an RxPDO"
                        },
                        self.rig.name()
                    )));
                }
            }
        }
        let offered = od.u32(servo::SUPPORTED_MODES, 0);
        let cyclic = servo::SUPPORTS_CYCLIC;
        od.set(
            servo::SUPPORTED_MODES,
            0,
            &((offered & !cyclic) | (offered & self.supported_modes())).to_le_bytes(),
        );
        self.dc_only = device.dc_only();
        let config = EscConfig {
            identity: described::identity(device),
            name: device.name.clone(),
            dc: !device.dc_modes.is_empty(),
            cycle_within_frame: true,
            sdo_info: device.coe.as_ref().is_some_and(|c| c.sdo_info),
        };
        Ok((config, od))
    }

    /// The modes this drive offers (0x6502): CSV and CSP where it has loops to run them.
    pub fn supported_modes(&self) -> u32 {
        let mut modes = OperatingMode::Cst.supported_bit();
        if self.tuning.is_some() {
            for (mode, carrier) in [OperatingMode::Csv, OperatingMode::Csp]
                .into_iter()
                .zip(&self.set_points)
            {
                if carrier.is_some() {
                    modes |= mode.supported_bit();
                }
            }
        }
        modes
    }

    /// The drive's loops for the mode the MainDevice set (0x6060); none in CST.
    fn own_loops(&self, od: &ObjectDictionary, dt_s: f64) -> Option<OwnLoops> {
        let mode = OperatingMode::of_code(od.u8(servo::MODES_OF_OPERATION, 0) as i8)?;
        let (set_point, carrier) = match mode {
            OperatingMode::Cst => return None,
            OperatingMode::Csv => (SetPoint::Velocity, self.set_points[0]?),
            OperatingMode::Csp => (SetPoint::Position, self.set_points[1]?),
        };
        Some(OwnLoops {
            loops: DriveLoops::new(set_point, self.tuning?, dt_s),
            set_point: carrier,
            position: self
                .sensors
                .iter()
                .position(|c| c.object.index == servo::POSITION_ACTUAL)?,
        })
    }

    /// Whether the MainDevice set the drive to distributed clocks (0x1C32:01 = 2).
    fn on_dc(od: &ObjectDictionary) -> bool {
        od.u16(servo::SM2_PARAMETERS, 1) == servo::SYNC_DC
    }

    fn publish(&self, od: &mut ObjectDictionary) {
        let mut y = [0.0; MAX_SIGNALS];
        let n = self.sensors.len();
        if let Some(plant) = &self.plant {
            plant.measure(self.cycle, &mut y[..n]);
        }
        od.set(
            servo::STATUSWORD,
            0,
            &self.machine.statusword().to_le_bytes(),
        );
        od.set(
            servo::ERROR_CODE,
            0,
            &self.machine.error_code().to_le_bytes(),
        );
        for (c, v) in self.sensors.iter().zip(&y[..n]) {
            od.set(c.object.index, c.object.sub, &c.kind.encode(*v, c.scale));
        }
    }

    /// The plant at the cycle time the MainDevice set (0x1C32:02), with the loop's default
    /// seed: a lockstep loop then sees the sensor noise of `--plant sim`.
    fn build_plant(&mut self, od: &mut ObjectDictionary) {
        let cycle_ns = od
            .u32(servo::SM2_PARAMETERS, 2)
            .clamp(10_000, 1_000_000_000);
        let no_disturbances = Layout::new(Vec::<String>::new());
        let dt_s = f64::from(cycle_ns) * 1e-9;
        self.plant = hil_sim::build(&self.rig, &no_disturbances, dt_s, 1).ok();
        self.loops = self.own_loops(od, dt_s);
        self.report.mode_of_operation = od.u8(servo::MODES_OF_OPERATION, 0) as i8;
        od.set(
            servo::MODES_DISPLAY,
            0,
            &od.read(servo::MODES_OF_OPERATION, 0)
                .map(<[u8]>::to_vec)
                .unwrap_or_default(),
        );
        self.cycle = 0;
        self.started = false;
        self.machine = DriveStateMachine::default();
    }
}

impl ServoDrive {
    /// One drive cycle on the outputs in the dictionary: the state machine, and once the drive
    /// has been enabled, the plant over `[t_k, t_k+1)`.
    fn cycle(&mut self, od: &mut ObjectDictionary) {
        if self.plant.is_none() {
            return;
        }
        // The state machine follows the controlword of every output image, as a drive's does.
        let before = self.machine.state();
        self.machine.apply(od.u16(servo::CONTROLWORD, 0));
        let after = self.machine.state();
        self.report.changes.observe(before, after, self.cycle);
        let is_cycle = self.started;
        self.started |= after == State::OperationEnabled;
        if !is_cycle {
            self.report.images_before_start += 1;
            self.publish(od);
            return;
        }
        if let Some((at, code)) = self.fault_at
            && at == self.cycle
        {
            self.machine.fault(code);
            self.report.faults.push(self.cycle);
        }
        let mut u = [0.0; MAX_SIGNALS];
        let n = self.inputs.len();
        let read = |c: &Carrier| match od.read(c.object.index, c.object.sub) {
            Ok(bytes) => c.kind.decode(bytes, c.scale),
            Err(_) => 0.0,
        };
        match (&mut self.loops, self.plant.as_ref()) {
            (Some(own), Some(plant)) if self.machine.torque_enabled() => {
                // The position as 0x6064 reports it at the cycle's start.
                let mut y = [0.0; MAX_SIGNALS];
                plant.measure(self.cycle, &mut y[..self.sensors.len()]);
                let position = self.sensors[own.position].quantise(y[own.position]);
                u[0] = own.loops.demand(read(&own.set_point), position);
            }
            (Some(own), _) => own.loops.reset(),
            (None, _) if self.machine.torque_enabled() => {
                for (c, v) in self.inputs.iter().zip(&mut u[..n]) {
                    *v = read(c);
                }
            }
            (None, _) => {}
        }
        if let Some(plant) = self.plant.as_mut() {
            plant.advance(&u[..n], &[]);
        }
        self.cycle += 1;
        self.report.cycles += 1;
        self.publish(od);
    }
}

impl Application for ServoDrive {
    fn outputs(&mut self, od: &mut ObjectDictionary, operational: bool) {
        // On distributed clocks the outputs wait for the next SYNC0 pulse.
        if operational && !Self::on_dc(od) {
            self.cycle(od);
        }
    }

    fn sync0(&mut self, od: &mut ObjectDictionary, operational: bool) {
        if Self::on_dc(od) {
            self.report.sync0_pulses += 1;
            if operational {
                self.cycle(od);
            }
        }
    }

    fn may_enter_op(&self, od: &ObjectDictionary, sync0: Option<(u64, u64)>) -> Result<(), u16> {
        let cycle_ns = u64::from(od.u32(servo::SM2_PARAMETERS, 2));
        match (Self::on_dc(od), sync0) {
            (true, None) => Err(al_code::INVALID_SYNC_CONFIG),
            (true, Some((_, period))) if period != cycle_ns => {
                Err(al_code::INVALID_SYNC_CYCLE_TIME)
            }
            (false, _) if self.dc_only => Err(al_code::INVALID_SYNC_CONFIG),
            _ => Ok(()),
        }
    }

    fn state_changed(&mut self, od: &mut ObjectDictionary, state: AlState) {
        match state {
            AlState::SafeOp if self.plant.is_none() || self.cycle == 0 => {
                self.build_plant(od);
                self.publish(od);
            }
            AlState::Op => self.report.reached_op = true,
            // Out of the cyclic states the drive is off; a new start builds a new plant.
            AlState::Init | AlState::PreOp => {
                self.plant = None;
                self.machine = DriveStateMachine::default();
            }
            _ => {}
        }
    }
}

impl ServoDrive {
    /// The process data watchdog expired: an enabled drive faults (torque off).
    fn watchdog_fault(&mut self, od: &mut ObjectDictionary) {
        if !self.machine.torque_enabled() {
            return;
        }
        self.machine.fault(ERROR_WATCHDOG);
        self.report.watchdog_faults += 1;
        self.publish(od);
    }
}

/// Serves frames on `socket` until stopped or, with `once`, until the MainDevice that took
/// the drive to OP takes the bus back to INIT or falls silent for 2 s.
/// `on_report` gets the counts every second and at the end, so that a killed emulator leaves
/// its last state.
pub fn serve(
    socket: &RawSocket,
    spec: DriveSpec,
    faults: &EthercatFaults,
    once: bool,
    stop: &StopFlag,
    mut on_report: impl FnMut(&EthercatReport),
) -> std::io::Result<()> {
    let fault_at = faults.fault_at.map(|at| (at, faults.fault_code));
    let mut drive = ServoDrive::new(spec.rig, fault_at, spec.objects);
    let (config, od) = match &spec.esi {
        Some(device) => drive.described_by(device)?,
        None => {
            let name = format!("hil emulated servo ({})", drive.rig.name());
            let mut od = servo::dictionary(servo::EMULATED, &name, &drive.sensors, &drive.inputs);
            od.set(
                servo::SUPPORTED_MODES,
                0,
                &drive.supported_modes().to_le_bytes(),
            );
            let config = EscConfig {
                identity: servo::EMULATED,
                name,
                dc: true,
                cycle_within_frame: true,
                sdo_info: true,
            };
            (config, od)
        }
    };
    drive.dc_only |= faults.dc_only;
    let mut esc = Esc::new(&config, od, drive);
    let mut pulse = None;
    esc.app.report.interface = socket.interface().to_string();
    let mut rng = ChaCha8Rng::seed_from_u64(faults.seed);
    let mut buf = vec![0u8; 2048];
    let mut next_report = now_ns() + 1_000_000_000;
    let mut stalled = 0u64;
    let mut before_op = 0u64;
    let mut heard_ns = now_ns();
    let mut ended_by = "stopped";
    while !stop.is_set() {
        let quiet = now_ns() + 10_000_000;
        let deadline = next_pulse(&esc, &mut pulse).map_or(quiet, |at| at.min(quiet));
        let got = socket.recv(&mut buf, Some(deadline))?;
        pulse_due(&mut esc, &mut pulse);
        if esc.watchdog_expired() {
            let Esc { od, app, .. } = &mut esc;
            app.watchdog_fault(od);
            esc.drop_to(AlState::SafeOp, al_code::SYNC_WATCHDOG);
        }
        if let Some(at) = faults.leave_op_at
            && esc.state() == AlState::Op
            && esc.app.cycle >= at
            && esc.app.report.left_op.is_none()
        {
            esc.app.report.left_op = Some(esc.app.cycle);
            esc.drop_to(AlState::SafeOp, al_code::SYNC_ERROR);
            // The drive's power stage goes off with its sync: a CiA 402 fault to reset.
            esc.app.machine.fault(ERROR_SYNC_CONTROLLER);
            esc.app.report.faults.push(esc.app.cycle);
        }
        if once && esc.app.report.reached_op {
            // It still polls the AL status after its request: answer until it is quiet.
            if esc.state() == AlState::Init && now_ns().saturating_sub(heard_ns) > 300_000_000 {
                ended_by = "the MainDevice took the bus back to INIT";
                break;
            }
            if now_ns().saturating_sub(heard_ns) > 2_000_000_000 {
                ended_by = "the MainDevice fell silent";
                break;
            }
        }
        if now_ns() >= next_report {
            snapshot(&mut esc);
            on_report(&esc.app.report);
            next_report = now_ns() + 1_000_000_000;
        }
        let Some(n) = got else { continue };
        heard_ns = now_ns();
        let frame = &mut buf[..n];
        // Only frames from a MainDevice: a SubDevice's reply has the locally administered bit.
        if n < wire::ETHERNET_HEADER || frame[6] & 0x02 != 0 {
            continue;
        }
        let cycle = esc.app.cycle;
        // A stall, once begun, holds whatever state the drive falls into meanwhile.
        let stalling = stalled > 0
            || (esc.state() == AlState::Op && faults.stall_at.is_some_and(|at| cycle >= at));
        if stalling && stalled < faults.stall_frames {
            stalled += 1;
            esc.app.report.stalled_frames = stalled;
            continue;
        }
        if esc.state() != AlState::Op && !esc.app.report.reached_op {
            before_op += 1;
            if faults.lose_bring_up_frame == Some(before_op) {
                esc.app.report.dropped_bring_up.push(before_op);
                continue;
            }
        }
        if faults.drop > 0.0 && esc.state() == AlState::Op && rng.random::<f64>() < faults.drop {
            esc.app.report.dropped.push(cycle);
            continue;
        }
        // Only a frame with process data can carry a working-counter error.
        let passed = esc.counts.logical_passed;
        esc.pass_logical_once = faults.wkc_error > 0.0
            && esc.state() == AlState::Op
            && rng.random::<f64>() < faults.wkc_error;
        if esc.process(frame).is_ok() {
            socket.send(frame)?;
        }
        if esc.counts.logical_passed > passed {
            esc.app.report.wkc_errors.push(cycle);
        }
    }
    snapshot(&mut esc);
    esc.app.report.ended_by = ended_by.into();
    on_report(&esc.app.report);
    Ok(())
}

/// When the next SYNC0 pulse comes on this machine's clock, `n` its number (counted from the
/// first pulse the MainDevice set); `None` while SYNC0 is off or the drive below SAFE-OP.
fn next_pulse(esc: &Esc<ServoDrive>, n: &mut Option<u64>) -> Option<u64> {
    let Some((_, period)) = esc.sync0().filter(|_| esc.state() >= AlState::SafeOp) else {
        *n = None;
        return None;
    };
    let first = esc.sync0_at(0)?;
    let now = now_ns();
    let next = *n.get_or_insert_with(|| now.saturating_sub(first).div_ceil(period));
    esc.sync0_at(next)
}

/// Serves the SYNC0 pulses due by now, each one drive cycle: a drive synchronised to SYNC0
/// runs every pulse, late or not.
fn pulse_due(esc: &mut Esc<ServoDrive>, n: &mut Option<u64>) {
    let Some((_, period)) = esc.sync0() else {
        return;
    };
    while let Some(at) = next_pulse(esc, n)
        && at <= now_ns()
    {
        if now_ns() - at > period / 2 {
            esc.app.report.sync0_late += 1;
        }
        esc.pulse_sync0();
        *n = n.map(|k| k + 1);
    }
}

fn snapshot(esc: &mut Esc<ServoDrive>) {
    let counts = esc.counts.clone();
    let r = &mut esc.app.report;
    r.frames = counts.frames;
    r.malformed = counts.malformed;
    r.mailbox_requests = counts.mailbox_requests;
    r.refused_transitions = counts.refused_transitions;
    r.last_al_code = counts.last_al_code;
}
