//! The `hil` command's help names its subcommands and their main flags. (Its behaviour is
//! tested end to end in `tests/`; this file also makes `cargo test` build the binary.)

use std::collections::BTreeSet;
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

/// The subcommands a help lists: the first word of each line of its `Commands:` section
/// (a description that wraps goes on at a deeper indent).
fn listed(help: &str) -> BTreeSet<String> {
    let section = help
        .split("Commands:\n")
        .nth(1)
        .unwrap_or_else(|| panic!("no Commands: section in\n{help}"));
    section
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.strip_prefix("  "))
        .filter(|l| !l.starts_with(' '))
        .map(|l| l.split_whitespace().next().unwrap_or_default().to_string())
        .collect()
}

/// The subcommands `enum NAME` of hil/src/main.rs defines, as clap names them (a variant's
/// name in kebab-case, or its `#[command(name = "...")]`), without the hidden ones, plus the
/// `help` clap adds.
fn defined(enum_name: &str) -> BTreeSet<String> {
    let source = include_str!("../src/main.rs");
    let body = source
        .split(&format!("enum {enum_name} {{\n"))
        .nth(1)
        .unwrap_or_else(|| panic!("no enum {enum_name} in hil/src/main.rs"));
    let body = &body[..body.find("\n}\n").expect("the enum's end")];
    let mut out = BTreeSet::from(["help".to_string()]);
    let (mut hidden, mut renamed) = (false, None);
    for line in body.lines() {
        // Variants and their attributes are indented once; their fields deeper.
        let Some(item) = line.strip_prefix("    ").filter(|l| !l.starts_with(' ')) else {
            continue;
        };
        if let Some(attribute) = item.strip_prefix("#[command(") {
            hidden |= attribute.contains("hide = true");
            if let Some(name) = attribute.split("name = \"").nth(1) {
                renamed = name.split('"').next().map(str::to_string);
            }
        } else if item.starts_with(|c: char| c.is_ascii_uppercase()) {
            let variant: String = item
                .chars()
                .take_while(char::is_ascii_alphanumeric)
                .collect();
            let kebab = variant
                .chars()
                .enumerate()
                .flat_map(|(i, c)| {
                    let dash = (i > 0 && c.is_ascii_uppercase()).then_some('-');
                    dash.into_iter()
                        .chain(std::iter::once(c.to_ascii_lowercase()))
                })
                .collect();
            if !hidden {
                out.insert(renamed.take().unwrap_or(kebab));
            }
            (hidden, renamed) = (false, None);
        }
    }
    out
}

/// The help lists exactly the subcommands the CLI defines (one the help left out, or one it
/// shows that the CLI does not define, fails here), and each has its own help.
#[test]
fn every_subcommand_has_help() {
    let top = help(&[]);
    let commands = defined("Commands");
    assert!(commands.len() > 1, "no variant read from enum Commands");
    assert_eq!(listed(&top), commands, "{top}");
    let mcap = help(&["mcap"]);
    let mcap_commands = defined("McapCommands");
    assert!(
        mcap_commands.len() > 1,
        "no variant read from enum McapCommands"
    );
    assert_eq!(listed(&mcap), mcap_commands, "{mcap}");
    for (parent, subs) in [("", &commands), ("mcap", &mcap_commands)] {
        for sub in subs.iter().filter(|s| *s != "help") {
            let args: Vec<&str> = [parent, sub.as_str()]
                .into_iter()
                .filter(|a| !a.is_empty())
                .collect();
            let usage = format!("Usage: hil {}", args.join(" "));
            let text = help(&args);
            assert!(text.contains(&usage), "no `{usage}` in\n{text}");
        }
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
