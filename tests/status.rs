//! `hil status` looks into a running loop without holding it back.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hil_tests::*;

fn look(name: &str) -> Option<serde_json::Value> {
    let out = Command::new(bin("hil"))
        .args(["status", "--loop", name, "--json"])
        .output()
        .unwrap();
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).expect("status --json is JSON"))
}

#[test]
fn status_shows_a_running_real_time_loop_advancing_and_holds_nothing_back() {
    let dir = scratch("status");
    let name = loop_name("status");
    let up = Command::new(bin("hil"))
        .args([
            "up",
            "--plant",
            "sim",
            "--mode",
            "realtime",
            "--rate-hz",
            "1000",
            "--duration",
            "5",
            "--loop",
            &name,
            "--quiet",
            "--out",
        ])
        .arg(&dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The first look that sees the clock running.
    let until = Instant::now() + Duration::from_secs(15);
    let first = loop {
        if let Some(v) = look(&name)
            && v["clock"]["ticks"].as_u64().is_some_and(|t| t > 0)
        {
            break v;
        }
        assert!(
            Instant::now() < until,
            "hil status never saw loop {name} run"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    // The next look that hears the clock master. A look hears only the reports sent while it
    // listens (300 ms; `hil status` asks for no history), so whatever the second one hears
    // was sent after the first had ended: no wait in between is needed for it to be later.
    let until = Instant::now() + Duration::from_secs(15);
    let second = loop {
        let v = look(&name).expect("the loop still runs");
        if !v["clock"].is_null() {
            break v;
        }
        assert!(
            Instant::now() < until,
            "hil status heard no clock report of loop {name} again: {v}"
        );
    };
    println!("{}", serde_json::to_string_pretty(&second).unwrap());
    let ticks = |v: &serde_json::Value| v["clock"]["ticks"].as_u64().unwrap();
    assert!(ticks(&second) > ticks(&first), "{first}\n{second}");
    assert!(second["clock"]["ticks_per_s"].as_f64().unwrap() > 500.0);
    for node in ["plant", "ctrl", "refgen", "logger"] {
        let p = second["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["node"] == node)
            .unwrap_or_else(|| panic!("no {node} in {second}"));
        assert_eq!(p["alive"], true, "{p}");
        assert!(p["pid"].as_i64().unwrap() > 0);
        assert!(p["cpu_s"].as_f64().is_some(), "{p}");
    }
    let stream_of = |look: &serde_json::Value, name: &str| {
        look["streams"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["stream"] == name)
            .cloned()
            .unwrap_or_else(|| panic!("no {name} stream in {look}"))
    };
    // Every stream advances between the looks, at about the loop's rate.
    for name in ["sensor", "truth", "timing", "command", "reference"] {
        let (a, b) = (stream_of(&first, name), stream_of(&second, name));
        let sent = |s: &serde_json::Value| s["sent"].as_u64();
        assert!(sent(&b) > sent(&a), "{name}: {a} then {b}");
        // A look tells a rate once it saw two reports of the publisher, which a look held
        // off the cores on a busy machine may not: one of the two looks will.
        let rate = b["rate_hz"]
            .as_f64()
            .or(a["rate_hz"].as_f64())
            .unwrap_or_else(|| panic!("{name}: {a} then {b}"));
        assert!((500.0..2000.0).contains(&rate), "{name}: {b}");
    }
    let timing = &second["timing"];
    let wake = |q: &str| timing[format!("wake_late_{q}_us")].as_f64().unwrap_or(-1.0);
    assert!(
        0.0 < wake("p50") && wake("p50") <= wake("p99") && wake("p99") <= wake("max"),
        "{timing}"
    );
    assert!(
        timing["sensor_to_command_p50_us"].as_f64().unwrap_or(0.0) > 0.0,
        "{timing}"
    );
    for name in ["command", "reference"] {
        assert!(
            stream_of(&second, name)["backpressure_events"]
                .as_u64()
                .is_some()
        );
    }
    let stream = |name: &str| stream_of(&second, name);
    // The logger tells how full its buffers got: a few milliseconds of the loop per drain,
    // far from the size at which a publisher would wait.
    for name in ["sensor", "truth", "timing", "command", "reference"] {
        let s = stream(name);
        let logger = s["buffers"]
            .as_array()
            .and_then(|b| b.iter().find(|b| b["consumer"] == "logger"))
            .unwrap_or_else(|| panic!("{name}: no logger buffer in {s}"));
        assert_eq!(logger["capacity"], 8192, "{s}");
        let peak = logger["peak"].as_u64().unwrap();
        assert!((1..4096).contains(&peak), "{name}: {s}");
    }
    // Sensor: the plant publishes; controller, reference generator and logger subscribe.
    assert_eq!(stream("sensor")["publishers"], 1);
    assert_eq!(stream("sensor")["subscribers"], 3);
    assert_eq!(stream("command")["publishers"], 1);
    assert!(second["logger"]["ticks_written"].as_u64().unwrap() > 0);
    // Every loop of this user, this one among them.
    let all = Command::new(bin("hil"))
        .args(["status", "--json"])
        .output()
        .unwrap();
    let all: serde_json::Value = serde_json::from_slice(&all.stdout).unwrap();
    assert!(all[&name].as_array().is_some_and(|p| p.len() >= 4), "{all}");

    let result = up.wait_with_output().unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let s = summary(&dir);
    assert_eq!(s["ticks"], 5000);
    assert_eq!(s["lost"], 0, "looking held nothing back");
    // Once it has ended: one line, exit 2.
    let gone = Command::new(bin("hil"))
        .args(["status", "--loop", &name])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&gone.stderr);
    assert_eq!(gone.status.code(), Some(2), "{err}");
    assert!(err.contains("no running loop"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
