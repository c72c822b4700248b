//! The `hil-ctrl` binary keeps the command-line contract of every process.

hil_runtime::process_cli_tests!(env!("CARGO_BIN_EXE_hil-ctrl"));
