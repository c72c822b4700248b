//! `hil-bench`, which `hil bench` runs: its options, and one line for bad input.

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hil-bench"))
        .args(args)
        .output()
        .expect("hil-bench runs")
}

#[test]
fn the_help_lists_the_bench_s_options_and_hides_the_echo_peer() {
    let out = bench(&["--help"]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--quick", "--json", "--out"] {
        assert!(help.contains(flag), "{flag} missing:\n{help}");
    }
    assert!(!help.contains("bench-peer"), "{help}");
}

#[test]
fn an_unknown_option_exits_with_code_2_and_one_line() {
    let out = bench(&["--fastest"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--fastest"), "{err}");
}
