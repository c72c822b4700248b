//! `hil drive-emu`: a drive emulator on a real socket, the stand-in for the drive of a bench.

use std::path::PathBuf;

use anyhow::Context;
use hil_drive_emu::ethercat::{DriveObjects, DriveSpec, EthercatFaults, EthercatReport};
use hil_drive_emu::{EmulatorOptions, FaultPlan, SessionReport, serve};
use hil_drive_link::DriveConfig;
use hil_drive_link::DriveUrl;
use hil_drive_link::cia402::{TARGET_POSITION_SIGNAL, TARGET_VELOCITY_SIGNAL};
use hil_drive_link::transport::UdpServer;
use hil_ethercat::servo;
use hil_ethercat::socket::RawSocket;
use hil_plan::settings::{LoopArgs, read_section};
use hil_rig::{DEFAULT_RIG, RigConfig};
use hil_runtime::cli::BadInput;
use hil_transport::clock::request_realtime;
use hil_transport::stop::StopFlag;

#[derive(clap::Args, Debug)]
pub struct DriveEmuArgs {
    /// Where to listen, e.g. udp://0.0.0.0:7700 (port 0: any free port, printed at start) ...
    #[arg(
        long,
        value_name = "URL",
        required_unless_present = "ethercat",
        conflicts_with = "ethercat"
    )]
    listen: Option<String>,
    /// ... or be an EtherCAT SubDevice on this network interface (needs CAP_NET_RAW), e.g.
    /// one end of a veth pair whose other end the bridge's MainDevice uses.
    #[arg(long, value_name = "IFACE")]
    ethercat: Option<String>,
    /// The rig behind the drive (its model with default parameters) ...
    #[arg(long, value_name = "NAME")]
    rig: Option<String>,
    /// ... or the [rig] section of a loop configuration.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Probability that a frame the drive sends is lost.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    drop: f64,
    /// EtherCAT: probability that a frame in OP comes back with its process data unserved
    /// (working counter 0: no outputs taken, no cycle run).
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    wkc_error: f64,
    /// Probability that a frame is sent twice.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    duplicate: f64,
    /// Probability that a frame is held back and sent after the next one.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    reorder: f64,
    /// Every frame leaves this much later.
    #[arg(long, default_value_t = 0.0, value_name = "US")]
    delay_us: f64,
    /// Plus a uniformly distributed extra delay up to this.
    #[arg(long, default_value_t = 0.0, value_name = "US")]
    jitter_us: f64,
    /// From this cycle on the link is dead both ways for --stall-cycles cycles (EtherCAT: the
    /// drive answers none of that many frames).
    #[arg(long, value_name = "CYCLE")]
    stall_at: Option<u64>,
    #[arg(long, default_value_t = 0, value_name = "N")]
    stall_cycles: u64,
    /// EtherCAT: the drive faults at this cycle with --fault-code (torque off until a fault
    /// reset and a new enable).
    #[arg(long, value_name = "CYCLE")]
    fault_at: Option<u64>,
    /// CiA 402 error code (0x603F) of that fault, e.g. 0x2310 (overcurrent).
    #[arg(long, default_value = "0x2310", value_parser = parse_u16, value_name = "CODE")]
    fault_code: u16,
    /// EtherCAT: the drive does not answer the N-th frame (from 1) of the MainDevice's way to
    /// OP, as a machine too busy to answer in time would not.
    #[arg(long, value_name = "N")]
    lose_bring_up_frame: Option<u64>,
    /// EtherCAT: at this cycle the drive leaves OP for SAFE-OP with AL status code 0x001A
    /// (synchronisation error), as a drive that loses its sync does.
    #[arg(long, value_name = "CYCLE")]
    leave_op_at: Option<u64>,
    /// EtherCAT: the drive runs on distributed clocks only: it refuses OP unless SYNC0 runs
    /// at its cycle time (AL status code 0x0030).
    #[arg(long)]
    dc_only: bool,
    /// EtherCAT: be the drive this ESI file (ETG.2000 XML) describes: its identity, its
    /// dictionary, its fixed or configurable PDOs, and distributed clocks only where the file
    /// offers no other mode.
    #[arg(long, value_name = "FILE", requires = "ethercat")]
    esi: Option<PathBuf>,
    /// The device of the ESI file by its product code, where the file describes several.
    #[arg(long, value_name = "CODE", requires = "esi", value_parser = parse_u32)]
    product: Option<u32>,
    /// Seed of the fault injection.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Serve one session, then exit.
    #[arg(long)]
    once: bool,
    /// Write each session's counts (and the cycles of every injected fault) here as JSON.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// SCHED_FIFO priority of the drive's cycle (0: normal scheduling).
    #[arg(long, default_value_t = 81)]
    fifo_priority: i32,
}

