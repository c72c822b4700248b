//! A process of the loop dies: `hil up` notices, stops the others, keeps the recording, and
//! says which process it was.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hil_contract::Role;
use hil_tests::*;

/// One at a time: a process joining a loop cleans up every dead iceoryx2 node of this user, so
/// a test that starts a loop could remove the dead node another test's survivors are about to
/// find (they would still stop, after the 10 s peer timeout instead of 100 ms).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

unsafe extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
    fn geteuid() -> u32;
}

/// `hil up` of a point-to-point loop `name` of `ticks` ticks, recorded in `out`.
fn p2p_loop(name: &str, ticks: u64, out: &str) -> Command {
    let mut up = Command::new(bin("hil"));
    up.args(["up", "--plant", "sim", "--scenario", "p2p", "--quiet"])
        .args(["--ticks", &ticks.to_string(), "--loop", name, "--out", out]);
    up
}

/// A point-to-point loop `name` of `ticks` ticks, run to its end.
fn loop_to_its_end(name: &str, ticks: u64, out: &std::path::Path) {
    let result = p2p_loop(name, ticks, &out.display().to_string())
        .output()
        .expect("start hil up");
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
}

/// `hil up` of a loop that runs until something stops it; `capture_stderr` keeps its last
/// words for the test.
fn endless_loop(name: &str, out: &str, capture_stderr: bool) -> std::process::Child {
    p2p_loop(name, 100_000_000, out)
        .stderr(if capture_stderr {
            Stdio::piped()
        } else {
            Stdio::inherit()
        })
        .spawn()
        .expect("start hil up")
}

#[test]
fn a_killed_process_stops_the_loop_and_the_recording_stays_readable() {
    let _serial = one_at_a_time();
    for victim in ["hil-ctrl", "hil-refgen", "hil-plant"] {
        let dir = scratch(&format!("fault-{}", &victim[4..]));
        let out = dir.display().to_string();
        let name = loop_name(&victim[4..]);
        let child = endless_loop(&name, &out, true);
        wait_for_tick(&name, 1500);
        let pid = find_process(victim, &out).unwrap_or_else(|| panic!("{victim} not running"));
        // SAFETY: kill(2) of a process this test started (through hil up).
        unsafe { kill(pid, 9) };
        let killed = Instant::now();
        let result = child.wait_with_output().unwrap();
        let took = killed.elapsed();
        let err = String::from_utf8_lossy(&result.stderr);
        println!("{victim} killed: hil up ended after {took:?}: {err}");
        assert_eq!(result.status.code(), Some(1), "{err}");
        let line = err.lines().last().unwrap_or_default();
        assert!(
            line.contains(&format!(
                "{victim} (pid {pid}) was killed by signal 9 at tick"
            )),
            "{line}"
        );
        // Promptly, not after a peer timeout (10 s); each survivor may take a while to end on
        // a busy machine.
        assert!(took < Duration::from_secs(8), "took {took:?}");
        let rec = recording(&dir.join("run.mcap"));
        assert!(rec.has_summary, "the logger finalised the recording");
        let sensor = rec.channel("sensor").unwrap();
        assert!(
            sensor.ticks.len() > 1000,
            "{} ticks recorded",
            sensor.ticks.len()
        );
        every_channel_whole_from_tick_0(&rec);
    }
}

/// A tick in `range` that differs from run to run: the kill must not always land on the same
/// point of a chunk or of a drain.
fn random_tick(range: std::ops::Range<u64>) -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    range.start + nanos % (range.end - range.start)
}

