//! The sample contract between the processes of a loop, and the iceoryx2 plumbing that carries it.
//!
//! Every process of a loop (plant, controller, reference generator, logger, bridges) depends on
//! this crate and on nothing else to talk to its peers. A sample is a tick, the tick's time and a
//! fixed-size vector of named signals; what the names are is declared by the model that produces
//! the stream (see [`layout`]), so the bytes on the wire never change shape between rigs.

pub mod assembly;
pub mod clock;
pub mod consumer;
pub mod host_load;
pub mod ipc;
pub mod layout;
pub mod master;
pub mod parameters;
pub mod report;
pub mod sample;
pub mod settings;
pub mod stats;
pub mod stop;
pub mod tunable;
pub mod waveform;

pub use layout::Layout;
pub use sample::{
    CONTRACT_VERSION, CommandSample, EndFault, Frame, FrameError, HostName, MAX_SIGNALS,
    ReferenceSample, Role, SensorSample, StatusSample, Stream, TimingSample, TruthSample,
};
pub use settings::{LoopSettings, Mode};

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
