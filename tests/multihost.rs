//! Loops across hosts: each host its own network, IPC and mount namespace with a private
//! `/dev/shm` (`scripts/hosts.sh`), joined by a veth pair, so that every sample between them
//! goes through the gateways and the network. Root only; skipped otherwise.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use hil_tests::{Hosts, bin, hil_ok, loop_name, recording, repo_file, scratch, summary};

/// A loop file placing `target` and `desk` processes, over `protocol` (tcp or quic).
fn layout(
    dir: &Path,
    test: &str,
    loop_settings: &str,
    target: &str,
    desk: &str,
    protocol: &str,
) -> PathBuf {
    let tls = |host: &str| match protocol {
        "quic" => format!(
            "certificate = \"{d}/certs/{host}.pem\"\nprivate_key = \"{d}/certs/{host}.key\"\n",
            d = dir.display()
        ),
        _ => String::new(),
    };
    let ca = match protocol {
        "quic" => format!("ca = \"{}/certs/ca.pem\"\n", dir.display()),
        _ => String::new(),
    };
    let text = format!(
        "[loop]\nname = \"{}\"\n{loop_settings}\n\
         [hosts.target]\nendpoint = \"{protocol}/10.77.0.1:7447\"\nruns = [{target}]\n{}\
         [hosts.desk]\nendpoint = \"{protocol}/10.77.0.2:7447\"\nruns = [{desk}]\n{}\
         [gateway]\nattach_timeout_s = 30\n{ca}",
        loop_name(test),
        tls("target"),
        tls("desk"),
    );
    let path = dir.join("loop.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn certificates(dir: &Path, name: &str, hosts: &[&str]) {
    let out = Command::new(repo_file("scripts/certs.sh"))
        .arg(dir.join(name))
        .args(hosts)
        .output()
        .expect("run scripts/certs.sh");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `hil up --host HOST` on that host, its output captured.
fn up(hosts: &Hosts, host: &str, config: &Path, out: &Path, extra: &[&str]) -> Child {
    hosts
        .command(host, &bin("hil"))
        .args(["up", "--quiet", "--host", host, "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hil up")
}

fn finish(child: Child, host: &str) -> Output {
    let out = child.wait_with_output().expect("wait for hil up");
    eprintln!(
        "[{host}] {:?}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Waits for `child` at most `limit`; kills it and fails when it takes longer.
fn finish_within(mut child: Child, host: &str, limit: Duration) -> (Output, Duration) {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = finish(child, host);
            panic!("hil up on {host} still ran after {limit:?}: {out:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let took = start.elapsed();
    (finish(child, host), took)
}

fn local_run(config: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("local");
    hil_ok(&[
        "run",
        "--quiet",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    out.join("run.mcap")
}

/// Both hosts' `hil up`, the desk's started first; both must succeed.
fn run_both(hosts: &Hosts, config: &Path, dir: &Path) {
    let desk = up(hosts, "desk", config, &dir.join("desk"), &[]);
    let target = up(hosts, "target", config, &dir.join("target"), &[]);
    let target = finish(target, "target");
    let desk = finish(desk, "desk");
    assert!(target.status.success() && desk.status.success());
}

/// The real desk joins a target that is already waiting for it; both must succeed.
fn join_with_the_desk(hosts: &Hosts, target: Child, config: &Path, dir: &Path) {
    let desk = up(hosts, "desk", config, &dir.join("desk"), &[]);
    let target = finish(target, "target");
    let desk = finish(desk, "desk");
    assert!(target.status.success() && desk.status.success());
}

/// The recording made across hosts is the one `hil run` makes of the same file.
fn assert_same_as_hil_run(recorded: &Path, config: &Path, dir: &Path) {
    let local = local_run(config, dir);
    assert!(
        std::fs::read(recorded).unwrap() == std::fs::read(&local).unwrap(),
        "{} differs from the recording made in one process",
        recorded.display()
    );
}

macro_rules! hosts_or_skip {
    ($slot:expr) => {
        match Hosts::new($slot) {
            Some(h) => h,
            None => {
                eprintln!("skipped: multi-host tests need root (network namespaces)");
                return;
            }
        }
    };
}

#[test]
fn observers_on_another_host_record_the_bytes_a_local_logger_records() {
    let hosts = hosts_or_skip!(1);
    let dir = scratch("mh-observers");
    let config = layout(
        &dir,
        "mh-observers",
        "ticks = 3000",
        "\"plant\", \"ctrl\"",
        "\"logger\", \"viewer\", \"refgen\"",
        "tcp",
    );
    let rrd = dir.join("desk.rrd");
    let desk = up(
        &hosts,
        "desk",
        &config,
        &dir.join("desk"),
        &["--rrd", rrd.to_str().unwrap()],
    );
    let target = up(&hosts, "target", &config, &dir.join("target"), &[]);
    let target = finish(target, "target");
    let desk = finish(desk, "desk");
    assert!(target.status.success() && desk.status.success());
    assert_same_as_hil_run(&dir.join("desk/run.mcap"), &config, &dir);
    let s = summary(&dir.join("desk"));
    assert_eq!(s["lost"], 0, "{s}");
    assert_eq!(s["ticks"], 3000, "{s}");
    assert_eq!(s["streams"]["sensor"]["received"]["viewer"], 3000, "{s}");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 0);
    let t = summary(&dir.join("target"));
    assert_eq!(t["gateway"]["forwarded"]["sensor"], 3000, "{t}");
    assert_eq!(
        t["gateway"]["imported"]["reference"],
        s["gateway"]["forwarded"]["reference"]
    );
}

#[test]
fn a_controller_on_another_host_over_quic_is_bit_identical_to_hil_run() {
    let hosts = hosts_or_skip!(2);
    let dir = scratch("mh-remote-ctrl");
    certificates(&dir, "certs", &["target=10.77.0.1", "desk=10.77.0.2"]);
    let config = layout(
        &dir,
        "mh-remote-ctrl",
        "ticks = 3000",
        "\"plant\"",
        "\"ctrl\"",
        "quic",
    );
    run_both(&hosts, &config, &dir);
    // Commands computed on the other host are the ones computed in one process.
    assert_same_as_hil_run(&dir.join("target/run.mcap"), &config, &dir);
    let d = summary(&dir.join("desk"));
    assert_eq!(d["gateway"]["forwarded"]["command"], 3000, "{d}");
}

#[test]
fn a_peer_without_a_certificate_of_the_layouts_authority_can_neither_read_nor_publish() {
    let hosts = hosts_or_skip!(3);
    let dir = scratch("mh-rogue");
    certificates(&dir, "certs", &["target=10.77.0.1", "desk=10.77.0.2"]);
    // Another authority's certificate for the rogue, which claims to be the desk.
    certificates(&dir, "rogue", &["desk=10.77.1.3"]);
    let config = layout(
        &dir,
        "mh-rogue",
        "ticks = 3000",
        "\"plant\"",
        "\"ctrl\"",
        "quic",
    );
    let rogue_config = dir.join("rogue.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    let text = text
        .replace(
            &format!("{}/certs/desk", dir.display()),
            &format!("{}/rogue/desk", dir.display()),
        )
        .replace(
            &format!("{}/certs/ca.pem", dir.display()),
            &format!("{}/rogue/ca.pem", dir.display()),
        )
        .replace("attach_timeout_s = 30", "attach_timeout_s = 6");
    std::fs::write(&rogue_config, text).unwrap();
    // The rogue tries first: it would import the sensor stream and publish commands.
    let mut rogue = hosts
        .command("rogue", &bin("hil-gateway"))
        .args(["--host", "desk", "--config"])
        .arg(&rogue_config)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // It is trying once its QUIC endpoint has a socket on its host (nothing else there uses
    // UDP); it goes on knocking for its attach timeout, 6 s, while the target starts.
    let start = Instant::now();
    while hosts.udp_sockets("rogue") == 0 {
        assert!(
            rogue.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(10),
            "the rogue's gateway never tried to connect"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("[rogue] knocking {:?} after its start", start.elapsed());
    let target = up(&hosts, "target", &config, &dir.join("target"), &[]);
    let rogue = rogue.wait_with_output().unwrap();
    let rogue_line = String::from_utf8_lossy(&rogue.stderr);
    eprintln!("[rogue] {rogue_line}");
    assert!(!rogue.status.success());
    assert!(
        rogue_line.contains("cannot open the link of host `desk`"),
        "{rogue_line}"
    );
    // Meanwhile the loop waited for its real desk, and runs untouched once it comes.
    join_with_the_desk(&hosts, target, &config, &dir);
    assert_same_as_hil_run(&dir.join("target/run.mcap"), &config, &dir);
}

#[test]
fn a_kilohertz_loop_with_its_controller_on_another_host_reports_the_round_trip() {
    let hosts = hosts_or_skip!(4);
    let dir = scratch("mh-realtime");
    let config = layout(
        &dir,
        "mh-realtime",
        "mode = \"realtime\"\nduration_s = 3.0\nrate_hz = 1000",
        "\"plant\", \"logger\"",
        "\"ctrl\"",
        "tcp",
    );
    run_both(&hosts, &config, &dir);
    let s = summary(&dir.join("target"));
    eprintln!(
        "cross-host round trip (sensor k → command k): p50 {} µs, p99 {} µs, max {} µs; {} misses of {} ticks",
        s["sensor_to_command_ns"]["p50_ns"].as_u64().unwrap() / 1000,
        s["sensor_to_command_ns"]["p99_ns"].as_u64().unwrap() / 1000,
        s["sensor_to_command_ns"]["max_ns"].as_u64().unwrap() / 1000,
        s["deadline_misses"],
        s["ticks"]
    );
    assert_eq!(s["ticks"], 3000, "{s}");
    assert_eq!(s["lost"], 0, "{s}");
    let answered = s["sensor_to_command_ns"]["count"].as_u64().unwrap();
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert_eq!(
        answered + misses,
        3000,
        "every tick is answered in time or counted missed"
    );
    assert!(s["sensor_to_command_ns"]["p50_ns"].as_u64().unwrap() > 0);
    // The timing stream says per tick how long the command took across the hosts.
    let rec = recording(&dir.join("target/run.mcap"));
    let timing = rec.channel("timing").expect("timing stream");
    assert_eq!(timing.ticks.len(), 3000);
    let latency = timing.column("latency_us").unwrap();
    let missed = timing.column("deadline_missed").unwrap();
    assert_eq!(missed.iter().filter(|m| **m > 0.0).count() as u64, misses);
    assert!(
        latency
            .iter()
            .zip(missed)
            .all(|(l, m)| *m > 0.0 || *l > 0.0)
    );
}

/// Starts a long real-time loop with its recorder on the desk, lets it run, breaks it with
/// `fault`, and returns both hosts' output and how long the target took to end.
fn broken_loop(
    hosts: &Hosts,
    dir: &Path,
    test: &str,
    fault: impl FnOnce(),
) -> (Output, Output, Duration) {
    let config = layout(
        dir,
        test,
        "mode = \"realtime\"\nduration_s = 60.0\nrate_hz = 1000",
        "\"plant\", \"ctrl\"",
        "\"logger\", \"refgen\"",
        "tcp",
    );
    let desk = up(hosts, "desk", &config, &dir.join("desk"), &[]);
    let target = up(hosts, "target", &config, &dir.join("target"), &[]);
    // Running: the desk's recording grows.
    let mcap = dir.join("desk/run.mcap");
    let start = Instant::now();
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 200_000 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the loop never ran"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    fault();
    let (target, took) = finish_within(target, "target", Duration::from_secs(15));
    let (desk, _) = finish_within(desk, "desk", Duration::from_secs(15));
    (target, desk, took)
}

fn assert_recording_complete_up_to_the_fault(mcap: &Path, why: &str) {
    let rec = recording(mcap);
    let sensor = rec.channel("sensor").unwrap();
    let (gaps, repeats) = sensor.gaps_and_repeats();
    assert!(
        gaps.is_empty() && repeats == 0,
        "gaps {gaps:?}, repeats {repeats}"
    );
    assert!(sensor.ticks.len() > 100);
    let end = &rec.metadata["hil.end"];
    assert!(end.values().any(|v| v.contains(why)), "hil.end {end:?}");
}

#[test]
fn a_link_that_goes_down_ends_the_loop_within_the_lease_naming_the_link() {
    let hosts = hosts_or_skip!(5);
    let dir = scratch("mh-link-down");
    let (target, desk, took) = broken_loop(&hosts, &dir, "mh-link-down", || hosts.link(false));
    let target_err = String::from_utf8_lossy(&target.stderr);
    let desk_err = String::from_utf8_lossy(&desk.stderr);
    assert!(!target.status.success() && !desk.status.success());
    assert!(
        target_err.contains("lost the link to host `desk` (tcp/10.77.0.2:7447)"),
        "{target_err}"
    );
    assert!(
        desk_err.contains("lost the link to host `target` (tcp/10.77.0.1:7447)"),
        "{desk_err}"
    );
    // The lease is 1 s; the rest is ending the processes in order.
    assert!(
        took < Duration::from_secs(8),
        "the loop took {took:?} to end"
    );
    assert_recording_complete_up_to_the_fault(
        &dir.join("desk/run.mcap"),
        "lost the link to host `target`",
    );
}

#[test]
fn a_killed_gateway_ends_the_loop_on_both_hosts() {
    let hosts = hosts_or_skip!(6);
    let dir = scratch("mh-gateway-killed");
    let (target, desk, took) = broken_loop(&hosts, &dir, "mh-gateway-killed", || {
        let pattern = format!("hil-gateway --config {}/desk/loop.toml", dir.display());
        let killed = Command::new("pkill")
            .args(["-KILL", "-f", &pattern])
            .status()
            .unwrap();
        assert!(killed.success(), "no desk gateway to kill");
    });
    let target_err = String::from_utf8_lossy(&target.stderr);
    let desk_err = String::from_utf8_lossy(&desk.stderr);
    assert!(!target.status.success() && !desk.status.success());
    assert!(
        target_err.contains("lost the link to host `desk`"),
        "{target_err}"
    );
    assert!(desk_err.contains("hil-gateway"), "{desk_err}");
    assert!(
        took < Duration::from_secs(8),
        "the loop took {took:?} to end"
    );
    // The desk's recorder saw its gateway die and finished what it had.
    let rec = recording(&dir.join("desk/run.mcap"));
    let (gaps, repeats) = rec.channel("sensor").unwrap().gaps_and_repeats();
    assert!(gaps.is_empty() && repeats == 0);
}

#[test]
fn a_layout_needs_its_host_named_and_a_one_host_loop_refuses_one() {
    let dir = scratch("mh-cli");
    let config = layout(&dir, "mh-cli", "ticks = 10", "\"plant\"", "\"ctrl\"", "tcp");
    let config = config.to_str().unwrap();
    for (args, wanted) in [
        (
            vec!["up", "--config", config],
            "the loop runs on hosts desk, target: say which one this is with --host NAME",
        ),
        (
            vec!["up", "--config", config, "--host", "lab"],
            "no host `lab` in [hosts] (it has desk, target)",
        ),
        (
            vec!["up", "--ticks", "10", "--host", "desk"],
            "--host desk: the loop has no [hosts.<name>] layout",
        ),
    ] {
        let out = hil_tests::hil(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(wanted), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}

#[test]
fn a_certificate_of_the_authority_for_a_machine_outside_the_layout_gets_nothing() {
    let hosts = hosts_or_skip!(7);
    let dir = scratch("mh-stranger");
    // The layout's own authority signs a certificate for a machine the layout does not name:
    // its session is let in, and access control gives it nothing of the loop.
    certificates(
        &dir,
        "certs",
        &["target=10.77.0.1", "desk=10.77.0.2", "stranger=10.77.1.3"],
    );
    let config = layout(
        &dir,
        "mh-stranger",
        "ticks = 3000",
        "\"plant\"",
        "\"ctrl\"",
        "quic",
    );
    let stranger_config = dir.join("stranger.toml");
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace(
            &format!("{}/certs/desk.", dir.display()),
            &format!("{}/certs/stranger.", dir.display()),
        )
        .replace("attach_timeout_s = 30", "attach_timeout_s = 6");
    std::fs::write(&stranger_config, text).unwrap();
    let target = up(&hosts, "target", &config, &dir.join("target"), &[]);
    // It runs the desk's part whole (a controller and its gateway), so that only the access
    // control stands between it and the loop.
    let stranger = hosts
        .command("rogue", &bin("hil"))
        .args(["up", "--quiet", "--host", "desk", "--config"])
        .arg(&stranger_config)
        .arg("--out")
        .arg(dir.join("stranger"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
        .wait_with_output()
        .unwrap();
    let line = String::from_utf8_lossy(&stranger.stderr);
    eprintln!("[stranger] {line}");
    assert!(!stranger.status.success());
    assert!(line.contains("did not get ready"), "{line}");
    join_with_the_desk(&hosts, target, &config, &dir);
    assert_same_as_hil_run(&dir.join("target/run.mcap"), &config, &dir);
}

#[test]
fn hosts_started_with_different_plans_refuse_each_other_before_the_loop_starts() {
    let hosts = hosts_or_skip!(8);
    let dir = scratch("mh-other-plan");
    let config = layout(
        &dir,
        "mh-other-plan",
        "ticks = 3000",
        "\"plant\"",
        "\"ctrl\"",
        "tcp",
    );
    let desk = up(
        &hosts,
        "desk",
        &config,
        &dir.join("desk"),
        &["--ticks", "2000"],
    );
    let target = up(&hosts, "target", &config, &dir.join("target"), &[]);
    let (target, _) = finish_within(target, "target", Duration::from_secs(20));
    let (desk, _) = finish_within(desk, "desk", Duration::from_secs(20));
    for (host, out) in [("target", &target), ("desk", &desk)] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{host}");
        assert!(
            err.contains("resolved another plan of this loop"),
            "{host}: {err}"
        );
    }
    // Nothing ran: no tick was recorded.
    assert!(
        !dir.join("target/run.mcap").exists()
            || recording(&dir.join("target/run.mcap"))
                .channel("sensor")
                .is_none_or(|c| c.ticks.is_empty())
    );
}