/// The logger is killed at a random tick of a running loop: `hil up` starts another in its place,
/// which continues in `run.1.mcap` from what the loop's publishers retained. Together the two
/// files hold every tick of every stream, the overlap is the same samples, the first file is
/// recovered in place, and the loop itself never noticed (lost 0, exit 0). In real time (5 kHz,
/// so that the kill comes after the retained window and the second file cannot simply start at
/// tick 0) and in lockstep (where the loop waits on the dead logger's full buffers until the new
/// one is there).
#[test]
fn a_killed_logger_is_replaced_and_no_tick_is_missing_across_its_files() {
    let _serial = one_at_a_time();
    let cases: [(&str, &[&str], u64, std::ops::Range<u64>); 2] = [
        (
            "realtime",
            // 8 s: a kill as late as the window's end, plus a poll of `hil status` or two on
            // a busy machine, still lands well before the loop's end.
            &["--mode", "realtime", "--rate-hz", "5000"],
            40_000,
            17_000..24_000,
        ),
        ("lockstep", &[], 600_000, 100_000..400_000),
    ];
    for (mode, flags, ticks, kill_range) in cases {
        let dir = scratch(&format!("fault-logger-{mode}"));
        let out = dir.display().to_string();
        let name = loop_name(&format!("logger-{mode}"));
        let child = p2p_loop(&name, ticks, &out)
            .args(flags)
            .stderr(Stdio::piped())
            .spawn()
            .expect("start hil up");
        let kill_at = random_tick(kill_range);
        wait_for_tick(&name, kill_at);
        let pid = find_process("hil-logger", &out).expect("logger running");
        // SAFETY: kill(2) of a process this test started (through hil up).
        unsafe { kill(pid, 9) };
        let result = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&result.stderr);
        println!("{mode}: logger killed past tick {kill_at}: {err}");
        assert_eq!(result.status.code(), Some(0), "{err}");
        assert!(
            err.contains(&format!(
                "hil-logger (pid {pid}) was killed by signal 9; hil-logger (pid"
            )),
            "{err}"
        );
        assert!(err.contains("continues the recording in"), "{err}");

        let first = recording(&dir.join("run.mcap"));
        assert!(
            first.has_summary,
            "the dead logger's file is recovered in place"
        );
        every_channel_whole_from_tick_0(&first);
        let second = recording(&dir.join("run.1.mcap"));
        assert!(second.has_summary, "the new logger finished its file");
        assert_eq!(second.metadata["hil.continues"]["file"], "run.mcap");
        let start: u64 = second.metadata["hil.end"]["first_tick"].parse().unwrap();
        assert!(
            start > 0,
            "{mode}: the retained window did not reach back to tick 0"
        );
        every_channel_whole_from(&second, Some(start));
        let merged = hil_recording::parts::Merged::of(&[first.clone(), second.clone()]);
        assert_eq!(merged.streams.len(), first.channels.len());
        for (stream, channel) in &merged.streams {
            assert!(
                channel.missing(ticks).is_empty(),
                "{mode} {stream}: ticks missing across the files: {:?} (first file to {:?}, second from {start})",
                channel.missing(ticks),
                first.channel(stream).and_then(|c| c.ticks.last())
            );
            assert!(channel.overlap > 0, "{stream}: the files overlap");
            assert_eq!(
                channel.disagreements, 0,
                "{stream}: the overlap is the same samples"
            );
        }
        let s = summary(&dir);
        assert_eq!(s["ticks"], ticks);
        assert_eq!(s["lost"], 0, "{s}");
        assert_eq!(s["part_disagreements"], 0);
        assert_eq!(s["recording_parts"].as_array().map(Vec::len), Some(2));
        assert_eq!(s["tracking"]["samples"], ticks, "tracking over both files");
        for file in ["run.mcap", "run.1.mcap"] {
            let info = hil(&["mcap", "info", dir.join(file).to_str().unwrap()]);
            assert!(
                info.status.success(),
                "{file}: {}",
                String::from_utf8_lossy(&info.stdout)
            );
        }
        println!(
            "{mode}: run.mcap ticks 0..{:?}, run.1.mcap from {start}",
            first.channel("sensor").and_then(|c| c.ticks.last())
        );

        // Joined, the parts are one recording from tick 0; in lockstep, the very bytes of the
        // same loop run in one process.
        let whole = dir.join("whole.mcap");
        let joined = hil_ok(&[
            "mcap",
            "join",
            dir.join("run.mcap").to_str().unwrap(),
            "--out",
            whole.to_str().unwrap(),
        ]);
        let said = String::from_utf8_lossy(&joined.stdout);
        assert!(
            said.contains("2 parts") && said.contains(&format!("ticks 0..{ticks}")),
            "{said}"
        );
        let one = recording(&whole);
        every_channel_whole_from_tick_0(&one);
        assert_eq!(one.channel("sensor").unwrap().ticks.len() as u64, ticks);
        if mode == "realtime" {
            // The reference reader (Python's `mcap`) reads it whole (600000 ticks would take
            // it half a minute; that file is checked byte for byte below).
            python_check(&whole, ticks);
        } else {
            let in_process = dir.join("in-process");
            hil_ok(&[
                "run",
                "--scenario",
                "p2p",
                "--quiet",
                "--ticks",
                &ticks.to_string(),
                "--loop",
                &name,
                "--out",
                in_process.to_str().unwrap(),
            ]);
            assert!(
                std::fs::read(&whole).unwrap()
                    == std::fs::read(in_process.join("run.mcap")).unwrap(),
                "the joined parts differ from hil run's recording"
            );
            // A replay of the parts joins them and gives the recorded commands, bit for bit.
            let replayed = dir.join("replay");
            let out = hil_ok(&[
                "replay",
                dir.join("run.mcap").to_str().unwrap(),
                "--out",
                replayed.to_str().unwrap(),
                "--check",
            ]);
            let said = String::from_utf8_lossy(&out.stdout);
            assert!(said.contains("is in 2 parts; joined into"), "{said}");
            let result: serde_json::Value =
                serde_json::from_slice(&std::fs::read(replayed.join("replay.json")).unwrap())
                    .unwrap();
            assert_eq!(result["ticks"], ticks, "{result}");
        }
    }
}

