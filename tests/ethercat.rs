//! A drive on EtherCAT: `hil up --plant bridge --drive ethercat://IFACE` (ethercrab's
//! MainDevice) against `hil drive-emu --ethercat` (an emulated CiA 402 servo SubDevice) on a
//! veth pair into a network namespace. The controller, reference generator and logger are the
//! processes of every other loop. Needs root (raw sockets, namespaces), as CI runs.

use std::path::Path;
use std::time::Duration;

use hil_tests::*;

/// Real-time loops share two cores: one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The bus of a test, or `None` (said on stderr) where it cannot exist: not root.
fn bus(slot: u8) -> Option<EthercatBus> {
    let bus = EthercatBus::new(slot);
    if bus.is_none() {
        eprintln!("skipped: an EtherCAT bus on a veth pair needs root");
    }
    bus
}

/// What the emulated drive reported when it ended (`--once`).
fn drive_report(mut emu: Emulator, report: &Path) -> serde_json::Value {
    assert!(
        emu.wait_for_exit(Duration::from_secs(20)),
        "the emulated drive did not end"
    );
    let text = std::fs::read(report).expect("drive report");
    let v: serde_json::Value = serde_json::from_slice(&text).expect("report is JSON");
    v["ethercat"].clone()
}

/// `hil up` of a real-time loop through the bridge to the drive at `url`; its summary.
fn realtime_loop(url: &str, name: &str, out: &Path, length: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "up", "--plant", "bridge", "--drive", url, "--mode", "realtime",
    ];
    args.extend(length);
    args.extend(["--loop", name, "--quiet", "--out", out.to_str().unwrap()]);
    hil_ok(&args);
    summary(out)
}

fn payloads(dir: &Path, stream: &str) -> Vec<Vec<u8>> {
    recording(&dir.join("run.mcap"))
        .channel(stream)
        .unwrap_or_else(|| panic!("no {stream} channel"))
        .payloads
        .clone()
}

/// The same lockstep loop (`common`: its file and flags) through the bridge to the emulated
/// drive `emu`, then with the simulated plant: the drive's report.
fn through_the_drive_and_simulated(
    emu: Emulator,
    report: &Path,
    common: &[&str],
    bridge_dir: &Path,
    sim_dir: &Path,
) -> serde_json::Value {
    let mut args = vec!["up", "--plant", "bridge", "--quiet"];
    args.extend(common);
    args.extend(["--out", bridge_dir.to_str().unwrap()]);
    hil_ok(&args);
    let drive = drive_report(emu, report);
    let mut args = vec!["up", "--plant", "sim", "--quiet"];
    args.extend(common);
    args.extend(["--out", sim_dir.to_str().unwrap()]);
    hil_ok(&args);
    drive
}

/// The two recordings' sensor, command and reference streams are the same bytes, `ticks`
/// samples each.
fn assert_same_streams(bridge_dir: &Path, sim_dir: &Path, ticks: usize, what: &str) {
    for stream in ["sensor", "command", "reference"] {
        let (a, b) = (payloads(bridge_dir, stream), payloads(sim_dir, stream));
        assert_eq!(a.len(), ticks, "{what}: {stream}");
        assert!(
            a == b,
            "{what}: {stream} differs between the drive and the model"
        );
    }
}

/// Lockstep through the emulated drive on standard objects only is the simulated plant of
/// the same loop file: `--plant sim` of a file whose `[drive]` is on a bus sees the position
/// in the drive's counts (0x6064) and the command in the target torque's steps (0x6071), as
/// the bus carries them. One frame per tick; a frame the drive lost is sent again.
#[test]
fn lockstep_over_ethercat_is_bit_identical_to_the_simulated_plant_and_counts_lost_frames() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(1) else { return };
    let dir = scratch("ethercat-lockstep");
    let name = loop_name("ecat-lockstep");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--drop", "0.01", "--seed", "5"], &report);
    let (bridge_dir, sim_dir) = (dir.join("bridge"), dir.join("sim"));
    let url = bus.url();
    let config = dir.join("bench.toml");
    std::fs::write(&config, format!("[drive]\nurl = \"{url}\"\n")).unwrap();
    let config = config.to_str().unwrap();
    let common = [
        "--config",
        config,
        "--scenario",
        "p2p",
        "--ticks",
        "4000",
        "--loop",
        &name,
    ];
    let drive = through_the_drive_and_simulated(emu, &report, &common, &bridge_dir, &sim_dir);

    assert_same_streams(&bridge_dir, &sim_dir, 4000, "lockstep over EtherCAT");
    let s = summary(&bridge_dir);
    let link = &s["link"];
    println!("lockstep over EtherCAT: {link}\ndrive: {drive}");
    assert_eq!(drive["reached_op"], true);
    // One drive cycle per tick, and the closing image that switches the drive off.
    assert_eq!(drive["cycles"], 4000 + 1, "{drive}");
    let exchanges = link["exchanges"].as_u64().unwrap();
    let retransmitted = link["retransmissions"].as_u64().unwrap();
    assert!(
        (4000..4000 + 20).contains(&(exchanges - retransmitted)),
        "one frame per tick, a few to enable the drive and close: {link}"
    );
    assert_eq!(s["lost"], 0);
    let dropped = drive["dropped"].as_array().expect("dropped list").len() as u64;
    assert!(dropped > 20, "about 80 frames are dropped: {dropped}");
    // Every exchange without a reply in time is repeated; of those, the ones never answered
    // are exactly the frames the drive lost (a reply later than the timeout, on a busy
    // machine, is counted apart).
    let timeouts = link["timeouts"].as_u64().unwrap();
    assert_eq!(link["retransmissions"].as_u64(), Some(timeouts));
    assert_eq!(
        link["lost"].as_u64(),
        Some(dropped),
        "every lost frame counted"
    );
    let (late, unsent) = (
        link["late_replies"].as_u64().unwrap(),
        link["unsent"].as_u64().unwrap(),
    );
    // Late replies are counted over the whole bus: a slow one on the way to OP (which starts
    // the bring-up again) is late but no exchange's timeout.
    let accounted = dropped + late + unsent;
    let retries = link["bring_up_retries"].as_u64().unwrap();
    assert!(
        (timeouts..=timeouts + retries).contains(&accounted),
        "{link}"
    );
    assert_eq!(link["wkc_errors"], 0);
    assert_eq!(drive["malformed"], 0);
}