fn parse_u32(text: &str) -> Result<u32, String> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u32::from_str_radix(hex, 16),
        None => text.parse(),
    };
    parsed.map_err(|_| format!("`{text}` is not a product code (e.g. 0x403)"))
}

/// The device of `--esi` (by `--product` where the file has several).
fn esi_device(args: &DriveEmuArgs) -> anyhow::Result<Option<hil_ethercat::esi::Device>> {
    let Some(path) = &args.esi else {
        return Ok(None);
    };
    let file = hil_ethercat::esi::EsiFile::read(path).map_err(BadInput::from_display)?;
    let device = match (args.product, file.devices.as_slice()) {
        (Some(product), _) => file.device(product, None).map_err(BadInput::from_display)?,
        (None, [only]) => only,
        (None, devices) => {
            let codes: Vec<String> = devices
                .iter()
                .map(|d| format!("{:#x} ({})", d.id.product, d.name))
                .collect();
            return Err(BadInput(format!(
                "--esi {}: the file describes {} devices ({}); say which with --product",
                path.display(),
                devices.len(),
                codes.join(", ")
            ))
            .into());
        }
    };
    Ok(Some(device.clone()))
}

fn parse_u16(text: &str) -> Result<u16, String> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u16::from_str_radix(hex, 16),
        None => text.parse(),
    };
    parsed.map_err(|_| format!("`{text}` is not a 16-bit code (e.g. 0x2310)"))
}

pub fn drive_emu(args: &DriveEmuArgs) -> anyhow::Result<()> {
    if let Some(interface) = &args.ethercat {
        return ethercat_drive(args, interface);
    }
    let listen = args.listen.as_deref().unwrap_or_default();
    let url = DriveUrl::parse_listen(listen).map_err(|e| BadInput(format!("--listen: {e}")))?;
    let DriveUrl::Udp(addr) = url else {
        return Err(BadInput(format!(
            "--listen {url}: use --ethercat IFACE for an EtherCAT drive"
        ))
        .into());
    };
    let rig = rig_of(args)?;
    let faults = FaultPlan {
        drop: args.drop,
        duplicate: args.duplicate,
        reorder: args.reorder,
        delay_us: args.delay_us,
        jitter_us: args.jitter_us,
        stall_at: args.stall_at,
        stall_cycles: args.stall_cycles,
        seed: args.seed,
    };
    faults.validate().map_err(BadInput)?;
    rig.validate().map_err(BadInput::from_display)?;
    let stop = StopFlag::install().context("installing signal handlers")?;
    let mut link = UdpServer::bind(addr).with_context(|| format!("cannot listen on {url}"))?;
    let local = link.local_addr()?;
    let grant = (args.fifo_priority > 0).then(|| request_realtime(args.fifo_priority));
    eprintln!(
        "hil drive-emu: rig `{}` listening on udp://{local}{}",
        rig.name(),
        grant.map(|g| format!(" ({})", g.note)).unwrap_or_default()
    );
    let mut sessions: Vec<SessionReport> = Vec::new();
    let options = EmulatorOptions {
        rig,
        faults,
        once: args.once,
    };
    let result = serve(&mut link, &options, &stop, |s| {
        eprintln!(
            "hil drive-emu: session {:08x} from {} ({}): {} cycles, {} commands, {} missed, \
             {} late, {} repeated, {} watchdog faults, {} fault resets; injected {} dropped, \
             {} duplicated, {} reordered, {} delayed, {} stalled cycles; ended by {}",
            s.session,
            s.master,
            if s.lockstep { "lockstep" } else { "real-time" },
            s.cycles,
            s.commands,
            s.missed,
            s.late,
            s.repeated,
            s.watchdog_faults,
            s.changes.fault_resets,
            s.injected.dropped.len(),
            s.injected.duplicated.len(),
            s.injected.reordered.len(),
            s.injected.delayed,
            s.injected.stalled_cycles,
            s.ended_by
        );
        sessions.push(s.clone());
        if let Some(path) = &args.report {
            // Rewritten after every session, so that a killed emulator leaves its last state.
            if let Err(e) = write_report(path, &sessions) {
                eprintln!("hil drive-emu: cannot write {}: {e}", path.display());
            }
        }
    });
    result.with_context(|| format!("drive link on udp://{local}"))
}

