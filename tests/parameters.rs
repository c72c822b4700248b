//! Parameters of a running loop: `hil set` changes a gain at a tick boundary the controller
//! names, a bad value is refused with the loop unharmed, and a `[[schedule]]` records the same
//! bytes in `hil up` and `hil run`. The changes are in the MCAP (read by the Python decoder
//! too), in the Rerun file, and in what `hil replay` repeats.

use std::path::Path;
use std::process::{Command, Stdio};

use hil_tests::*;

/// The cascade's law `ν = kv·(kp·e − v̂)`, evaluated as the controller does.
fn nu(kp: f64, kv: f64, error: f64, velocity: f64) -> f64 {
    kv * (kp * error - velocity)
}

#[test]
fn a_gain_set_on_a_running_real_time_loop_acts_from_the_acknowledged_tick_on() {
    let dir = scratch("set-live");
    let name = loop_name("set-live");
    let run = dir.join("run");
    let rrd = dir.join("run.rrd");
    let mut up = realtime_loop(&name, &run, &["--duration", "5"])
        .arg("--rrd")
        .arg(&rrd)
        .spawn()
        .unwrap();
    wait_for_tick(&name, 1000);

    // Refused: out of range, wrong unit, unknown name, a tick already past. One line each.
    refused_in_one_line(
        &name,
        &[
            ("ctrl.kp_1_s=5000", "outside 0 < kp_1_s ≤ 1000 1/s"),
            ("ctrl.kp_1_s=200 rad/s", "kp_1_s is in 1/s, not rad/s"),
            ("ctrl.kq=3", "has no parameter `kq`"),
        ],
    );
    let out = hil(&["set", "--loop", &name, "--at-tick", "10", "ctrl.kp_1_s=200"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tick 10 has passed"));

    let out = hil_ok(&["set", "--loop", &name, "ctrl.kp_1_s=200"]);
    let answer = String::from_utf8_lossy(&out.stdout).to_string();
    let tick = acknowledged_tick(&answer);
    assert!(
        answer.starts_with("ctrl.kp_1_s: 160.18 → 200 1/s from tick"),
        "{answer}"
    );
    let status = up.wait().unwrap();
    assert!(status.success());
    let s = summary(&run);
    assert_eq!(s["lost"], 0, "the loop went on unharmed");
    assert_eq!(s["ticks"], 5000);

    let mcap = run.join("run.mcap");
    let rec = recording(&mcap);
    assert_eq!(rec.parameters.len(), 1, "only the change made is recorded");
    let p = &rec.parameters[0];
    assert_eq!(
        (
            p.tick,
            p.name.as_str(),
            p.old,
            p.new,
            p.unit.as_str(),
            p.source.as_str()
        ),
        (tick, "ctrl.kp_1_s", 160.18, 200.0, "1/s", "hil set")
    );
    // The recorded commands follow the old gain up to the tick before, the new one from it.
    let command = rec.channel("command").unwrap();
    let (e, v, nu_v) = (
        command.column("position_error_m").unwrap(),
        command.column("velocity_est_m_s").unwrap(),
        command.column("nu_v").unwrap(),
    );
    let k = tick as usize;
    assert!(
        e[k - 1] != 0.0 && e[k] != 0.0,
        "the gain matters at the change"
    );
    for i in 0..5000 {
        let kp = if i < k { 160.18 } else { 200.0 };
        assert_eq!(
            nu_v[i],
            nu(kp, 243.45, e[i], v[i]),
            "tick {i} (change at {k})"
        );
    }
    let checked = python_check(&mcap, 5000);
    assert!(
        checked.contains(&format!(
            "tick {tick} ctrl.kp_1_s 160.18 -> 200.0 1/s (hil set)"
        )),
        "{checked}"
    );
    let shown = python_check_rrd(&rrd, 5000, &["command/nu_v"]);
    let events: serde_json::Value = serde_json::from_str(shown.lines().last().unwrap()).unwrap();
    assert_eq!(
        events["events"]["parameters/ctrl.kp_1_s"],
        serde_json::json!([[tick, 200.0]]),
        "{shown}"
    );

    // The replay makes the same change at the same tick: the same commands, bit for bit.
    let replayed = dir.join("replay");
    hil_ok(&[
        "replay",
        mcap.to_str().unwrap(),
        "--out",
        replayed.to_str().unwrap(),
        "--check",
    ]);
    let again = recording(&replayed.join("replay.mcap"));
    assert_eq!(again.parameters.len(), 1);
    assert_eq!(again.parameters[0].tick, tick);
}

/// `hil up` of the EMPS axis tracking its benchmark reference in real time, recorded in `run`.
fn realtime_loop(name: &str, run: &Path, length: &[&str]) -> Command {
    let mut up = Command::new(bin("hil"));
    up.args(["up", "--plant", "sim", "--mode", "realtime"])
        .args(["--scenario", "emps-train", "--loop", name, "--quiet"])
        .args(length)
        .arg("--out")
        .arg(run)
        .stdout(Stdio::null());
    up
}

/// Each assignment refused by `hil set` on loop `name` with exit 2 and one line saying `why`.
fn refused_in_one_line(name: &str, refusals: &[(&str, &str)]) {
    for (assignment, why) in refusals {
        let out = hil(&["set", "--loop", name, assignment]);
        assert_eq!(out.status.code(), Some(2), "{assignment}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(why), "{assignment}: {err}");
    }
}

/// The tick at the end of `hil set`'s answer (`… from tick K`).
fn acknowledged_tick(answer: &str) -> u64 {
    answer
        .trim()
        .rsplit(' ')
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no tick in `{answer}`"))
}

#[test]
fn a_reference_offset_set_on_a_running_loop_moves_the_reference_from_the_acknowledged_tick() {
    let dir = scratch("set-ref");
    let name = loop_name("set-ref");
    let run = dir.join("run");
    let length = ["--scenario", "emps-train", "--duration", "4"];
    // 0.2 s ahead instead of the default 1.024 s at 1 kHz: a change comes sooner.
    let config = dir.join("lookahead.toml");
    std::fs::write(&config, "[loop]\nreference_lookahead_s = 0.2\n").unwrap();
    let mut up = realtime_loop(&name, &run, &length[2..])
        .arg("--config")
        .arg(&config)
        .spawn()
        .unwrap();
    wait_for_tick(&name, 1000);

    refused_in_one_line(
        &name,
        &[
            ("ref.scale=3", "scale = 3: outside 0 ≤ scale ≤ 2"),
            ("ref.offset_m=0.01 N", "offset_m is in m, not N"),
            (
                "ref.offset_n=5",
                "the reference generator has no parameter `offset_n`",
            ),
        ],
    );
    // The generator runs ahead of the loop: a tick the loop has not reached may be out already.
    let out = hil(&["set", "--loop", &name, "--at-tick", "1000", "ref.scale=1.5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tick 1000 is published already"));

    let out = hil_ok(&["set", "--loop", &name, "ref.offset_m=0.02"]);
    let answer = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        answer.starts_with("ref.offset_m: 0 → 0.02 m from tick"),
        "{answer}"
    );
    let tick = acknowledged_tick(&answer);
    assert!(tick > 1000, "{answer}: the first tick not published yet");
    // At most the lookahead past the last sensor tick the generator had seen when it answered:
    // any tick the clock master reports from now on is past that one (a look of `hil status`
    // hears only reports sent while it listens). It gives the last report it heard, up to
    // 300 ms after the answer (measured: the loop 40-80 ticks past the acknowledged tick), so
    // this bounds the generator's lead only to within that.
    let loop_tick = wait_for_tick(&name, 0);
    println!("acknowledged from tick {tick}; the loop reported tick {loop_tick} after");
    assert!(
        tick <= loop_tick + 1 + 200,
        "{answer}: more than the lookahead past tick {loop_tick}"
    );
    assert!(up.wait().unwrap().success());
    let s = summary(&run);
    assert_eq!(
        (s["ticks"].as_u64(), s["lost"].as_u64()),
        (Some(4000), Some(0))
    );

    // The same scenario unshaped, in process: the recorded reference is it up to the tick
    // before, and it plus the offset from the tick on; its derivatives are untouched.
    let plain = dir.join("plain");
    hil_ok(
        &["run"]
            .into_iter()
            .chain(length)
            .chain(["--loop", &name, "--quiet", "--out", plain.to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    let (shaped, unshaped) = (
        recording(&run.join("run.mcap")),
        recording(&plain.join("run.mcap")),
    );
    let column = |rec: &hil_recording::Recording, signal: &str| {
        rec.channel("reference")
            .unwrap()
            .column(signal)
            .unwrap()
            .to_vec()
    };
    let (q, q0) = (
        column(&shaped, "position_m"),
        column(&unshaped, "position_m"),
    );
    let k = tick as usize;
    assert_eq!(q.len(), 4000);
    for i in 0..q.len() {
        let expected = if i < k { q0[i] } else { q0[i] + 0.02 };
        assert_eq!(q[i], expected, "tick {i} (offset from {k})");
    }
    assert_eq!(
        column(&shaped, "velocity_m_s"),
        column(&unshaped, "velocity_m_s")
    );
    let p: Vec<_> = shaped
        .parameters
        .iter()
        .map(|p| {
            (
                p.tick,
                p.name.as_str(),
                p.old,
                p.new,
                p.unit.as_str(),
                p.source.as_str(),
            )
        })
        .collect();
    assert_eq!(p, [(tick, "ref.offset_m", 0.0, 0.02, "m", "hil set")]);
    // The controller saw the step: its position error jumps by the offset at the tick.
    let e = shaped
        .channel("command")
        .unwrap()
        .column("position_error_m")
        .unwrap();
    assert!(
        (e[k] - e[k - 1] - 0.02).abs() < 2e-3,
        "{} → {}",
        e[k - 1],
        e[k]
    );
    // `--check` fails unless a replay, fed the recorded (shaped) reference, gives the same
    // commands bit for bit.
    let replayed = dir.join("replay");
    let mcap = run.join("run.mcap");
    hil_ok(&[
        "replay",
        mcap.to_str().unwrap(),
        "--out",
        replayed.to_str().unwrap(),
        "--check",
    ]);
}

fn schedule_file(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("scheduled.toml");
    std::fs::write(
        &path,
        "[loop]\nticks = 5000\n[scenario]\nkind = \"emps-train\"\n\
         [[schedule]]\ntick = 1500\n\"ctrl.kp_1_s\" = 220.0\n\"ref.offset_m\" = 0.01\n\n\
         [[schedule]]\ntick = 3000\n\"ctrl.kv_v_s_m\" = 200.0\n\"ctrl.saturation_v\" = 8.0\n",
    )
    .unwrap();
    path
}

#[test]
fn a_schedule_gives_the_same_bytes_from_hil_up_and_hil_run() {
    let dir = scratch("schedule");
    let config = schedule_file(&dir);
    let (up, run) = (dir.join("up"), dir.join("run"));
    let name = loop_name("schedule");
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--config",
        config.to_str().unwrap(),
        "--loop",
        &name,
        "--quiet",
        "--out",
        up.to_str().unwrap(),
    ]);
    hil_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--loop",
        &name,
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    let (a, b) = (
        std::fs::read(up.join("run.mcap")).unwrap(),
        std::fs::read(run.join("run.mcap")).unwrap(),
    );
    assert!(a == b, "hil up and hil run recorded different bytes");
    let rec = recording(&up.join("run.mcap"));
    let changes: Vec<_> = rec
        .parameters
        .iter()
        .map(|p| (p.tick, p.name.as_str(), p.old, p.new, p.source.as_str()))
        .collect();
    assert_eq!(
        changes,
        [
            (1500, "ref.offset_m", 0.0, 0.01, "schedule"),
            (1500, "ctrl.kp_1_s", 160.18, 220.0, "schedule"),
            (3000, "ctrl.kv_v_s_m", 243.45, 200.0, "schedule"),
            (3000, "ctrl.saturation_v", 10.0, 8.0, "schedule"),
        ]
    );
    let command = rec.channel("command").unwrap();
    let vir = command.column("vir_v").unwrap();
    assert!(
        vir[..3000].iter().any(|v| v.abs() == 10.0),
        "saturated at 10 V before"
    );
    assert!(
        vir[3001..].iter().all(|v| v.abs() <= 8.0),
        "at most 8 V after"
    );

    // Replayed through the same controller without the schedule: different from tick 1500.
    let plain = dir.join("plain.toml");
    std::fs::write(&plain, "[controller]\nkind = \"cascade\"\n").unwrap();
    let out = dir.join("replay");
    hil(&[
        "replay",
        up.join("run.mcap").to_str().unwrap(),
        "--config",
        plain.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let result: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("replay.json")).unwrap()).unwrap();
    assert_eq!(
        result["first_differing_tick"].as_u64(),
        Some(1500),
        "{result}"
    );
}

#[test]
fn a_bad_schedule_is_refused_before_any_process_starts() {
    let dir = scratch("schedule-bad");
    let config = dir.join("bad.toml");
    std::fs::write(
        &config,
        "[loop]\nticks = 1000\n[[schedule]]\ntick = 200\n\"ctrl.kp_1_s\" = -3.0\n",
    )
    .unwrap();
    let out = hil(&[
        "up",
        "--plant",
        "sim",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("[[schedule]] entry 1: kp_1_s = -3: outside 0 < kp_1_s ≤ 1000 1/s"),
        "{err}"
    );
    let out = hil(&["set", "--loop", "no-such-loop", "ctrl.kp_1_s=150"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no running loop `no-such-loop`"));
}