/// With `[loop] logger_restart = false` the publishers retain nothing (a loop's shared memory is
/// 52 MB instead of 119 MB), and a logger that dies ends the loop, named, as any process does.
#[test]
fn without_logger_restart_a_dead_logger_ends_the_loop() {
    let _serial = one_at_a_time();
    let dir = scratch("fault-logger-off");
    let config = dir.join("loop.toml");
    std::fs::write(&config, "[loop]\nlogger_restart = false\n").unwrap();
    let out = dir.join("run");
    let name = loop_name("logger-off");
    let child = p2p_loop(&name, 100_000_000, &out.display().to_string())
        .arg("--config")
        .arg(&config)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hil up");
    wait_for_tick(&name, 50_000);
    let marker = out.display().to_string();
    let pid = find_process("hil-logger", &marker).expect("logger running");
    // SAFETY: kill(2) of a process this test started (through hil up).
    unsafe { kill(pid, 9) };
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(!err.contains("continues the recording"), "{err}");
    assert!(
        err.lines()
            .last()
            .is_some_and(|l| l.contains(&format!("hil-logger (pid {pid}) was killed by signal 9"))),
        "{err}"
    );
    assert!(!out.join("run.1.mcap").exists());
    // The recording says it was made so; the dead logger's file is for `hil mcap recover`.
    let recorded = std::fs::read_to_string(out.join("loop.toml")).unwrap();
    assert!(recorded.contains("logger_restart = false"), "{recorded}");
}

