//! The viewer bridge and the recordings, read back by tools that others wrote.

use hil_tests::*;

/// A full-speed lockstep run with logger and bridge: both files hold every tick of every
/// signal, as Rerun's and MCAP's own readers see them.
#[test]
fn lockstep_run_records_every_tick_in_rrd_and_mcap() {
    let dir = scratch("viewer-lockstep");
    let name = loop_name("view");
    let out = dir.display().to_string();
    let rrd = dir.join("run.rrd");
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--mode",
        "lockstep",
        "--ticks",
        "20000",
        "--loop",
        &name,
        "--out",
        &out,
        "--rrd",
        rrd.to_str().unwrap(),
        "--quiet",
    ]);
    let s = summary(&dir);
    assert_eq!(s["lost"], 0);
    for stream in ["sensor", "truth", "command"] {
        assert_eq!(
            s["streams"][stream]["received"]["viewer"], 20000,
            "{stream}"
        );
    }
    // References run ahead of the loop; the ones past its end are not ticks.
    assert!(s["streams"]["reference"]["received"]["viewer"].as_u64() >= Some(20000));
    assert_eq!(s["rrd"], rrd.display().to_string());
    python_check(&dir.join("run.mcap"), 20000);
    let report = python_check_rrd(&rrd, 20000, &EMPS_ENTITIES);
    assert_eq!(
        report.matches("complete").count(),
        EMPS_ENTITIES.len(),
        "{report}"
    );
}

/// `hil convert` gives the same entities and rows as the live bridge.
#[test]
fn convert_writes_the_bridge_entities_from_a_recording() {
    let dir = scratch("viewer-convert");
    let out = dir.join("run").display().to_string();
    hil_ok(&[
        "run",
        "--ticks",
        "5000",
        "--scenario",
        "emps-pulses",
        "--out",
        &out,
        "--quiet",
    ]);
    let rrd = dir.join("converted.rrd");
    hil_ok(&[
        "convert",
        dir.join("run/run.mcap").to_str().unwrap(),
        rrd.to_str().unwrap(),
    ]);
    let mut entities = EMPS_ENTITIES.to_vec();
    entities.push("reference/input_disturbance_v");
    python_check_rrd(&rrd, 5000, &entities);
}

/// `hil plot` draws the standard views of a recording as PNG pictures.
#[test]
fn plot_draws_the_standard_views() {
    let dir = scratch("viewer-plot");
    let out = dir.join("run").display().to_string();
    hil_ok(&["run", "--ticks", "3000", "--out", &out, "--quiet"]);
    let pictures = dir.join("png");
    let listing = hil_ok(&[
        "plot",
        dir.join("run/run.mcap").to_str().unwrap(),
        "--out",
        pictures.to_str().unwrap(),
    ]);
    let files: Vec<String> = String::from_utf8_lossy(&listing.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    for view in ["reference-vs-measured", "tracking-error", "command"] {
        assert!(
            files.iter().any(|f| f.contains(view)),
            "{view} not drawn: {files:?}"
        );
    }
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{file} is not a PNG");
        assert!(
            bytes.len() > 10_000,
            "{file} is nearly empty ({} bytes)",
            bytes.len()
        );
    }
}

/// A viewer off this machine needs to be asked for.
#[test]
fn a_remote_viewer_is_refused_unless_allowed() {
    let out = hil(&[
        "up",
        "--plant",
        "sim",
        "--viewer",
        "rerun+http://10.1.2.3:9876/proxy",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("loopback"), "{err}");
}

/// Streaming live: a Rerun server (Rerun's own, from PyPI) on loopback receives every tick.
#[test]
fn a_live_viewer_receives_every_tick() {
    let dir = scratch("viewer-live");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let saved = dir.join("live.rrd");
    let mut server = std::process::Command::new("rerun");
    server
        .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
        .arg(&saved)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    // Tests started from a background job (`./scripts/test.sh &`, nohup) inherit SIGINT
    // ignored, and so would Rerun's server, which then never ends on the SIGINT below.
    // SAFETY: signal(2) is async-signal-safe; it only restores the default disposition.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut server, || {
            signal(2, 0);
            Ok(())
        });
    }
    let mut server = server
        .spawn()
        .expect("rerun from rerun-sdk (tests/requirements.txt)");
    let listening = (0..200).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    });
    assert!(listening, "the Rerun server did not start");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = dir.join("run").display().to_string();
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--ticks",
        "5000",
        "--loop",
        &loop_name("live"),
        "--out",
        &out,
        "--viewer",
        &url,
        "--quiet",
    ]);
    // The bridge flushed its stream to the server before `hil up` ended; the server writes
    // what it received to the file as it goes. Once the file holds every tick, nothing is left
    // for it to write.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !live_rrd_complete(&saved, 5000, &EMPS_ENTITIES).0 {
        assert!(
            std::time::Instant::now() < until,
            "Rerun's server never wrote every tick to {}",
            saved.display()
        );
    }
    // SAFETY: kill(2) on our own child: Rerun's server saves and ends on SIGINT.
    unsafe { kill(server.id() as i32, 2) };
    server.wait().unwrap();
    python_check_live_rrd(&saved, 5000, &EMPS_ENTITIES);
}

unsafe extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
    /// `handler` 0 is SIG_DFL.
    fn signal(sig: i32, handler: usize) -> usize;
}