/// A frame of the way to OP goes unanswered — what a machine too busy to answer within the
/// cycle's PDU timeout (5 ms at 1 kHz) looks like to the MainDevice. The bridge takes the bus
/// from the start again, says so in its counts, and the loop runs whole.
/// Cyclic synchronous velocity and position (CiA 402 CSV, CSP): the drive closes its own
/// loops on its encoder and the loop's controller sends set points (target velocity 0x60FF,
/// target position 0x607A). Lockstep through the emulated drive in each mode is the simulated
/// plant of the same file behind the same drive loops, sample for sample, and the axis
/// follows the reference.
#[test]
fn lockstep_in_csv_and_csp_is_bit_identical_to_the_simulated_drive_in_the_same_mode() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(16) else { return };
    for (mode, code, controller, set_point) in [
        ("csv", 9, "velocity_setpoint", "target_velocity"),
        ("csp", 8, "position_setpoint", "target_position"),
    ] {
        let dir = scratch(&format!("ethercat-{mode}"));
        let name = loop_name(&format!("ecat-{mode}"));
        let report = dir.join("emu.json");
        let emu = bus.emulator(&[], &report);
        let (bridge_dir, sim_dir) = (dir.join("bridge"), dir.join("sim"));
        let config = dir.join("bench.toml");
        std::fs::write(
            &config,
            format!("[drive]\nurl = \"{}\"\nmode = \"{mode}\"\n", bus.url()),
        )
        .unwrap();
        let config = config.to_str().unwrap();
        let common = [
            "--config",
            config,
            "--scenario",
            "p2p",
            "--ticks",
            "3000",
            "--loop",
            &name,
        ];
        let drive = through_the_drive_and_simulated(emu, &report, &common, &bridge_dir, &sim_dir);

        assert_eq!(drive["mode_of_operation"], code, "{mode}: {drive}");
        assert_same_streams(&bridge_dir, &sim_dir, 3000, mode);
        let s = summary(&bridge_dir);
        assert_eq!(s["controller"], controller, "{mode}");
        let rec = recording(&bridge_dir.join("run.mcap"));
        let command = rec.channel("command").unwrap();
        assert_eq!(
            command.fields[1], set_point,
            "{mode}: the command's first signal"
        );
        // The drive's loops move the axis where the reference goes: the p2p moves are 0.1 m.
        let rms = s["tracking"]["rms_error"].as_f64().unwrap();
        let moved = rec.channel("sensor").unwrap().column("position_m").unwrap();
        let travel = moved.iter().cloned().fold(f64::MIN, f64::max)
            - moved.iter().cloned().fold(f64::MAX, f64::min);
        println!("{mode}: tracking rms {rms:.3e} m over {travel:.3} m of travel");
        assert!(travel > 0.05, "{mode}: the axis moved {travel} m");
        assert!(rms < 0.05 * travel, "{mode}: tracking rms {rms} m");
    }
}