/// A logger that keeps dying has a cause a restart will not remove: after three restarts the
/// next death fails the loop, naming the logger, and its file stays recoverable — `hil mcap
/// recover` rebuilds summary and index around every complete message.
#[test]
fn a_logger_that_keeps_dying_fails_the_loop_and_its_file_stays_recoverable() {
    let _serial = one_at_a_time();
    let dir = scratch("fault-logger");
    let out = dir.display().to_string();
    let name = loop_name("logger");
    let child = endless_loop(&name, &out, true);
    let probe = scratch("fault-logger-probe").join("probe.mcap");
    let mut killed = Vec::new();
    let mut streams = 1;
    for death in 0..4 {
        wait_for_tick(&name, 50_000 * (death + 1));
        let pid = (0..200)
            .find_map(|_| {
                let pid = find_process("hil-logger", &out).filter(|p| !killed.contains(p));
                if pid.is_none() {
                    std::thread::sleep(Duration::from_millis(10));
                }
                pid
            })
            .expect("a logger running");
        // Before it dies, the logger has written more than 1000 whole ticks of every stream to
        // a file of its own (as many streams as the first logger's file holds), what the last
        // one's recovered file is checked for below.
        let file = match death {
            0 => dir.join("run.mcap"),
            n => dir.join(format!("run.{n}.mcap")),
        };
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let kept = hil_recording::recover(&file, &probe)
                .map_or_else(|_| Default::default(), |r| r.messages);
            if kept.len() >= streams && kept.values().all(|n| *n > 1000) {
                println!(
                    "logger {death} killed with {kept:?} whole in {}",
                    file.display()
                );
                streams = kept.len();
                break;
            }
            assert!(
                Instant::now() < until,
                "{} never held 1000 whole ticks of every stream: {kept:?}",
                file.display()
            );
            // Polled: the file grows as the logger writes.
            std::thread::sleep(Duration::from_millis(20));
        }
        // SAFETY: kill(2) of a process this test started (through hil up).
        unsafe { kill(pid, 9) };
        killed.push(pid);
    }
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert_eq!(
        err.matches("continues the recording in").count(),
        3,
        "{err}"
    );
    let last = killed[3];
    assert!(
        err.lines()
            .last()
            .is_some_and(|l| l.contains(&format!("hil-logger (pid {last}) was killed by signal 9"))),
        "{err}"
    );
    for part in ["run.mcap", "run.1.mcap", "run.2.mcap"] {
        assert!(recording(&dir.join(part)).has_summary, "{part} recovered");
    }
    let broken = dir.join("run.3.mcap");
    // A killed writer leaves an unterminated file; the strict reader says so.
    assert_eq!(
        hil(&["mcap", "info", broken.to_str().unwrap()])
            .status
            .code(),
        Some(2)
    );
    let fixed = dir.join("fixed.mcap");
    hil_ok(&[
        "mcap",
        "recover",
        broken.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    let rec = recording(&fixed);
    assert!(rec.has_summary);
    assert!(rec.loop_metadata().is_some(), "metadata kept");
    assert_eq!(rec.metadata["hil.continues"]["file"], "run.2.mcap");
    every_channel_whole_from(&rec, None);
    for channel in &rec.channels {
        assert!(channel.ticks.len() > 1000, "{}", channel.topic);
    }
    let plant_ticks = summary_ticks(&dir);
    let merged = hil_recording::parts::Merged::of(&[
        recording(&dir.join("run.mcap")),
        recording(&dir.join("run.1.mcap")),
        recording(&dir.join("run.2.mcap")),
        rec,
    ]);
    let sensor = merged.stream("sensor").unwrap();
    println!(
        "logger killed four times: plant ran {plant_ticks} ticks, {} recorded in four files, missing {:?}",
        sensor.held(plant_ticks),
        sensor.missing(plant_ticks)
    );
    // Only the last death loses what its logger had not flushed: the ticks at the end.
    let missing = sensor.missing(plant_ticks);
    assert!(missing.len() <= 1, "{missing:?}");
    assert!(
        missing.iter().all(|&(_, to)| to == plant_ticks - 1),
        "{missing:?}"
    );
    assert!(
        hil(&["mcap", "info", fixed.to_str().unwrap()])
            .status
            .success()
    );
}

/// Every channel of a recording starts at tick 0 and has no gap and no repeat.
fn every_channel_whole_from_tick_0(rec: &hil_recording::Recording) {
    every_channel_whole_from(rec, Some(0));
}

/// Every channel has no gap and no repeat, and starts at `first` (anywhere, if `None`).
fn every_channel_whole_from(rec: &hil_recording::Recording, first: Option<u64>) {
    for channel in &rec.channels {
        let (gaps, repeats) = channel.gaps_and_repeats();
        assert!(
            gaps.is_empty() && repeats == 0,
            "{}: {gaps:?}",
            channel.topic
        );
        if let Some(first) = first {
            assert_eq!(channel.ticks.first(), Some(&first), "{}", channel.topic);
        }
    }
}

/// Ticks the plant ran, from its report.
fn summary_ticks(dir: &std::path::Path) -> u64 {
    let text = std::fs::read(dir.join("plant.json")).expect("plant report");
    let report: serde_json::Value = serde_json::from_slice(&text).unwrap();
    report["details"]["ticks"].as_u64().unwrap()
}

/// Every process of a loop is SIGKILLed (no clean-up runs), leaving its iceoryx2 nodes and
/// shared memory behind. The next `hil up` of that loop cleans them and runs without loss,
/// and another loop running all the while is not disturbed.
#[test]
fn stale_resources_of_a_killed_loop_are_cleaned_without_touching_another() {
    let _serial = one_at_a_time();
    let dir = scratch("fault-stale");
    let killed_out = dir.join("killed").display().to_string();
    let other_out = dir.join("other").display().to_string();
    let killed_loop = loop_name("stale");
    let bystander = loop_name("bystander");
    let mut other = endless_loop(&bystander, &other_out, false);
    let mut victim = endless_loop(&killed_loop, &killed_out, false);
    wait_for_tick(&bystander, 1500);
    wait_for_tick(&killed_loop, 1500);
    // SAFETY: kill(2) of processes this test started. The children first, within
    // microseconds, so that neither they nor the supervisor get to clean anything up.
    let pids: Vec<i32> = ["hil-plant", "hil-ctrl", "hil-refgen", "hil-logger"]
        .iter()
        .map(|b| find_process(b, &killed_out).unwrap_or_else(|| panic!("{b} not running")))
        .collect();
    for pid in pids {
        unsafe { kill(pid, 9) };
    }
    unsafe { kill(victim.id() as i32, 9) };
    victim.wait().unwrap();
    loop_to_its_end(&killed_loop, 20_000, &dir.join("again"));
    assert_eq!(summary(&dir.join("again"))["lost"], 0);
    // SAFETY: as above; SIGINT asks the other loop to stop on a tick boundary.
    unsafe { kill(other.id() as i32, 2) };
    assert!(
        other.wait().unwrap().success(),
        "the other loop was disturbed"
    );
    let s = summary(&dir.join("other"));
    assert_eq!(s["lost"], 0);
    assert_eq!(s["stopped_by_signal"], true);
}

/// A controller that sends a NaN command, or a command for the wrong tick: the plant rejects
/// it, applies nothing more (the safe state), ends the loop's streams with the fault in their
/// end markers, and the recording says what happened.
#[test]
fn a_bad_sample_stops_the_loop_and_the_recording_says_why() {
    let _serial = one_at_a_time();
    for (injection, says) in [
        ("nan@300", "command sample at tick 300: signal 0 is NaN"),
        (
            "repeat@300",
            "command sample out of order: expected tick 300, got 299",
        ),
    ] {
        let dir = scratch(&format!("fault-sample-{}", &injection[..3]));
        let out = dir.display().to_string();
        let result = Command::new(bin("hil"))
            .args([
                "up",
                "--plant",
                "sim",
                "--scenario",
                "p2p",
                "--ticks",
                "1000",
            ])
            .args([
                "--loop",
                &loop_name(&injection[..3]),
                "--out",
                &out,
                "--quiet",
            ])
            .env("HIL_CTRL_INJECT_FAULT", injection)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&result.stderr);
        println!("{injection}: {err}");
        assert_eq!(result.status.code(), Some(1), "{err}");
        assert!(err.contains(says), "{err}");
        assert!(
            err.lines()
                .last()
                .unwrap_or_default()
                .contains("hil-plant (pid"),
            "{err}"
        );
        let rec = recording(&dir.join("run.mcap"));
        assert!(rec.has_summary);
        let end = &rec.metadata["hil.end"];
        assert_eq!(
            end["ended"],
            format!("fault: hil-plant rejected a sample: {says}")
        );
        assert_eq!(end["ticks"], "300");
        // Everything before the bad sample is there; nothing after it was applied.
        assert_eq!(rec.channel("command").unwrap().ticks.len(), 300);
        assert_eq!(rec.channel("sensor").unwrap().ticks.len(), 301);
    }
}

