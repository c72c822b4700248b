//! `hil-lab`, which `hil ident`, `hil experiment`, `hil export-fmu` and `hil plot` run: its commands, and one line
//! naming the thing at fault for bad input.

use std::process::Command;

fn lab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hil-lab"))
        .args(args)
        .output()
        .expect("hil-lab runs")
}

/// The subcommands the help lists, parsed from its `Commands:` section.
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn the_help_lists_exactly_the_lab_s_commands() {
    let out = lab(&["--help"]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        subcommands(&help),
        ["experiment", "ident", "export-fmu", "plot", "help"],
        "{help}"
    );
}

#[test]
fn a_recording_that_is_not_there_is_named_in_one_line() {
    let out = lab(&[
        "plot",
        "/nonexistent/run.mcap",
        "--out",
        "/tmp/hil-lab-plot",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("/nonexistent/run.mcap"), "{err}");
}

#[test]
fn an_export_without_its_file_or_of_no_rig_is_named_in_one_line() {
    for (args, says) in [
        (vec!["export-fmu", "--rig", "emps"], "--out <FILE>"),
        (
            vec![
                "export-fmu",
                "--rig",
                "nope",
                "--out",
                "/tmp/hil-lab-nope.fmu",
            ],
            "unknown variant `nope`",
        ),
    ] {
        let out = lab(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(says), "{err}");
    }
}