/// A drive described by its own ESI file, as vendors describe theirs (`tests/data/esi/
/// hil-servo.xml`, this project's): fixed PDOs only (0x1701–0x1703 out, 0x1B01–0x1B02 in,
/// each excluding the others), no SDO information, distributed clocks its only mode. The
/// emulated drive is that drive (`--esi`). Without the file the bridge's mapping is refused
/// by the drive, in one line naming the PDO; with it (`hil up --esi`), the bridge assigns the
/// fixed PDOs that carry what the loop needs, padding and extra objects included, and a
/// 1 kHz loop runs on SYNC0. The second drive of the file has configurable PDOs and offers
/// SM-synchronous mode too: lockstep through it, its PDOs written as the file allows, is the
/// simulated plant's.
#[test]
fn a_drive_described_by_its_esi_file_runs_on_the_pdos_the_file_gives_it() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(17) else { return };
    let esi = repo_file("tests/data/esi/hil-servo.xml");
    let esi = esi.to_str().unwrap();
    let dir = scratch("ethercat-esi");
    let report = dir.join("emu.json");
    let config = dir.join("dc.toml");
    std::fs::write(
        &config,
        format!("[drive]\nurl = \"{}\"\nsync = \"dc\"\n", bus.url()),
    )
    .unwrap();
    let config = config.to_str().unwrap();
    let fixed = ["--esi", esi, "--product", "0x403"];

    // Without its file: the drive has no 0x1600 to write the loop's mapping into.
    let emu = bus.emulator(&fixed, &report);
    let refused = hil(&["drive", "check", &bus.interface, "--config", config]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("drive 0xf1e:0x403 (`hil servo (fixed PDOs)`) refuses to clear PDO 0x1600"),
        "{err}"
    );
    // With it: CST needs the controlword and the target torque out (0x1702, which also maps
    // the mode of operation and a byte of padding), the statusword, error code and position
    // in (0x1B01, the smaller of the two inputs that carry them).
    let checked = hil_ok(&[
        "drive",
        "check",
        &bus.interface,
        "--config",
        config,
        "--esi",
        esi,
        "--json",
    ]);
    let checked: serde_json::Value = serde_json::from_slice(&checked.stdout).expect("JSON");
    let objects = |side: &str| -> Vec<u64> {
        checked[side]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["index"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(objects("rx"), [0x6040, 0x6071, 0x6060, 0], "{checked}");
    assert_eq!(
        objects("tx"),
        [0x603F, 0x6041, 0x6064, 0x6077, 0x6061, 0],
        "{checked}"
    );
    drop(emu);

    let emu = bus.emulator(&fixed, &report);
    let out = dir.join("run");
    let name = loop_name("ecat-esi");
    hil_ok(&[
        "up",
        "--plant",
        "bridge",
        "--config",
        config,
        "--esi",
        esi,
        "--mode",
        "realtime",
        "--scenario",
        "emps-train",
        "--duration",
        "2",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let drive = drive_report(emu, &report);
    let s = summary(&out);
    println!("fixed PDOs on SYNC0: {}\ndrive: {drive}", s["link"]);
    assert_eq!(drive["reached_op"], true);
    assert_eq!(s["ticks"], 2000);
    assert_eq!(s["lost"], 0);
    assert_eq!(s["link"]["lost"], 0, "no frame lost on an undisturbed link");
    let moved = recording(&out.join("run.mcap"));
    let position = moved
        .channel("sensor")
        .unwrap()
        .column("position_m")
        .unwrap();
    let travel = position.iter().cloned().fold(f64::MIN, f64::max)
        - position.iter().cloned().fold(f64::MAX, f64::min);
    assert!(travel > 0.01, "the axis moved {travel} m");

    // The configurable drive, in lockstep: the file's 0x1600/0x1A00 written for the loop.
    let lockstep = dir.join("lockstep.toml");
    std::fs::write(
        &lockstep,
        format!("[drive]\nurl = \"{}\"\nesi = \"{esi}\"\n", bus.url()),
    )
    .unwrap();
    let lockstep = lockstep.to_str().unwrap();
    let emu = bus.emulator(&["--esi", esi, "--product", "0x404"], &report);
    let common = [
        "--config",
        lockstep,
        "--scenario",
        "p2p",
        "--ticks",
        "2000",
        "--loop",
        &name,
    ];
    let (bridge_dir, sim_dir) = (dir.join("bridge"), dir.join("sim"));
    let drive = through_the_drive_and_simulated(emu, &report, &common, &bridge_dir, &sim_dir);
    assert_eq!(drive["reached_op"], true);
    assert_same_streams(
        &bridge_dir,
        &sim_dir,
        2000,
        "configurable PDOs from the ESI",
    );
}

/// Working-counter errors injected alone (`--wkc-error`): the frame comes back with its AL
/// status and time read, but the drive served none of its process data (counter 0): it took
/// no command and ran no cycle, and the frame's input image is not the drive's. Lockstep sends
/// the frame again and stays the simulated plant's, bit for bit; real time holds the tick,
/// repeating the last sample. Each error is counted exactly.
#[test]
fn working_counter_errors_are_counted_exactly_and_bring_no_wrong_sample() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(18) else { return };
    let dir = scratch("ethercat-wkc");
    let report = dir.join("emu.json");
    let name = loop_name("ecat-wkc");
    let config = dir.join("bench.toml");
    std::fs::write(&config, format!("[drive]\nurl = \"{}\"\n", bus.url())).unwrap();
    let config = config.to_str().unwrap();

    let emu = bus.emulator(&["--wkc-error", "0.02", "--seed", "3"], &report);
    let common = [
        "--config",
        config,
        "--scenario",
        "p2p",
        "--ticks",
        "3000",
        "--loop",
        &name,
    ];
    let (bridge_dir, sim_dir) = (dir.join("bridge"), dir.join("sim"));
    let drive = through_the_drive_and_simulated(emu, &report, &common, &bridge_dir, &sim_dir);
    assert_same_streams(&bridge_dir, &sim_dir, 3000, "working-counter errors");
    let s = summary(&bridge_dir);
    let injected = drive["wkc_errors"].as_array().unwrap().len() as u64;
    println!("lockstep: {injected} injected, link {}", s["link"]);
    assert!(injected > 30, "about 60 of 3000 frames: {injected}");
    assert_eq!(s["link"]["wkc_errors"].as_u64(), Some(injected));
    assert_eq!(s["link"]["lost"], 0);

    let emu = bus.emulator(&["--wkc-error", "0.02", "--seed", "4"], &report);
    let out = dir.join("run");
    let s = realtime_loop(
        &bus.url(),
        &name,
        &out,
        &["--scenario", "emps-train", "--duration", "2"],
    );
    let drive = drive_report(emu, &report);
    let injected = drive["wkc_errors"].as_array().unwrap().len() as u64;
    let link = &s["link"];
    println!("real time: {injected} injected, link {link}");
    assert!(injected > 20, "about 40 of 2000 frames: {injected}");
    assert_eq!(link["wkc_errors"].as_u64(), Some(injected));
    assert_eq!(s["lost"], 0, "every tick is recorded");
    // Every tick after an unserved frame goes on held with the sample before it: a held
    // sample repeats its predecessor, never the frame's own bytes.
    let rec = recording(&out.join("run.mcap"));
    let held = rec
        .channel("timing")
        .unwrap()
        .column("feedback_held")
        .unwrap()
        .to_vec();
    let position = rec
        .channel("sensor")
        .unwrap()
        .column("position_m")
        .unwrap()
        .to_vec();
    let held_ticks: Vec<usize> = (1..held.len()).filter(|&k| held[k] == 1.0).collect();
    assert!(
        held_ticks.len() as u64 >= injected.saturating_sub(5),
        "{} held, {injected} injected",
        held_ticks.len()
    );
    for k in held_ticks {
        assert_eq!(position[k], position[k - 1], "tick {k} held");
    }
}

#[test]
fn a_frame_lost_on_the_way_to_op_starts_the_bring_up_again() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(8) else { return };
    let dir = scratch("ethercat-bring-up");
    let name = loop_name("ecat-bring-up");
    let report = dir.join("emu.json");
    // Frame 12 lies in the scan, frame 40 in the configuration's SDO writes.
    for lost in ["12", "40"] {
        let emu = bus.emulator(&["--lose-bring-up-frame", lost], &report);
        let out = dir.join(format!("run-{lost}"));
        let s = realtime_loop(&bus.url(), &name, &out, &["--ticks", "1500"]);
        let drive = drive_report(emu, &report);
        let link = &s["link"];
        println!("frame {lost} of the bring-up lost: {link}\ndrive: {drive}");
        assert_eq!(
            drive["dropped_bring_up"],
            serde_json::json!([lost.parse::<u64>().unwrap()])
        );
        // One start again for the lost frame, and one more for each reply that came later than
        // the PDU timeout on a busy machine.
        let retries = link["bring_up_retries"].as_u64().unwrap();
        let late = link["late_replies"].as_u64().unwrap();
        assert!((1..=1 + late).contains(&retries), "{link}");
        assert_eq!(link["lost"], 1, "the one frame the drive left unanswered");
        assert_eq!(drive["reached_op"], true);
        assert_eq!(s["ticks"], 1500);
        assert_eq!(s["lost"], 0, "every tick is recorded");
    }
}

#[test]
fn a_kilohertz_real_time_loop_over_ethercat_loses_no_frame() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(2) else { return };
    let dir = scratch("ethercat-realtime");
    let name = loop_name("ecat-rt");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&[], &report);
    let out = dir.join("run");
    let length = ["--scenario", "emps-train", "--duration", "3"];
    let s = realtime_loop(&bus.url(), &name, &out, &length);
    let drive = drive_report(emu, &report);
    let link = &s["link"];
    println!("1 kHz over EtherCAT: {link}\ndrive: {drive}");
    assert_eq!(s["ticks"], 3000);
    assert_eq!(s["lost"], 0, "every tick is recorded");
    assert_eq!(link["lost"], 0, "no frame lost on an undisturbed link");
    // A reply later than the PDU timeout, or a frame this process did not get to send in
    // time (scheduling hiccups of this shared machine), is not a lost frame: its tick goes on
    // held, and it is counted apart.
    let timeouts = link["timeouts"].as_u64().unwrap();
    let (late, unsent) = (
        link["late_replies"].as_u64().unwrap(),
        link["unsent"].as_u64().unwrap(),
    );
    // (Late replies count over the whole bus, bring-up included: see the lockstep test.)
    let retries = link["bring_up_retries"].as_u64().unwrap();
    assert!(
        (timeouts..=timeouts + retries).contains(&(late + unsent)),
        "{link}"
    );
    assert!(link["held"].as_u64().unwrap() <= timeouts, "{link}");
    assert_eq!(link["wkc_errors"], 0);
    // One exchange a tick (and a few to enable the drive and to close), each timed when its
    // reply comes.
    let exchanges = link["exchanges"].as_u64().unwrap();
    assert!((3000..3000 + 50).contains(&exchanges), "{link}");
    assert_eq!(
        link["rtt_ns"]["count"].as_u64(),
        Some(exchanges - timeouts),
        "{link}"
    );
    // Every command the bridge put on the wire ran a drive cycle (a missed deadline holds the
    // last command, which still runs one); only a frame this process never sent in time leaves
    // the drive a cycle behind (seen once in CI: 2 unsent, lag 1).
    let lag = link["drive_cycle_lag"].as_i64().unwrap();
    assert!((0..=(unsent + retries) as i64).contains(&lag), "{link}");
    let timing = recording(&out.join("run.mcap"));
    let rtt = timing.channel("timing").unwrap().column("rtt_us").unwrap();
    assert_eq!(rtt.len(), 3000);
    assert!(
        rtt.iter().all(|&r| r > 0.0),
        "every tick's round trip measured"
    );
}