/// Processes started by hand, without `hil up`: when one is killed, the others notice within
/// a fraction of a second (its iceoryx2 node is left dead), say which one died, and the logger
/// finishes its file.
#[test]
fn processes_started_by_hand_notice_a_dead_peer() {
    let _serial = one_at_a_time();
    let dir = scratch("fault-by-hand");
    let name = loop_name("by-hand");
    let mcap = dir.join("hand.mcap");
    let common = ["--loop", &name, "--scenario", "p2p", "--ticks", "100000000"];
    let start = |binary: &str, extra: &[&str]| {
        Command::new(bin(binary))
            .args(common)
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{binary}: {e}"))
    };
    let logger = start("hil-logger", &["--mcap", mcap.to_str().unwrap()]);
    let refgen = start("hil-refgen", &[]);
    let mut ctrl = start("hil-ctrl", &[]);
    let plant = start("hil-plant", &[]);
    wait_for_tick(&name, 1500);
    let ctrl_pid = ctrl.id() as i32;
    // SAFETY: kill(2) of a process this test started.
    unsafe { kill(ctrl_pid, 9) };
    let killed = Instant::now();
    ctrl.wait().unwrap();
    // The plant and the logger waited on the controller and say that it died; the reference
    // generator follows the plant's end markers and ends normally.
    for (binary, child, waited_on_it) in [
        ("hil-plant", plant, true),
        ("hil-logger", logger, true),
        ("hil-refgen", refgen, false),
    ] {
        let out = child.wait_with_output().unwrap();
        let took = killed.elapsed();
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{binary} ended {took:?} after the kill: {err}");
        // Within the wait policy's look at the peers, not after a peer timeout (10 s).
        assert!(took < Duration::from_secs(8), "{binary} took {took:?}");
        if waited_on_it {
            assert_eq!(out.status.code(), Some(1), "{binary}: {err}");
            let says = format!("the ctrl process (pid {ctrl_pid}) of loop `{name}` died");
            assert!(err.contains(&says), "{binary}: {err}");
        } else {
            assert!(out.status.success(), "{binary}: {err}");
        }
    }
    let rec = recording(&mcap);
    assert!(rec.has_summary);
    assert!(
        rec.metadata["hil.end"]["ended"].contains("ctrl process"),
        "{:?}",
        rec.metadata["hil.end"]
    );
    assert!(rec.channel("sensor").unwrap().ticks.len() > 1000);
}

