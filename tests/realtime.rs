//! Real-time mode: the plant paces ticks on the monotonic clock. These tests assert what the
//! loop reports and records, never how fast this machine happens to be.

use hil_tests::*;

/// 1 kHz for 2 s: every tick runs, every deadline miss is counted in the summary and
/// recorded on the timing stream, and the lateness percentiles cover every tick.
#[test]
fn one_kilohertz_for_two_seconds_reports_misses_and_lateness() {
    let dir = scratch("realtime-1k");
    let name = loop_name("rt");
    let out = dir.display().to_string();
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--mode",
        "realtime",
        "--rate-hz",
        "1000",
        "--duration",
        "2",
        "--loop",
        &name,
        "--out",
        &out,
    ]);
    let s = summary(&dir);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ticks"], 2000);
    assert_eq!(s["lost"], 0);
    let wall = s["wall_s"].as_f64().unwrap();
    assert!(wall > 1.99, "2000 ticks at 1 kHz took only {wall} s");
    // Tick 0 is the start-up tick; the clock paces ticks 1..1999.
    let lateness = &s["wake_lateness_ns"];
    assert_eq!(lateness["count"], 1999, "{lateness}");
    // Percentiles of those ticks: in order, up to the latest one.
    let at = |p: &str| {
        lateness[p]
            .as_u64()
            .unwrap_or_else(|| panic!("{p} missing: {lateness}"))
    };
    assert!(
        at("p50_ns") <= at("p99_ns")
            && at("p99_ns") <= at("p999_ns")
            && at("p999_ns") <= at("p9999_ns")
            && at("p9999_ns") <= at("max_ns"),
        "{lateness}"
    );
    let latency = &s["sensor_to_command_ns"];
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert_eq!(
        latency["count"].as_u64().unwrap() + misses,
        2000,
        "{latency}"
    );

    // Each miss is set beside the host's steal, and each process says what it cost.
    let stolen = s["misses_steal"]
        .as_u64()
        .expect("misses_steal in real time");
    assert!(stolen <= misses, "{stolen} of {misses} misses");
    assert!(s["host_steal_ms"].as_u64().is_some(), "{s}");
    for role in ["plant", "ctrl", "refgen", "logger"] {
        let p = &s["processes"][role];
        assert!(p["pid"].as_u64().unwrap() > 0, "{role}: {p}");
        assert!(p["involuntary_switches"].as_u64().is_some(), "{role}: {p}");
    }
    assert!(s["processes"]["plant"]["cpu_s"].as_f64().unwrap() > 0.0);
    assert!(
        s["processes"]["plant"]["voluntary_switches"]
            .as_u64()
            .unwrap()
            > 0
    );

    let rec = recording(&dir.join("run.mcap"));
    let timing = rec.channel("timing").expect("timing channel");
    assert_eq!(timing.ticks.len(), 2000);
    let missed = timing.column("deadline_missed").unwrap();
    let recorded_misses = missed.iter().filter(|&&m| m == 1.0).count() as u64;
    assert_eq!(recorded_misses, misses, "every miss is recorded");
    // With SCHED_FIFO, a miss whose tick woke the plant more than half the 800 µs budget late
    // is the host's, and the recording shows which ticks those were.
    let loop_own = s["misses_loop"].as_u64().unwrap();
    assert!(loop_own <= misses);
    if let Some(held_off) = s["misses_held_off"].as_u64() {
        let woke = timing.column("wake_late_us").unwrap();
        let recorded_held_off = missed
            .iter()
            .zip(woke)
            .filter(|&(&m, &w)| m == 1.0 && w > 400.0)
            .count() as u64;
        assert_eq!(held_off, recorded_held_off);
        assert!(loop_own + held_off + stolen >= misses, "{s}");
    }
    // A held tick applies the last command that arrived in time (-1: none yet, zero input).
    let applied = timing.column("applied_command_tick").unwrap();
    for (k, (&m, &a)) in missed.iter().zip(applied).enumerate() {
        if m == 1.0 {
            assert!(
                a < k as f64 && a >= -1.0,
                "tick {k} held command of tick {a}"
            );
        } else {
            assert_eq!(a, k as f64);
        }
    }
    println!(
        "real-time 1 kHz, 2 s: {misses} misses; wake-up lateness p50 {} ns, p99 {} ns, max {} ns",
        lateness["p50_ns"], lateness["p99_ns"], lateness["max_ns"]
    );
}

/// Ctrl-C at `hil up` ends the loop on a tick boundary: exit 0, and a recording in which every
/// stream holds the same whole ticks.
#[test]
fn interrupt_stops_on_a_tick_boundary_with_a_complete_recording() {
    let dir = scratch("realtime-sigint");
    let name = loop_name("sigint");
    let out = dir.display().to_string();
    let mut child = std::process::Command::new(bin("hil"))
        .args([
            "up",
            "--plant",
            "sim",
            "--mode",
            "realtime",
            "--duration",
            "30",
        ])
        .args(["--loop", &name, "--out", &out, "--quiet"])
        .spawn()
        .expect("start hil up");
    wait_for_tick(&name, 200);
    // SAFETY: kill(2) on our own child.
    unsafe { libc_kill(child.id() as i32, 2) };
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let s = summary(&dir);
    assert_eq!(s["stopped_by_signal"], true);
    let ticks = s["ticks"].as_u64().unwrap();
    assert!(ticks > 100 && ticks < 30_000, "{ticks} ticks");
    assert_eq!(s["lost"], 0);
    let rec = recording(&dir.join("run.mcap"));
    assert!(rec.has_summary);
    for channel in &rec.channels {
        assert_eq!(
            channel.ticks,
            (0..ticks).collect::<Vec<_>>(),
            "{}",
            channel.topic
        );
    }
}

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}