#[test]
fn a_drive_fault_over_ethercat_stops_the_loop_or_is_recovered() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(3) else { return };
    let url = bus.url();
    for policy in ["stop", "recover"] {
        let dir = scratch(&format!("ethercat-fault-{policy}"));
        let report = dir.join("emu.json");
        let emu = bus.emulator(&["--fault-at", "500", "--fault-code", "0x2310"], &report);
        let out = dir.join("run");
        let name = loop_name(&format!("ecat-fault-{policy}"));
        let result = hil(&[
            "up",
            "--plant",
            "bridge",
            "--drive",
            &url,
            "--on-fault",
            policy,
            "--scenario",
            "p2p",
            "--ticks",
            "1500",
            "--loop",
            &name,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&result.stderr);
        let drive = drive_report(emu, &report);
        println!("{policy}: {err}\ndrive: {drive}");
        assert!(err.contains("drive fault 0x2310"), "{err}");
        let rec = recording(&out.join("run.mcap"));
        assert!(rec.has_summary, "the recording is finalised");
        let ticks = rec.channel("sensor").unwrap().ticks.len();
        if policy == "stop" {
            assert_eq!(result.status.code(), Some(1), "{err}");
            let line = err.lines().last().unwrap_or_default();
            assert!(line.contains("hil-drive-bridge (pid"), "{line}");
            assert!(
                err.contains("left operation enabled at tick 501: fault, error code 0x2310"),
                "{err}"
            );
            assert_eq!(ticks, 502, "the tick that saw the fault is recorded");
        } else {
            assert!(result.status.success(), "{err}");
            assert_eq!(drive["fault_resets"], 1, "{drive}");
            let s = summary(&out);
            assert_eq!(s["link"]["recoveries"], 1, "{}", s["link"]);
            assert_eq!(s["link"]["faults"][0]["error_code"], 0x2310);
            assert_eq!(ticks, 1500);
        }
    }
}

#[test]
fn a_silent_ethercat_drive_ends_the_loop_with_one_line() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(4) else { return };
    let dir = scratch("ethercat-silent");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--stall-at", "300", "--stall-cycles", "1000000"], &report);
    let out = dir.join("run");
    let url = bus.url();
    let name = loop_name("ecat-silent");
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--mode",
        "realtime",
        "--scenario",
        "p2p",
        "--duration",
        "5",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    drop(emu);
    let _ = drive_report;
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "no feedback from the drive at {url} for 100 cycles"
        )),
        "{err}"
    );
    let line = err.lines().last().unwrap_or_default();
    assert!(line.contains("hil-drive-bridge (pid"), "{line}");
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the logger finalised the recording");
    let ticks = rec.channel("sensor").unwrap().ticks.len();
    // The drive stalls at its own cycle 300, which is a tick later for every frame this
    // process did not get out in time (the timing stream says by how much).
    let cycles = rec
        .channel("timing")
        .unwrap()
        .column("drive_cycle")
        .unwrap();
    let lag = cycles
        .iter()
        .enumerate()
        .rev()
        .find(|(_, c)| **c >= 0.0)
        .map_or(0, |(k, c)| (k as f64 + 1.0 - c).max(0.0) as usize);
    assert!(
        (300..=402 + lag).contains(&ticks),
        "{ticks} ticks recorded, lag {lag}"
    );
}

