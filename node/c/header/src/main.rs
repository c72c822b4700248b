//! Writes what cbindgen makes of the C ABI's source (`node/c/src/lib.rs`) to stdout.

fn main() -> std::process::ExitCode {
    let crate_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let config = match cbindgen::Config::from_file(format!("{crate_dir}/cbindgen.toml")) {
        Ok(config) => config,
        Err(e) => {
            eprintln!("hil-node-c-header: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
    {
        Ok(bindings) => {
            bindings.write(std::io::stdout());
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hil-node-c-header: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
