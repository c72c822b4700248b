//! The `hil` command's help names its subcommands and their main flags. (Its behaviour is
//! tested end to end in `tests/`; this file also makes `cargo test` build the binary.)

use std::process::Command;

fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_hil"))
        .args(args)
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success(), "hil {args:?} --help");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn every_subcommand_has_help() {
    let top = help(&[]);
    for sub in ["up", "run", "mcap", "convert", "plot"] {
        assert!(top.contains(sub), "{sub} missing:\n{top}");
    }
    let up = help(&["up"]);
    for flag in [
        "--plant",
        "--mode",
        "--ticks",
        "--duration",
        "--mcap",
        "--rrd",
        "--viewer",
        "--summary",
        "--quiet",
    ] {
        assert!(
            up.contains(flag),
            "{flag} missing from hil up --help:\n{up}"
        );
    }
    assert!(help(&["mcap", "info"]).contains("--json"));
}

#[test]
fn a_usage_error_is_one_line_and_exit_code_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_hil"))
        .args(["up", "--no-such-flag"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
}
