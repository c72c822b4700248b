//! The runtime of a loop's processes, above the plan: the clock master's tick (`master`, shared
//! by the simulated plant and the drive bridge, its setup made from the plan), a model in the
//! plant's place on the process's clock (`model`: the rig's simulation or the user's), the recorders'
//! drain loop (`consumer`), process reports and the status stream's progress (`report`),
//! latency statistics (`stats`), the host's load beside the misses (`host_load`), the step of
//! each owner of a tick (`step`: the controller's and the reference generator's, with their
//! parameter changes through `tuning`), and the edge every binary shares (`cli`: one line and
//! exit code 2 for bad input, the clock master's flags).

pub mod cli;
pub mod consumer;
pub mod host_load;
pub mod master;
pub mod model;
pub mod report;
pub mod stats;
pub mod step;
pub mod tuning;

/// The command-line contract every process binary keeps, as tests: `--help` lists the shared
/// loop flags, and bad configuration exits with code 2 and one line. Each process crate invokes
/// it in its own `tests/cli.rs`, which also makes `cargo test` build that binary.
#[macro_export]
macro_rules! process_cli_tests {
    ($binary:expr) => {
        #[test]
        fn help_lists_the_loop_flags() {
            let out = std::process::Command::new($binary)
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
            let out = std::process::Command::new($binary)
                .args(["--rate-hz=-5"])
                .output()
                .unwrap();
            assert_eq!(out.status.code(), Some(2));
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(err.lines().count(), 1, "{err}");
            assert!(err.contains("rate_hz"), "{err}");
        }
    };
}