#[test]
fn a_bus_without_a_drive_is_refused_with_one_line() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(5) else { return };
    let dir = scratch("ethercat-nodrive");
    let url = bus.url();
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--ticks",
        "100",
        "--loop",
        &loop_name("ecat-none"),
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("{url}: scanning the bus")), "{err}");
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        "ethercat://no-such-if0",
        "--ticks",
        "100",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no network interface `no-such-if0`"), "{err}");
    // The drive's side: a bad interface or address is refused before anything runs.
    for (args, says) in [
        (
            vec!["--ethercat", "no-such-if0"],
            "--ethercat no-such-if0: no network interface `no-such-if0`",
        ),
        (
            vec!["--listen", "ethercat://x0"],
            "an EtherCAT drive takes --ethercat IFACE",
        ),
        (
            vec!["--ethercat", "x0", "--drop", "2"],
            "--drop 2: a probability",
        ),
    ] {
        let mut all = vec!["drive-emu", "--rig", "emps"];
        all.extend(args);
        let result = hil(&all);
        let err = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(says), "{err}");
    }
}

unsafe extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}

/// The bridge is killed mid-loop: the drive, left without commands, faults on its process data
/// watchdog (0x8130, torque off) and drops to SAFE-OP with AL code 0x001B, as a MainDevice
/// coming back reads it.
#[test]
fn a_killed_bridge_leaves_the_ethercat_drive_faulted_by_its_watchdog() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(6) else { return };
    let dir = scratch("ethercat-killed");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&[], &report);
    let out = dir.join("run");
    let url = bus.url();
    let name = loop_name("ecat-killed");
    let child = std::process::Command::new(bin("hil"))
        .args([
            "up", "--plant", "bridge", "--drive", &url, "--mode", "realtime",
        ])
        .args([
            "--scenario",
            "p2p",
            "--duration",
            "30",
            "--loop",
            &name,
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start hil up");
    // Killed once it cycles: the bus is up, the drive enabled and its watchdog armed.
    let marker = out.display().to_string();
    wait_for_tick(&name, 500);
    let pid = find_process("hil-drive-bridge", &marker);
    let Some(pid) = pid.filter(|_| find_process("hil-drive-bridge", &marker).is_some()) else {
        let result = child.wait_with_output().unwrap();
        panic!(
            "the bridge did not run: {}",
            String::from_utf8_lossy(&result.stderr)
        );
    };
    // SAFETY: kill(2) of a process this test started (through hil up).
    unsafe { kill(pid, 9) };
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{err}");
    let drive = drive_report(emu, &report);
    println!("killed bridge: {drive}");
    assert_eq!(drive["watchdog_faults"], 1, "{drive}");
    assert_eq!(drive["last_al_code"], 0x001B, "{drive}");
    assert_eq!(drive["ended_by"], "the MainDevice fell silent");
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the recording is finalised");
}

/// A rig file maps the position to the standard position actual value (0x6064, INTEGER32 in
/// steps of 0.1 µm) and the voltage command to the target torque (0x6071, INTEGER16 in mV):
/// the bridge maps those objects, both ends scale them to SI units, and the recording holds
/// the position in whole counts; the loop tracks as the model does, and is the loop of the
/// model seen through the same objects bit for bit.
#[test]
fn a_rig_file_maps_signals_to_standard_objects_with_their_scales() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(7) else { return };
    let dir = scratch("ethercat-mapped");
    let url = bus.url();
    let config = dir.join("loop.toml");
    std::fs::write(
        &config,
        format!(
            "[drive]\nurl = \"{url}\"\n\n[[drive.sensor]]\nsignal = \"position_m\"\n\
             object = \"0x6064:00\"\ntype = \"i32\"\nscale = 1e-7\n\n[[drive.inputs]]\n\
             signal = \"vir_v\"\nobject = \"0x6071:00\"\ntype = \"i16\"\nscale = 0.001\n"
        ),
    )
    .unwrap();
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--config", config.to_str().unwrap()], &report);
    let (bridge_dir, sim_dir) = (dir.join("bridge"), dir.join("sim"));
    let name = loop_name("ecat-mapped");
    let common = [
        "--scenario",
        "p2p",
        "--ticks",
        "3000",
        "--loop",
        &name,
        "--quiet",
    ];
    let mut args = vec![
        "up",
        "--plant",
        "bridge",
        "--config",
        config.to_str().unwrap(),
    ];
    args.extend(common);
    args.extend(["--out", bridge_dir.to_str().unwrap()]);
    hil_ok(&args);
    let drive = drive_report(emu, &report);
    assert_eq!(
        drive["cycles"],
        3000 + 1,
        "a cycle per tick, and the closing one: {drive}"
    );
    let mut args = vec!["up", "--plant", "sim"];
    args.extend(common);
    args.extend(["--out", sim_dir.to_str().unwrap()]);
    hil_ok(&args);
    let rec = recording(&bridge_dir.join("run.mcap"));
    let positions = rec.channel("sensor").unwrap().column("position_m").unwrap();
    assert_eq!(positions.len(), 3000);
    let counts: Vec<f64> = positions.iter().map(|p| p / 1e-7).collect();
    assert!(
        counts.iter().all(|c| (c - c.round()).abs() < 1e-6),
        "positions are whole counts of 0.1 µm"
    );
    assert!(counts.iter().any(|c| c.abs() > 1000.0), "the axis moved");
    let rms = |dir: &Path| summary(dir)["tracking"]["rms_error"].as_f64().unwrap();
    let ratio = rms(&bridge_dir) / rms(&sim_dir);
    println!("mapped objects: tracking rms ratio to the model {ratio:.4}");
    assert!((ratio - 1.0).abs() < 0.05, "tracking ratio {ratio}");
    // The model of the same file sees the same objects, and is the drive's loop bit for bit.
    let through = dir.join("sim-through-drive");
    let mut args = vec!["up", "--plant", "sim", "--config", config.to_str().unwrap()];
    args.extend(common);
    args.extend(["--out", through.to_str().unwrap()]);
    hil_ok(&args);
    for stream in ["sensor", "command"] {
        assert!(
            payloads(&bridge_dir, stream) == payloads(&through, stream),
            "{stream} differs between the drive and the model through its objects"
        );
    }
    // A map that names no signal of the rig is refused before anything starts.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        format!(
            "[drive]\nurl = \"{url}\"\n[[drive.sensor]]\nsignal = \"speed\"\nobject = \"0x606C:00\"\ntype = \"i32\"\n"
        ),
    )
    .unwrap();
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--config",
        bad.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{err}");
    assert!(
        err.contains("[drive] sensor signal `speed`: the rig has no such"),
        "{err}"
    );
}

