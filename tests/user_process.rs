//! Controllers of the user's (`[controller] kind = "process"`): a program joining the loop
//! through the node library, started, supervised and reported by `hil up` like its own.

use std::path::Path;

use hil_tests::*;

/// The examples' builds install the `hil` package into the tests' venv: two pip installs into
/// one environment at once race, so the tests that run the examples take turns.
fn examples_one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static EXAMPLES: std::sync::Mutex<()> = std::sync::Mutex::new(());
    EXAMPLES
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The payloads of every stream two recordings share, compared message by message.
fn first_difference(a: &Path, b: &Path, streams: &[&str]) -> Option<(String, usize)> {
    let (a, b) = (recording(a), recording(b));
    for stream in streams {
        let (ca, cb) = (a.channel(stream).unwrap(), b.channel(stream).unwrap());
        assert!(!ca.payloads.is_empty(), "{stream}: empty");
        assert_eq!(ca.payloads.len(), cb.payloads.len(), "{stream}");
        if let Some(k) = ca
            .payloads
            .iter()
            .zip(&cb.payloads)
            .position(|(x, y)| x != y)
        {
            return Some((stream.to_string(), k));
        }
    }
    None
}

/// `hil up` of the built-in EMPS loop (cascade, emps-train), for comparison.
fn builtin_emps_loop(dir: &Path, ticks: &str, name: &str) -> std::path::PathBuf {
    let builtin = dir.join("builtin");
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--rig",
        "emps",
        "--scenario",
        "emps-train",
        "--controller",
        "cascade",
        "--loop",
        &loop_name(name),
        "--ticks",
        ticks,
        "--out",
        builtin.to_str().unwrap(),
        "--quiet",
    ]);
    builtin
}

/// The EMPS cascade written as a user's controller — in Rust (`examples/cascade-rust`), in C
/// against libhil_node (`examples/cascade-c`), in Python through the `hil` package
/// (`examples/cascade-python`) — with nothing of hil but the node library, gives
/// in lockstep the very bytes of the built-in cascade: same sensor, same commands (all four
/// signals), same reference, same truth. Each example's `loop.toml` runs as it is, building
/// what it needs.
#[test]
fn the_users_cascade_in_rust_c_and_python_is_bit_identical_to_the_built_in_one() {
    let _turn = examples_one_at_a_time();
    let dir = scratch("user-cascade");
    let ticks = "3000";
    let builtin = builtin_emps_loop(&dir, ticks, "builtin-cascade");
    for example in ["cascade-rust", "cascade-c", "cascade-python"] {
        let file = repo_file(&format!("examples/{example}/loop.toml"));
        let user = dir.join(example);
        hil_ok(&[
            "up",
            "--config",
            file.to_str().unwrap(),
            "--loop",
            &loop_name(example),
            "--ticks",
            ticks,
            "--out",
            user.to_str().unwrap(),
            "--quiet",
        ]);
        let streams = ["sensor", "command", "reference", "truth"];
        assert_eq!(
            first_difference(&user.join("run.mcap"), &builtin.join("run.mcap"), &streams),
            None,
            "{example}"
        );
        // Supervised like the loop's own: counted in the summary, its output kept.
        let s = summary(&user);
        assert_eq!(s["ticks"], 3000, "{example}");
        assert_eq!(s["lost"], 0, "{example}");
        assert_eq!(s["controller"], "process", "{example}");
        assert_eq!(s["streams"]["command"]["published"], 3000, "{example}: {s}");
        assert!(
            s["processes"]["ctrl"]["pid"].as_u64() > Some(0),
            "{example}: {s}"
        );
        assert!(user.join("ctrl.log").exists(), "{example}");
    }
}