/// Another local user (`nobody`, when the tests run as root) can neither read nor write any
/// of a running loop's shared memory, nor reach its sockets and files.
#[test]
fn another_user_cannot_reach_a_running_loop() {
    let _serial = one_at_a_time();
    // SAFETY: geteuid has no preconditions.
    if unsafe { geteuid() } != 0 {
        println!("skipped: needs root to act as another user");
        return;
    }
    let dir = scratch("fault-other-user");
    let out = dir.display().to_string();
    let name = loop_name("other-user");
    let mut running = endless_loop(&name, &out, false);
    wait_for_tick(&name, 1);
    // Everything of this user's loops: shared memory and the private iceoryx2 directory.
    let probe = r#"
        tried=0; reached=0
        for f in /dev/shm/hil0_*; do
            [ -e "$f" ] || continue
            tried=$((tried+1))
            cat "$f" > /dev/null 2>&1 && { echo "read $f"; reached=$((reached+1)); }
            # nocreat: a segment another loop removed after the glob must not be made anew
            # (as nobody's own file) and taken for one of ours.
            printf x | dd of="$f" conv=notrunc,nocreat oflag=append status=none 2> /dev/null \
                && { echo "wrote $f"; reached=$((reached+1)); }
        done
        for d in "$ROOT" "$ROOT/iceoryx2" "$ROOT/iceoryx2/services"; do
            tried=$((tried+1))
            ls "$d" > /dev/null 2>&1 && { echo "listed $d"; reached=$((reached+1)); }
        done
        echo "tried $tried reached $reached"
    "#;
    // The directory exists (root can see it), so a refused `ls` is a permission error.
    let root = std::env::temp_dir().join("hil-0");
    assert!(root.join("iceoryx2").join("services").is_dir());
    let result = Command::new("setpriv")
        .env("ROOT", &root)
        .args([
            "--reuid=nobody",
            "--regid=nogroup",
            "--clear-groups",
            "sh",
            "-c",
            probe,
        ])
        .output()
        .expect("setpriv");
    let said = String::from_utf8_lossy(&result.stdout);
    println!("as nobody: {said}");
    let last = said.lines().last().unwrap_or_default();
    let tried: u64 = last
        .split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(tried > 10, "{said}");
    assert!(last.ends_with("reached 0"), "{said}");
    // The loop ran on undisturbed.
    // SAFETY: SIGINT asks the loop to stop on a tick boundary.
    unsafe { kill(running.id() as i32, 2) };
    assert!(running.wait().unwrap().success());
    assert_eq!(summary(&dir)["lost"], 0);
}