#[test]
fn hil_stop_quick_stops_the_ethercat_drive_and_the_recording_says_where() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(6) else { return };
    let dir = scratch("ethercat-quick-stop");
    let name = loop_name("ecat-qs");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&[], &report);
    let out = dir.join("run");
    let url = bus.url();
    let up = std::process::Command::new(bin("hil"))
        .args([
            "up", "--plant", "bridge", "--drive", &url, "--mode", "realtime",
        ])
        .args([
            "--scenario",
            "emps-train",
            "--duration",
            "20",
            "--loop",
            &name,
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .spawn()
        .unwrap();
    wait_for_tick(&name, 1000);
    let stopped = hil_ok(&["stop", "--loop", &name]);
    assert!(String::from_utf8_lossy(&stopped.stdout).contains("stopped"));
    let result = up.wait_with_output().unwrap();
    assert!(
        result.status.success(),
        "hil up after a quick stop: {:?}",
        result.status
    );
    let drive = drive_report(emu, &report);
    let s = summary(&out);
    println!("quick stop over EtherCAT: {}\ndrive: {drive}", s["link"]);
    let ticks = s["ticks"].as_u64().unwrap();
    assert!((1000..20_000).contains(&ticks), "{ticks}");
    assert_eq!(s["lost"], 0, "every tick before the stop is recorded");
    // The drive went through quick stop active to switch on disabled, once, at the stop (each
    // exchange's feedback is from after its controlword).
    assert_eq!(
        s["link"]["quick_stop"],
        serde_json::json!(["quick stop active", "switch on disabled"]),
        "{}",
        s["link"]
    );
    let began = drive["quick_stops"].as_array().unwrap();
    assert_eq!(began.len(), 1, "{drive}");
    // In the drive's cycles, which trail the ticks by the frames not sent in time.
    let lag = s["link"]["drive_cycle_lag"].as_u64().unwrap();
    assert!(
        began[0].as_u64().unwrap() >= ticks - lag,
        "after the last tick: {drive}"
    );
    assert_eq!(drive["quick_stops_completed"], 1);
    let rec = recording(&out.join("run.mcap"));
    assert_eq!(
        rec.metadata["hil.end"]["ended"],
        format!("quick stop at tick {ticks}: the drive was sent the CiA 402 quick stop")
    );
    assert_eq!(rec.channel("command").unwrap().ticks.len() as u64, ticks);
}

/// An independent MainDevice — SOEM, through the `pysoem` package of the tests' venv — finds
/// the emulated drive, reads its identity and standard objects by SDO, gets an SDO abort
/// (0x06020000, object does not exist) for an object it does not have, maps its process data
/// and brings it to OP, where it stays while SOEM exchanges process data every millisecond.
#[test]
fn soem_brings_the_emulated_drive_to_op_and_gets_aborts_for_missing_objects() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(9) else { return };
    let dir = scratch("ethercat-soem");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&[], &report);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python/soem_bring_up.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&bus.interface)
        .output()
        .expect("python3 with pysoem is needed (see tests/requirements.txt)");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "SOEM: {err}");
    let seen: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON from SOEM");
    println!("{seen}");
    assert_eq!(seen["subdevices"], 1);
    assert_eq!(seen["name"], "hil emulated servo (emps)");
    // The identity by SDO is the one in the SII, which SOEM read first.
    assert_eq!(seen["identity"][0], seen["sii_identity"][0]);
    assert_eq!(seen["identity"][1], seen["sii_identity"][1]);
    assert_eq!(seen["identity"][2], seen["sii_identity"][2]);
    assert_eq!(seen["device_type"], 0x0002_0192, "CiA 402, servo drive");
    assert_ne!(seen["supported_modes"], 0);
    assert_eq!(seen["error_register"], 0);
    assert_eq!(seen["missing_object"]["abort_code"], 0x0602_0000u32);
    assert_eq!(seen["missing_object"]["index"], 0x2FFF);
    // SOEM reads the dictionary by SDO Information: every object, its name and its entries'
    // types and access.
    let dictionary = &seen["dictionary"];
    assert_eq!(dictionary["0x6041"]["name"], "statusword", "{dictionary}");
    assert_eq!(dictionary["0x6041"]["object_code"], 7, "VAR");
    let position = &dictionary["0x6064"];
    assert_eq!(position["data_type"], 4, "INTEGER32: {position}");
    assert_eq!(position["bits"], 32);
    assert_eq!(
        position["access"].as_u64().unwrap() & 0x80,
        0x80,
        "TxPDO-mappable"
    );
    let identity = &dictionary["0x1018"];
    assert_eq!(identity["object_code"], 9, "RECORD");
    assert_eq!(identity["name"], "identity");
    assert_eq!(identity["entries"].as_array().map(Vec::len), Some(5));
    let objects = dictionary.as_object().unwrap().len();
    assert!(objects > 20, "{objects} objects");
    // Controlword and target torque out; statusword, error code and position actual in.
    assert_eq!(seen["io_bytes"], 4 + 8, "the default mapping");
    assert_eq!(seen["safe_op"], true);
    assert_eq!(seen["op"], true, "{seen}");
    assert_eq!(seen["still_op"], true, "{seen}");
    assert_eq!(seen["init"], true);
    // Before OP the drive takes no outputs (its SM2 is off in SAFE-OP, as SOES has it): the
    // inputs only, 1. In OP every exchange was seen whole (outputs twice, inputs once: 3).
    let before: Vec<u64> = seen["working_counters_before_op"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    assert!(before.contains(&1), "{seen}");
    assert_eq!(
        seen["working_counters"],
        serde_json::json!([seen["expected_wkc"]])
    );
    assert!(seen["cycles"].as_u64() > Some(500), "{seen}");
    // CiA 402 through the standard process image alone: ready to switch on, switched on,
    // operation enabled; 3 V of target torque (0x6071 in mV) for 0.3 s moves the axis, as
    // position actual (0x6064, encoder counts) says.
    let walk = &seen["cia402"];
    let states: Vec<u64> = walk["statuswords"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_u64())
        .map(|w| w & 0x6F)
        .collect();
    assert_eq!(states, [0x21, 0x23, 0x27], "{seen}");
    let counts = &walk["position_counts"];
    let moved = counts[1].as_i64().unwrap() - counts[0].as_i64().unwrap();
    assert!(
        moved.abs() > 100,
        "the axis moved under SOEM's torque: {seen}"
    );
    let drive = drive_report(emu, &report);
    assert_eq!(drive["reached_op"], true, "{drive}");
}