/// The Python cascade in a real-time loop at 1 kHz: every tick is answered in time or counted
/// as a miss, and nothing recorded is lost.
#[test]
fn the_users_cascade_in_python_runs_in_real_time_with_its_misses_counted() {
    let _turn = examples_one_at_a_time();
    let dir = scratch("user-python-realtime");
    let file = repo_file("examples/cascade-python/loop.toml");
    hil_ok(&[
        "up",
        "--config",
        file.to_str().unwrap(),
        "--mode",
        "realtime",
        "--rate-hz",
        "1000",
        "--ticks",
        "3000",
        "--loop",
        &loop_name("python-rt"),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    let s = summary(&dir);
    println!("{s}");
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ticks"], 3000);
    assert_eq!(s["lost"], 0);
    let misses = s["deadline_misses"].as_u64().expect("misses counted");
    let answered = s["sensor_to_command_ns"]["count"].as_u64().unwrap();
    assert_eq!(
        answered + misses,
        3000,
        "every tick answered in time or missed: {answered} + {misses}"
    );
    let rec = recording(&dir.join("run.mcap"));
    assert_eq!(rec.channel("sensor").unwrap().ticks.len(), 3000);
}

/// A loop file whose controller is the misbehaving test program, faulting as `fault` says.
fn misbehaving_loop(dir: &Path, fault: &str, connect_timeout_s: f64) -> std::path::PathBuf {
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let file = dir.join("loop.toml");
    std::fs::write(
        &file,
        format!(
            "[loop]\nticks = 2000\n[rig]\nkind = \"emps\"\n[scenario]\nkind = \"emps-train\"\n\
             [controller]\nkind = \"process\"\ncommand = [\"{program}\"]\nsignals = [\"vir_v\"]\n\
             connect_timeout_s = {connect_timeout_s}\nenv = {{ HIL_TEST_FAULT = \"{fault}\" }}\n"
        ),
    )
    .unwrap();
    file
}

/// Each way a controller of the user's can fail ends the loop with exit code 1 and one line
/// naming what went wrong, and the recording holds every tick before it, readable.
#[test]
fn each_fault_of_a_users_controller_ends_the_loop_with_one_line_naming_it() {
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let shown = format!("controller process `{program}`");
    let cases: [(&str, Vec<String>, Option<u64>); 5] = [
        (
            "crash@300",
            vec![format!("{shown} (pid"), "was killed by signal 6".into()],
            Some(300),
        ),
        (
            "nan@300",
            vec!["command sample at tick 300: signal 0 is NaN".into()],
            Some(300),
        ),
        (
            "wrong-tick@300",
            vec!["command sample out of order: expected tick 300, got 299".into()],
            Some(300),
        ),
        (
            "exit@300",
            vec!["the controller ended its stream after 300 samples, before the loop's end".into()],
            Some(300),
        ),
        (
            "never",
            vec![format!("{shown} (pid"), "did not connect to loop".into()],
            None,
        ),
    ];
    for (fault, says, commands) in cases {
        let dir = scratch(&format!("user-fault-{}", fault.replace('@', "-")));
        let file = misbehaving_loop(&dir, fault, 3.0);
        let out = hil(&[
            "up",
            "--config",
            file.to_str().unwrap(),
            "--loop",
            &loop_name(&fault.replace('@', "-")),
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{fault}: {err}");
        let last = err.trim_end().lines().last().unwrap_or_default();
        for said in &says {
            assert!(
                last.contains(said),
                "{fault}: the last line does not say `{said}`: {err}"
            );
        }
        assert!(last.starts_with("hil: loop `"), "{fault}: {err}");
        let rec = recording(&dir.join("run.mcap"));
        assert!(rec.has_summary, "{fault}: the recording is finalised");
        match commands {
            Some(n) => {
                assert_eq!(
                    rec.channel("command").unwrap().ticks,
                    (0..n).collect::<Vec<u64>>(),
                    "{fault}: every command before the fault, none after"
                );
                assert_eq!(rec.channel("sensor").unwrap().ticks.len() as u64, n + 1);
            }
            // Never connected: the loop never started, and its recording says so.
            None => assert!(rec.channel("command").is_none_or(|c| c.ticks.is_empty())),
        }
    }
}

/// A parameter a controller of the user's declares is the loop's like a built-in one's: a
/// `[[schedule]]` change (and `hil set`, through the same path) takes effect at its tick, the
/// program reads the new value from that tick on, and the recording holds the change.
#[test]
fn a_declared_parameter_of_a_users_controller_changes_at_its_tick() {
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let dir = scratch("user-parameter");
    let file = dir.join("loop.toml");
    std::fs::write(
        &file,
        format!(
            "[loop]\nticks = 2000\n[rig]\nkind = \"emps\"\n[scenario]\nkind = \"emps-train\"\n\
             [controller]\nkind = \"process\"\ncommand = [\"{program}\"]\nsignals = [\"vir_v\"]\n\
             parameters = [{{ name = \"gain\", value = 0.5, min = 0.0, max = 5.0, unit = \"V/m\" }}]\n\
             [[schedule]]\ntick = 1000\n\"ctrl.gain\" = 2.0\n"
        ),
    )
    .unwrap();
    hil_ok(&[
        "up",
        "--config",
        file.to_str().unwrap(),
        "--loop",
        &loop_name("user-parameter"),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    let rec = recording(&dir.join("run.mcap"));
    let sensor = rec.channel("sensor").unwrap().column("position_m").unwrap();
    let reference = rec
        .channel("reference")
        .unwrap()
        .column("position_m")
        .unwrap();
    let command = rec.channel("command").unwrap().column("vir_v").unwrap();
    assert_eq!(command.len(), 2000);
    for k in 0..2000 {
        let gain = if k < 1000 { 0.5 } else { 2.0 };
        assert_eq!(
            command[k].to_bits(),
            (gain * (reference[k] - sensor[k])).to_bits(),
            "tick {k}: the command uses gain {gain}"
        );
    }
    let changes: Vec<_> = rec
        .parameters
        .iter()
        .map(|p| (p.tick, p.name.as_str(), p.old, p.new))
        .collect();
    assert_eq!(changes, [(1000, "ctrl.gain", 0.5, 2.0)]);
}

/// A plant model of the user's in the plant's place is the loop's clock master like the
/// built-in plant: the EMPS axis in Python (`examples/plant-python`, nothing of hil but the
/// `hil` package), in C (`examples/plant-c`, against libhil_node) and the rig's own
/// simulation behind the Rust node library each give, in
/// lockstep, the very bytes of the built-in plant's loop — same sensor, commands and reference
/// (a plant of the user's publishes no truth).
#[test]
fn a_users_plant_in_python_c_and_rust_is_bit_identical_to_the_built_in_one() {
    let _turn = examples_one_at_a_time();
    let dir = scratch("user-plant");
    let ticks = "3000";
    let builtin = builtin_emps_loop(&dir, ticks, "builtin-plant");
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let rust = dir.join("rust-loop.toml");
    std::fs::write(
        &rust,
        format!(
            "[rig]\nkind = \"emps\"\n[scenario]\nkind = \"emps-train\"\n[controller]\nkind = \"cascade\"\n\
             [plant]\nkind = \"process\"\ncommand = [\"{program}\"]\nenv = {{ HIL_TEST_PLACE = \"plant\" }}\n"
        ),
    )
    .unwrap();
    let python = repo_file("examples/plant-python/loop.toml");
    let c = repo_file("examples/plant-c/loop.toml");
    for (name, file) in [
        ("plant-python", python),
        ("plant-c", c),
        ("plant-rust", rust),
    ] {
        let user = dir.join(name);
        hil_ok(&[
            "up",
            "--config",
            file.to_str().unwrap(),
            "--loop",
            &loop_name(name),
            "--ticks",
            ticks,
            "--out",
            user.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(
            first_difference(
                &user.join("run.mcap"),
                &builtin.join("run.mcap"),
                &["sensor", "command", "reference"]
            ),
            None,
            "{name}"
        );
        let s = summary(&user);
        assert_eq!(s["ticks"], 3000, "{name}");
        assert_eq!(s["lost"], 0, "{name}");
        assert_eq!(s["streams"]["sensor"]["published"], 3000, "{name}: {s}");
        assert!(user.join("plant.log").exists(), "{name}");
        let rec = recording(&user.join("run.mcap"));
        assert!(
            rec.channel("truth").is_none(),
            "{name}: no truth from a user's plant"
        );
    }
}

/// A reference generator of the user's publishes every tick's reference ahead of the loop:
/// the Python chirp of `examples/reference-python` is recorded value for value as its formula
/// gives it, and the loop's length is the file's `duration_s`.
#[test]
fn a_users_reference_generator_in_python_is_recorded_value_for_value() {
    let _turn = examples_one_at_a_time();
    let dir = scratch("user-reference-python");
    let file = repo_file("examples/reference-python/loop.toml");
    hil_ok(&[
        "up",
        "--config",
        file.to_str().unwrap(),
        "--loop",
        &loop_name("reference-python"),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    let s = summary(&dir);
    assert_eq!(s["ticks"], 10_000, "10 s at the rig's 1 kHz: {s}");
    assert_eq!(s["lost"], 0);
    assert_eq!(s["scenario"], "process");
    let rec = recording(&dir.join("run.mcap"));
    let reference = rec.channel("reference").unwrap();
    let position = reference.column("position_m").unwrap();
    assert_eq!(position.len(), 10_000);
    // chirp.py's position, in its order of operations.
    let (f0, f1, duration, amplitude) = (0.2_f64, 2.0_f64, 10_000.0 * 1e-3, 0.02_f64);
    let rate = (f1 - f0) / duration;
    for (k, got) in position.iter().enumerate() {
        let t = (k as u64 * 1_000_000) as f64 * 1e-9;
        let phase = 2.0 * std::f64::consts::PI * (f0 * t + 0.5 * rate * t * t);
        let want = amplitude * phase.sin();
        assert_eq!(got.to_bits(), want.to_bits(), "tick {k}: {got} vs {want}");
    }
    assert!(dir.join("refgen.log").exists());
}

/// A loop file whose `place` is the misbehaving test program, faulting as `fault` says, the
/// other places the built-in EMPS loop's.
fn misbehaving_in(dir: &Path, place: &str, fault: &str, extra: &str) -> std::path::PathBuf {
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let process = format!(
        "kind = \"process\"\ncommand = [\"{program}\"]\nconnect_timeout_s = 3.0\n\
         env = {{ HIL_TEST_PLACE = \"{place}\", HIL_TEST_FAULT = \"{fault}\" }}\n"
    );
    let (scenario, plant) = match place {
        "reference" => (
            format!(
                "{process}signals = [\"position_m\"]\n\
                 parameters = [{{ name = \"amplitude_m\", value = 0.05, min = 0.0, max = 0.1 }}]\n"
            ),
            String::new(),
        ),
        _ => (
            "kind = \"emps-train\"\n".to_string(),
            format!("[plant]\n{process}"),
        ),
    };
    let file = dir.join("loop.toml");
    std::fs::write(
        &file,
        format!(
            "[loop]\nticks = 2000\n[rig]\nkind = \"emps\"\n[controller]\nkind = \"cascade\"\n\
             [scenario]\n{scenario}{plant}{extra}"
        ),
    )
    .unwrap();
    file
}

/// Each way a reference generator or a plant of the user's can fail ends the loop with exit
/// code 1 and one line naming what went wrong, and the recording is finalised with every tick
/// before it.
#[test]
fn each_fault_of_a_users_reference_generator_or_plant_ends_the_loop_with_one_line_naming_it() {
    let program = env!("CARGO_BIN_EXE_hil-test-misbehaving");
    let reference = format!("reference generator process `{program}`");
    let plant = format!("plant process `{program}`");
    // The least ticks recorded: a reference generator runs ahead of the loop, so one that
    // crashes at its tick 300 does so near the loop's start, where `hil up` may stop the loop.
    let cases: Vec<(&str, &str, Vec<String>, usize)> = vec![
        (
            "reference",
            "crash@300",
            vec![format!("{reference} (pid"), "was killed by signal 6".into()],
            0,
        ),
        (
            "reference",
            "nan@300",
            vec!["reference sample at tick 300: signal 0 is NaN".into()],
            300,
        ),
        (
            "reference",
            "wrong-tick@300",
            vec!["reference sample out of order: expected tick 300, got 299".into()],
            300,
        ),
        (
            "reference",
            "exit@300",
            vec!["the reference generator ended its stream after 300 samples".into()],
            300,
        ),
        (
            "reference",
            "never",
            vec![
                format!("{reference} (pid"),
                "did not connect to loop".into(),
            ],
            0,
        ),
        (
            "plant",
            "crash@300",
            vec![format!("{plant} (pid"), "was killed by signal 6".into()],
            300,
        ),
        (
            "plant",
            "nan@300",
            vec!["the plant's model measured position_m = NaN at tick 300".into()],
            300,
        ),
        (
            "plant",
            "error@300",
            vec!["the plant's model, advancing tick 300: the solver diverged".into()],
            300,
        ),
        (
            "plant",
            "never",
            vec![format!("{plant} (pid"), "did not connect to loop".into()],
            0,
        ),
    ];
    for (place, fault, says, at_least) in cases {
        let name = format!("{place}-{}", fault.replace('@', "-"));
        let dir = scratch(&format!("user-fault-{name}"));
        let file = misbehaving_in(&dir, place, fault, "");
        let out = hil(&[
            "up",
            "--config",
            file.to_str().unwrap(),
            "--loop",
            &loop_name(&name),
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        let last = err.trim_end().lines().last().unwrap_or_default();
        assert!(last.starts_with("hil: loop `"), "{name}: {err}");
        for said in &says {
            assert!(
                last.contains(said),
                "{name}: the last line does not say `{said}`: {err}"
            );
        }
        let rec = recording(&dir.join("run.mcap"));
        assert!(rec.has_summary, "{name}: the recording is finalised");
        let commands = rec.channel("command").map_or(0, |c| c.ticks.len());
        if fault == "never" {
            assert_eq!(commands, 0, "{name}: the loop never started");
        } else {
            // Every tick before the fault is there, in order.
            let ticks = &rec.channel("sensor").unwrap().ticks;
            assert!(
                ticks.len() >= at_least,
                "{name}: {} sensor samples",
                ticks.len()
            );
            assert_eq!(
                *ticks,
                (0..ticks.len() as u64).collect::<Vec<_>>(),
                "{name}"
            );
            assert!(commands + 1 >= at_least, "{name}: {commands} commands");
        }
    }
}

/// A reference generator of the user's declares its parameters like a controller: a
/// `[[schedule]]` change of `ref.amplitude_m` takes effect at its tick, and the recording holds
/// the change.
#[test]
fn a_declared_parameter_of_a_users_reference_generator_changes_at_its_tick() {
    let dir = scratch("user-reference-parameter");
    let file = misbehaving_in(
        &dir,
        "reference",
        "",
        "[[schedule]]\ntick = 1000\n\"ref.amplitude_m\" = 0.02\n",
    );
    hil_ok(&[
        "up",
        "--config",
        file.to_str().unwrap(),
        "--loop",
        &loop_name("user-reference-parameter"),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    let rec = recording(&dir.join("run.mcap"));
    let position = rec
        .channel("reference")
        .unwrap()
        .column("position_m")
        .unwrap();
    assert_eq!(position.len(), 2000);
    for (k, got) in position.iter().enumerate() {
        let amplitude = if k < 1000 { 0.05 } else { 0.02 };
        let t = (k as u64 * 1_000_000) as f64 * 1e-9;
        let want = amplitude * (2.0 * std::f64::consts::PI * 0.5 * t).sin();
        assert_eq!(got.to_bits(), want.to_bits(), "tick {k}");
    }
    let changes: Vec<_> = rec
        .parameters
        .iter()
        .map(|p| (p.tick, p.name.as_str(), p.old, p.new))
        .collect();
    assert_eq!(changes, [(1000, "ref.amplitude_m", 0.05, 0.02)]);
}
