//! Bad input gets exit code 2 and one line naming what is at fault.

use hil_tests::*;

fn fails_with(args: &[&str], needle: &str) {
    let out = hil(args);
    assert_eq!(out.status.code(), Some(2), "hil {}", args.join(" "));
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {err}");
    assert!(lines[0].contains(needle), "`{needle}` not in: {err}");
}

#[test]
fn unknown_names_are_refused() {
    fails_with(&["run", "--rig", "nope"], "nope");
    fails_with(&["run", "--controller", "nope"], "nope");
    fails_with(&["run", "--scenario", "nope"], "nope");
    fails_with(&["up", "--plant", "bridge"], "--plant bridge");
}

#[test]
fn out_of_range_settings_are_refused() {
    fails_with(&["run", "--rate-hz", "0"], "rate_hz");
    fails_with(&["run", "--loop", "has space"], "loop.name");
    fails_with(&["run", "--ticks", "0"], "ticks");
}

#[test]
fn config_errors_name_file_and_line() {
    let dir = scratch("cli-config");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[loop]\nrate_hz = 1000\n\n[rig]\nkind = \"emps\"\nmass_kg = -3\n",
    )
    .unwrap();
    fails_with(&["run", "--config", bad.to_str().unwrap()], "mass_kg");
    std::fs::write(&bad, "[loop]\nrate_hz = \"fast\"\n").unwrap();
    fails_with(&["run", "--config", bad.to_str().unwrap()], "bad.toml:2:");
    std::fs::write(&bad, "[loop\n").unwrap();
    fails_with(&["run", "--config", bad.to_str().unwrap()], "bad.toml:1:");
    let missing = dir.join("missing.toml");
    fails_with(
        &["run", "--config", missing.to_str().unwrap()],
        "missing.toml",
    );
}

#[test]
fn replay_data_errors_name_file_line_and_column() {
    let dir = scratch("cli-csv");
    let csv = dir.join("ref.csv");
    let config = dir.join("loop.toml");
    let write_config = || {
        std::fs::write(
            &config,
            format!(
                "[scenario]\nkind = \"replay\"\nfile = \"{}\"\n",
                csv.display()
            ),
        )
        .unwrap()
    };
    write_config();
    std::fs::write(&csv, "t_s,qg_m\n0,0\n0.001,x\n").unwrap();
    fails_with(
        &["run", "--config", config.to_str().unwrap()],
        "ref.csv:3: column `qg_m`",
    );
    std::fs::write(&csv, "t_s,other\n0,0\n").unwrap();
    fails_with(
        &["run", "--config", config.to_str().unwrap()],
        "no column `qg_m`",
    );
    std::fs::write(&csv, "t_s,qg_m\n0,0\n0.002,0\n0.001,0\n").unwrap();
    fails_with(&["run", "--config", config.to_str().unwrap()], "ref.csv:4:");
    std::fs::write(&csv, "").unwrap();
    fails_with(&["run", "--config", config.to_str().unwrap()], "ref.csv");
}

#[test]
fn a_truncated_recording_is_reported() {
    let dir = scratch("cli-mcap");
    let out = dir.join("run").display().to_string();
    hil_ok(&["run", "--ticks", "2000", "--out", &out, "--quiet"]);
    let bytes = std::fs::read(dir.join("run/run.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    fails_with(&["mcap", "info", cut.to_str().unwrap()], "cut.mcap");
}

/// The loop's binaries alone, as install.sh links them before it builds the rest in the
/// background: a plain loop runs; one that needs the viewer bridge or the drive bridge says in
/// one line what is missing and how to get it — waiting for the background part while it runs,
/// running the install when none does — and starts nothing.
#[test]
fn a_loop_runs_before_the_install_has_finished_and_one_that_needs_more_says_how_to_get_it() {
    let dir = scratch("no-bridge");
    // Laid out like install.sh's build directory: binaries in release/, its state beside.
    let release = dir.join("release");
    std::fs::create_dir_all(&release).unwrap();
    for binary in ["hil", "hil-plant", "hil-ctrl", "hil-refgen", "hil-logger"] {
        let target = release.join(binary);
        if std::fs::hard_link(bin(binary), &target).is_err() {
            std::fs::copy(bin(binary), &target).unwrap();
        }
    }
    let hil = |args: &[&str]| {
        std::process::Command::new(release.join("hil"))
            .args(args)
            .env("PATH", "/usr/bin:/bin")
            .output()
            .unwrap()
    };
    let refused = |args: &[&str], says: &str| {
        let out = hil(args);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(says), "{err}");
    };
    let rrd = dir.join("run.rrd");
    let rrd_out = dir.join("with-rrd");
    let with_rrd = [
        "up",
        "--plant",
        "sim",
        "--ticks",
        "500",
        "--rrd",
        rrd.to_str().unwrap(),
        "--out",
        rrd_out.to_str().unwrap(),
    ];
    refused(
        &with_rrd,
        "--rrd needs hil-viewer-bridge, which is not built yet: run ./scripts/install.sh",
    );
    std::fs::write(dir.join("hil-install.status"), "running\n").unwrap();
    refused(
        &with_rrd,
        &format!(
            "--rrd needs hil-viewer-bridge, which the install is still building in the background (log: {}); ./scripts/install.sh --wait waits for it",
            dir.join("hil-install.log").display()
        ),
    );
    refused(
        &[
            "up",
            "--plant",
            "bridge",
            "--drive",
            "udp://127.0.0.1:9",
            "--out",
            dir.join("with-drive").to_str().unwrap(),
        ],
        "a drive in the plant's place needs hil-drive-bridge, which the install is still building",
    );
    assert!(!rrd.exists(), "nothing started");
    let name = loop_name("no-bridge");
    let out = hil(&[
        "up",
        "--plant",
        "sim",
        "--ticks",
        "500",
        "--loop",
        &name,
        "--quiet",
        "--out",
        dir.join("plain").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&dir.join("plain"))["ticks"], 500);
}