/// `hil drive scan` lists the drive on a bus with what a MainDevice needs to know of it, and
/// `hil drive check` says whether a rig runs on it and with which mapping, or names what the
/// drive lacks — before any loop starts.
#[test]
fn hil_drive_scan_and_check_say_what_is_on_the_bus() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(10) else { return };
    let dir = scratch("ethercat-scan");
    let emu = bus.emulator(&[], &dir.join("emu.json"));
    let scanned = hil_ok(&["drive", "scan", &bus.interface]);
    let text = String::from_utf8_lossy(&scanned.stdout);
    println!("{text}");
    assert!(
        text.contains("`hil emulated servo (emps)` vendor 0x00000f1e"),
        "{text}"
    );
    assert!(text.contains("mailbox CoE"), "{text}");
    assert!(
        text.contains("modes (0x6502 = 0x00000380): csp csv cst"),
        "{text}"
    );
    assert!(
        text.contains(
            "RxPDO 0x1600: 0x6040:00 controlword (16 bits), 0x6071:00 target torque (16 bits)"
        ),
        "{text}"
    );
    assert!(text.contains("TxPDO 0x1a00: 0x6041:00 statusword (16 bits), 0x603f:00 error code (16 bits), 0x6064:00 position actual value (32 bits)"), "{text}");
    let json = hil_ok(&["drive", "scan", &bus.interface, "--json"]);
    let found: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
    assert_eq!(found.as_array().map(Vec::len), Some(1), "{found}");
    assert_eq!(found[0]["product"], 0x0402);
    assert_eq!(found[0]["modes"], serde_json::json!(["csp", "csv", "cst"]));

    let checked = hil_ok(&["drive", "check", &bus.interface, "--rig", "emps"]);
    let text = String::from_utf8_lossy(&checked.stdout);
    println!("{text}");
    assert!(
        text.contains("rig `emps` runs on it in cyclic synchronous torque at 1000 Hz"),
        "{text}"
    );
    assert!(text.contains("TxPDO 0x1a00: 0x6041:00 statusword (16 bits), 0x603f:00 error code (16 bits), 0x6064:00 position actual value (32 bits)"), "{text}");
    // A signal in an object the drive does not have: the drive, the object and the signal.
    let config = dir.join("following.toml");
    std::fs::write(
        &config,
        "[[drive.sensor]]\nsignal = \"position_m\"\nobject = \"0x60F4:00\"\ntype = \"i32\"\nscale = 1e-7\n",
    )
    .unwrap();
    let refused = hil(&[
        "drive",
        "check",
        &bus.interface,
        "--config",
        config.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("drive 0xf1e:0x402 (`hil emulated servo (emps)`) has no object 0x60f4:00 (a drive profile object) for sensor signal `position_m`; rig `emps` needs it"),
        "{err}"
    );
    drop(emu);
}

/// A drive that leaves OP mid-run (the emulated drive loses its sync at cycle 400: SAFE-OP,
/// AL status code 0x001A) takes no more outputs: the working counter says so in the same
/// frame as its AL status, and the loop ends at once with one line naming the state and
/// code, the recording finalised with every tick before.
#[test]
fn a_drive_that_leaves_op_ends_the_loop_with_one_line() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(11) else { return };
    let dir = scratch("ethercat-left-op");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--leave-op-at", "400"], &report);
    let out = dir.join("run");
    let url = bus.url();
    let name = loop_name("ecat-left-op");
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--scenario",
        "p2p",
        "--ticks",
        "1500",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    drop(emu);
    assert_eq!(result.status.code(), Some(1), "{err}");
    let line = err.lines().last().unwrap_or_default();
    assert!(line.contains("hil-drive-bridge (pid"), "{line}");
    assert!(
        err.contains(&format!(
            "the drive at {url} left OP before tick 401: it is in SAFE-OP, AL status code 0x001a (synchronisation error)"
        )),
        "{err}"
    );
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the recording is finalised");
    assert_eq!(rec.channel("sensor").unwrap().ticks.len(), 401);
    let wkc = rec
        .channel("timing")
        .unwrap()
        .column("wkc_errors_total")
        .unwrap();
    assert_eq!(wkc.len(), 401);
    assert_eq!(wkc[400], 1.0, "the one frame that found it out of OP");
    assert_eq!(wkc[399], 0.0);
}

/// The cable cut mid-run (real time, 1 kHz): no frame comes back, and after the watchdog's
/// 100 cycles the loop ends with one line; every tick is recorded, and the timing stream says
/// that no command after the cut reached the drive.
#[test]
fn a_cut_cable_ends_a_real_time_loop_with_one_line() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(12) else { return };
    let dir = scratch("ethercat-cable");
    let emu = bus.emulator(&[], &dir.join("emu.json"));
    let out = dir.join("run");
    let url = bus.url();
    let name = loop_name("ecat-cable");
    let up = std::process::Command::new(bin("hil"))
        .args([
            "up", "--plant", "bridge", "--drive", &url, "--mode", "realtime",
        ])
        .args([
            "--scenario",
            "emps-train",
            "--duration",
            "20",
            "--loop",
            &name,
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_tick(&name, 1000);
    assert!(bus.cut_cable(), "ip link set down");
    let result = up.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    drop(emu);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "no feedback from the drive at {url} for 100 cycles after tick"
        )),
        "{err}"
    );
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the recording is finalised");
    let ticks = rec.channel("sensor").unwrap().ticks.len();
    assert!((1000..20_000).contains(&ticks), "{ticks}");
    let applied = rec
        .channel("timing")
        .unwrap()
        .column("applied_command_tick")
        .unwrap();
    assert!(
        applied.iter().rev().take(50).all(|a| *a == -1.0),
        "no command after the cut reached the drive"
    );
}

