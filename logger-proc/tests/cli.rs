//! The `hil-logger` binary: documented flags, and bad input refused with exit code 2.

use std::process::Command;

#[test]
fn help_lists_the_loop_flags() {
    let out = Command::new(env!("CARGO_BIN_EXE_hil-logger"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--loop",
        "--config",
        "--mode",
        "--rate-hz",
        "--rig",
        "--scenario",
        "--report",
    ] {
        assert!(help.contains(flag), "{flag} missing from --help:\n{help}");
    }
}

#[test]
fn bad_configuration_exits_with_code_2_and_one_line() {
    let out = Command::new(env!("CARGO_BIN_EXE_hil-logger"))
        .args(["--rate-hz=-5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("rate_hz"), "{err}");
}