/// The drive as an EtherCAT SubDevice on `interface`.
fn ethercat_drive(args: &DriveEmuArgs, interface: &str) -> anyhow::Result<()> {
    let rig = rig_of(args)?;
    rig.validate().map_err(BadInput::from_display)?;
    let carriers = carriers_of(args, &rig)?;
    for (flag, p) in [("--drop", args.drop), ("--wkc-error", args.wkc_error)] {
        if !(0.0..=1.0).contains(&p) {
            return Err(BadInput(format!("{flag} {p}: a probability is between 0 and 1")).into());
        }
    }
    let faults = EthercatFaults {
        drop: args.drop,
        wkc_error: args.wkc_error,
        stall_at: args.stall_at,
        stall_frames: args.stall_cycles,
        fault_at: args.fault_at,
        fault_code: args.fault_code,
        lose_bring_up_frame: args.lose_bring_up_frame,
        leave_op_at: args.leave_op_at,
        dc_only: args.dc_only,
        seed: args.seed,
    };
    let esi = esi_device(args)?;
    let stop = StopFlag::install().context("installing signal handlers")?;
    let socket =
        RawSocket::open(interface).map_err(|e| BadInput(format!("--ethercat {interface}: {e}")))?;
    let grant = (args.fifo_priority > 0).then(|| request_realtime(args.fifo_priority));
    eprintln!(
        "hil drive-emu: rig `{}` as an EtherCAT servo on ethercat://{interface}{}",
        rig.name(),
        grant.map(|g| format!(" ({})", g.note)).unwrap_or_default()
    );
    let report_path = args.report.clone();
    let mut last = None;
    let result = hil_drive_emu::ethercat::serve(
        &socket,
        DriveSpec {
            rig,
            objects: carriers,
            esi,
        },
        &faults,
        args.once,
        &stop,
        |r| {
            if let Some(path) = &report_path
                && let Err(e) = write_ethercat_report(path, r)
            {
                eprintln!("hil drive-emu: cannot write {}: {e}", path.display());
            }
            last = Some(r.clone());
        },
    );
    if let Some(r) = last {
        eprintln!(
            "hil drive-emu: ethercat://{interface}: {} frames ({} malformed), {} mailbox requests, \
             {} cycles ({} images before the drive was enabled), reached OP: {}; injected {} dropped, {} stalled frames, {} \
             faults ({} resets), {} watchdog faults; ended by {}",
            r.frames,
            r.malformed,
            r.mailbox_requests,
            r.cycles,
            r.images_before_start,
            r.reached_op,
            r.dropped.len(),
            r.stalled_frames,
            r.faults.len(),
            r.changes.fault_resets,
            r.watchdog_faults,
            r.ended_by
        );
    }
    result.with_context(|| format!("EtherCAT drive on {interface}"))
}

fn write_ethercat_report(path: &std::path::Path, report: &EthercatReport) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(&serde_json::json!({ "ethercat": report }))
        .map_err(std::io::Error::other)?;
    let tmp = path.with_extension("json.part");
    std::fs::write(&tmp, json)?;
    std::fs::rename(tmp, path)
}

/// The objects the configuration's `[drive]` names for the rig's signals and set points, as
/// the bridge of the same file maps them.
fn carriers_of(args: &DriveEmuArgs, rig: &RigConfig) -> anyhow::Result<DriveObjects> {
    let loop_args = LoopArgs {
        config: args.config.clone(),
        ..Default::default()
    };
    let file = loop_args.load().map_err(BadInput::from_display)?;
    let drive: DriveConfig = if file.drive.is_empty() {
        DriveConfig::default()
    } else {
        toml::Value::Table(file.drive.clone())
            .try_into()
            .map_err(|e: toml::de::Error| BadInput(format!("[drive] {}", e.message().trim())))?
    };
    let signals = rig.signals();
    let names = |s: &[hil_rig::Signal]| s.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
    let sensors = servo::carriers(rig, &drive.sensor, &names(&signals.sensor), "sensor signal")
        .map_err(BadInput)?;
    // The file's [[drive.inputs]] may give the rig's inputs and the set points of CSP and CSV
    // (which the drive offers where it has loops for the rig's axis).
    let mut inputs = names(&signals.inputs);
    inputs.extend([TARGET_POSITION_SIGNAL, TARGET_VELOCITY_SIGNAL].map(String::from));
    let mut all = servo::carriers(rig, &drive.inputs, &inputs, "input").map_err(BadInput)?;
    let target_velocity = all.pop();
    let target_position = all.pop();
    Ok(DriveObjects {
        sensors,
        inputs: all,
        target_position,
        target_velocity,
    })
}

fn rig_of(args: &DriveEmuArgs) -> anyhow::Result<RigConfig> {
    let loop_args = LoopArgs {
        config: args.config.clone(),
        rig: args.rig.clone(),
        ..Default::default()
    };
    let file = loop_args.load().map_err(BadInput::from_display)?;
    Ok(read_section(&file.rig, "rig", DEFAULT_RIG).map_err(BadInput::from_display)?)
}

fn write_report(path: &std::path::Path, sessions: &[SessionReport]) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(&serde_json::json!({ "sessions": sessions }))
        .map_err(std::io::Error::other)?;
    let tmp = path.with_extension("json.part");
    std::fs::write(&tmp, json)?;
    std::fs::rename(tmp, path)
}