/// Distributed clocks: the bridge sets SYNC0 at the loop's period (0x1C32:01 = 2, ethercrab's
/// DC configuration), aligns its tick to the pulses and sends one frame a tick just after
/// one; the emulated drive runs its cycle on each pulse. A 1 kHz real-time loop loses no
/// frame, and the summary says where in the period the frames reached the drive and how far
/// apart the two clocks are.
#[test]
fn a_kilohertz_loop_on_distributed_clocks_runs_on_sync0() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(13) else { return };
    let dir = scratch("ethercat-dc");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--dc-only"], &report);
    let config = dir.join("dc.toml");
    std::fs::write(
        &config,
        format!("[drive]\nurl = \"{}\"\nsync = \"dc\"\n", bus.url()),
    )
    .unwrap();
    let out = dir.join("run");
    let name = loop_name("ecat-dc");
    hil_ok(&[
        "up",
        "--plant",
        "bridge",
        "--config",
        config.to_str().unwrap(),
        "--mode",
        "realtime",
        "--scenario",
        "emps-train",
        "--duration",
        "3",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let drive = drive_report(emu, &report);
    let s = summary(&out);
    let link = &s["link"];
    println!("1 kHz on SYNC0: {link}\ndrive: {drive}");
    assert_eq!(s["ticks"], 3000);
    assert_eq!(s["lost"], 0, "every tick is recorded");
    assert_eq!(link["lost"], 0, "no frame lost on an undisturbed link");
    assert_eq!(link["wkc_errors"], 0);
    let dc = &link["dc"];
    assert_eq!(dc["sync0_period_ns"], 1_000_000, "{link}");
    // Every tick's frame, and the one that takes the last command to the drive.
    assert!(
        dc["frame_phase_ns"]["count"].as_u64().unwrap() > 3000,
        "{link}"
    );
    // The frames reach the drive after the pulse, within the period (where depends on this
    // machine's scheduling; the shift is 100 µs).
    let p50 = dc["frame_phase_ns"]["p50_ns"].as_u64().unwrap();
    assert!((100_000..1_000_000).contains(&p50), "{link}");
    // The drive ran a cycle on every pulse from enable to the end: at least one per tick.
    assert!(drive["sync0_pulses"].as_u64().unwrap() >= 3000, "{drive}");
    assert!(drive["cycles"].as_u64().unwrap() >= 3000, "{drive}");
    let timing = recording(&out.join("run.mcap"));
    let phase = timing
        .channel("timing")
        .unwrap()
        .column("sync0_phase_us")
        .unwrap();
    assert!(
        phase.iter().all(|p| (0.0..1000.0).contains(p)),
        "every tick's phase"
    );
}

/// A drive that runs on distributed clocks only refuses OP to a bridge that does not set
/// SYNC0 (AL status code 0x0030): the loop does not start, and says so in one line.
#[test]
fn a_drive_on_distributed_clocks_only_refuses_op_without_sync0() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(14) else { return };
    let dir = scratch("ethercat-dc-only");
    let emu = bus.emulator(&["--dc-only"], &dir.join("emu.json"));
    let url = bus.url();
    let name = loop_name("ecat-dc-only");
    let out = dir.join("run");
    let result = hil(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--mode",
        "realtime",
        "--duration",
        "1",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    drop(emu);
    println!("{err}");
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains("bringing the bus to OP: the drive refused, staying in SAFE-OP with AL status code 0x0030 (invalid DC SYNC configuration)"),
        "{err}"
    );
    let line = err.lines().last().unwrap_or_default();
    assert!(line.contains("hil-drive-bridge (pid"), "{line}");
    // Lockstep on distributed clocks is refused before anything starts.
    let config = dir.join("dc.toml");
    std::fs::write(
        &config,
        format!("[drive]\nurl = \"{url}\"\nsync = \"dc\"\n"),
    )
    .unwrap();
    let lockstep = hil(&[
        "up",
        "--plant",
        "bridge",
        "--config",
        config.to_str().unwrap(),
        "--ticks",
        "10",
        "--loop",
        &name,
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&lockstep.stderr);
    assert_ne!(lockstep.status.code(), Some(0), "{err}");
    assert!(err.contains("distributed clocks run in real time"), "{err}");
}

/// With `on_fault = "recover"` a drive that left OP is asked back (AL control: OP with the
/// error acknowledged), its CiA 402 fault (0x8700, sync controller) reset and the drive enabled
/// again; the loop runs whole, and the summary counts the one time it left OP.
#[test]
fn a_drive_that_leaves_op_is_asked_back_under_recover() {
    let _serial = one_at_a_time();
    let Some(bus) = bus(15) else { return };
    let dir = scratch("ethercat-left-op-recover");
    let report = dir.join("emu.json");
    let emu = bus.emulator(&["--leave-op-at", "400"], &report);
    let out = dir.join("run");
    let url = bus.url();
    let name = loop_name("ecat-left-op-recover");
    hil_ok(&[
        "up",
        "--plant",
        "bridge",
        "--drive",
        &url,
        "--on-fault",
        "recover",
        "--scenario",
        "p2p",
        "--ticks",
        "1500",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let drive = drive_report(emu, &report);
    let s = summary(&out);
    let link = &s["link"];
    println!("left OP, recovered: {link}\ndrive: {drive}");
    assert_eq!(s["ticks"], 1500);
    assert_eq!(s["lost"], 0);
    assert_eq!(
        link["left_op"],
        serde_json::json!([{"tick": 401, "state": "SAFE-OP", "al_code": 0x001A}]),
        "{link}"
    );
    assert_eq!(link["faults"][0]["error_code"], 0x8700, "{link}");
    assert_eq!(link["recoveries"], 1, "{link}");
    assert_eq!(drive["fault_resets"], 1, "{drive}");
    // The frame that found it in SAFE-OP took no outputs: its command is not applied.
    let rec = recording(&out.join("run.mcap"));
    let applied = rec
        .channel("timing")
        .unwrap()
        .column("applied_command_tick")
        .unwrap();
    assert_eq!(applied[400], -1.0);
    assert_eq!(applied[399], 399.0);
}