/// A real-time loop whose reference generator falls behind the clock (started by hand with no
/// lookahead, so it cannot keep up) ends with one line from the plant naming it; the other
/// processes end without a panic and the recording of the ticks before stays readable.
#[test]
fn a_reference_generator_behind_the_clock_ends_the_loop_with_one_line() {
    let _serial = one_at_a_time();
    let dir = scratch("fault-refgen-behind");
    let mcap = dir.join("run.mcap");
    let name = loop_name("behind");
    let flags = [
        "--loop",
        &name,
        "--mode",
        "realtime",
        "--rate-hz",
        "1000",
        "--ticks",
        "5000",
        "--scenario",
        "p2p",
        "--fifo-priority",
        "0",
    ];
    let start = |binary: &str, extra: &[&str]| {
        Command::new(bin(binary))
            .args(flags)
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{binary}: {e}"))
    };
    let logger = Command::new(bin("hil-logger"))
        .args(&flags[..10])
        .args(["--mcap", mcap.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hil-logger");
    let refgen = start("hil-refgen", &["--lookahead", "0"]);
    let ctrl = start("hil-ctrl", &[]);
    let plant = start("hil-plant", &[]);
    let plant = plant.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&plant.stderr);
    assert_eq!(plant.status.code(), Some(1), "{said}");
    let line = said.lines().last().unwrap_or_default();
    assert!(
        line.contains("the reference generator fell behind the loop's clock at tick"),
        "{said}"
    );
    for (binary, child) in [
        ("hil-refgen", refgen),
        ("hil-ctrl", ctrl),
        ("hil-logger", logger),
    ] {
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{binary}: {err}");
        assert!(out.status.code().is_some(), "{binary} was killed: {err}");
    }
    let rec = recording(&mcap);
    assert!(rec.has_summary, "the logger finalised the recording");
    every_channel_whole_from_tick_0(&rec);
}

/// A 1 kHz real-time loop that `stop` (given `hil up`'s pid and the loop's name) ends once it
/// is past tick 500: `hil up` ends well, every tick up to the stop is recorded whole, and the
/// recording's `hil.end` says `{ended} at tick K` at its last tick.
fn a_running_loop_stopped_by(test: &str, ended: &str, stop: impl FnOnce(u32, &str)) {
    let dir = scratch(test);
    let name = loop_name(test);
    let up = std::process::Command::new(bin("hil"))
        .args(["up", "--plant", "sim", "--mode", "realtime"])
        .args(["--duration", "20", "--loop", &name, "--quiet", "--out"])
        .arg(&dir)
        .spawn()
        .unwrap();
    wait_for_tick(&name, 500);
    stop(up.id(), &name);
    let out = up.wait_with_output().unwrap();
    assert!(out.status.success(), "{:?}", out.status);
    let rec = recording(&dir.join("run.mcap"));
    let ticks: u64 = rec.metadata["hil.end"]["ticks"].parse().unwrap();
    assert_eq!(
        rec.metadata["hil.end"]["ended"],
        format!("{ended} at tick {ticks}")
    );
    assert!(ticks > 500 && ticks < 20_000, "{ticks}");
    assert_eq!(rec.channel("command").unwrap().ticks.len() as u64, ticks);
    assert_eq!(summary(&dir)["lost"], 0);
}

/// Ctrl-C at `hil up` (SIGINT to it alone: its children run in their own process group)
/// stops the loop at a tick boundary.
#[test]
fn ctrl_c_at_hil_up_stops_the_loop_at_a_tick_and_the_recording_says_where() {
    a_running_loop_stopped_by("ctrl-c", "stopped by signal", |pid, _| {
        // SAFETY: kill(2) of a process this test started.
        unsafe { kill(pid as i32, 2) };
    });
}

#[test]
fn hil_stop_ends_a_running_loop_at_a_tick_and_the_recording_says_it_was_a_quick_stop() {
    let mut stopped = String::new();
    a_running_loop_stopped_by("hil-stop", "quick stop", |_, name| {
        hil_ok(&["stop", "--loop", name]);
        stopped = name.to_string();
    });
    // Nothing runs any more: a second stop is refused in one line.
    let again = hil(&["stop", "--loop", &stopped]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("no running loop"));
}

/// The processes of loop `name` as `hil status --json` lists them: (node, alive).
fn members(name: &str) -> Vec<(String, bool)> {
    let out = hil_ok(&["status", "--json"]);
    let loops: serde_json::Value = serde_json::from_slice(&out.stdout).expect("status JSON");
    loops[name]
        .as_array()
        .map(|ps| {
            ps.iter()
                .map(|p| {
                    let node = p["node"].as_str().unwrap_or_default().to_string();
                    (node, p["alive"] == true)
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Polls `members` until `done` holds (a process joins or goes within seconds).
fn members_until(name: &str, done: impl Fn(&[(String, bool)]) -> bool) -> Vec<(String, bool)> {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let now = members(name);
        if done(&now) || Instant::now() > until {
            return now;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A loop that starts, or a `hil status` that looks, while a process of another running loop
/// lies dead leaves that death for the other loop's processes to see and say; the next process
/// of the loop itself cleans it up.
#[test]
fn a_dead_process_of_a_running_loop_is_left_for_its_own_peers() {
    let name = loop_name("dead-kept");
    let dir = scratch("fault-dead-kept");
    let common = ["--loop", &name, "--scenario", "p2p", "--ticks", "1000"];
    let start = |binary: &str, extra: &[&str]| {
        KilledOnDrop(
            Command::new(bin(binary))
                .args(common)
                .args(extra)
                .stderr(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("{binary}: {e}")),
        )
    };
    // Both wait for a plant that never comes.
    let mut refgen = start("hil-refgen", &[]);
    let mut ctrl = start("hil-ctrl", &[]);
    let both = members_until(&name, |m| m.iter().filter(|(_, alive)| *alive).count() == 2);
    assert_eq!(both.len(), 2, "{both:?}");
    // SAFETY: kill(2) of a process this test started.
    unsafe { kill(ctrl.0.id() as i32, 9) };
    ctrl.0.wait().unwrap();
    let dead_ctrl = (Role::Controller.node_name().to_string(), false);
    let seen = members_until(&name, |m| m.contains(&dead_ctrl));
    assert!(seen.contains(&dead_ctrl), "{seen:?}");

    // Another loop runs whole beside it, and its processes clean up what is theirs only.
    loop_to_its_end(&loop_name("dead-kept-other"), 2000, &dir.join("other"));
    let after = members(&name);
    assert!(after.contains(&dead_ctrl), "{after:?}");

    // A process of the loop itself joins: the dead controller goes.
    let mcap = dir.join("late.mcap");
    let mut logger = start("hil-logger", &["--mcap", mcap.to_str().unwrap()]);
    let cleaned = members_until(&name, |m| !m.contains(&dead_ctrl));
    for child in [&mut refgen, &mut logger] {
        // SAFETY: as above; SIGINT asks them to stop.
        unsafe { kill(child.0.id() as i32, 2) };
        child.0.wait().unwrap();
    }
    assert!(!cleaned.contains(&dead_ctrl), "{cleaned:?}");
}
