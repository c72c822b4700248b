//! What every binary of the product shares at its edge: one line and exit code 2 for bad
//! input, clap's usage errors in the same form, loopback-only network peers, and the flags of
//! the loop's clock master.

use std::path::PathBuf;

use hil_transport::WaitPolicy;

/// An error caused by what the user gave (flags, files, data): binaries exit with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

impl BadInput {
    pub fn from_display(e: impl std::fmt::Display) -> Self {
        BadInput(e.to_string())
    }
}

/// How every binary of the product ends: on an error, one line `program: error: cause: …` on
/// stderr and exit code 2 for bad input, 1 for anything else.
pub fn exit_with(
    program: &str,
    error: Option<&(dyn std::error::Error + 'static)>,
) -> std::process::ExitCode {
    let Some(error) = error else {
        return std::process::ExitCode::SUCCESS;
    };
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        line.push_str(": ");
        line.push_str(&e.to_string());
        cause = e.source();
    }
    eprintln!("{program}: {line}");
    std::process::ExitCode::from(exit_code_for(error))
}

/// Exit code for an error chain: 2 when the user's input is at fault, 1 otherwise.
pub fn exit_code_for(error: &(dyn std::error::Error + 'static)) -> u8 {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(error);
    while let Some(e) = cause {
        if e.is::<BadInput>() {
            return 2;
        }
        cause = e.source();
    }
    1
}

/// Parses the command line. Help and version print as usual; a usage error becomes one line
/// (clap's first) and exit code 2, like every other bad input.
pub fn parse_cli<T: clap::Parser>() -> T {
    match T::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            let text = e.render().to_string();
            // The error's first paragraph as one line: "… not provided:" lists what on the
            // lines below it.
            let first: Vec<&str> = text
                .lines()
                .take_while(|l| !l.trim().is_empty())
                .map(str::trim)
                .collect();
            let first = if first.is_empty() {
                "invalid arguments".to_string()
            } else {
                first.join(" ")
            };
            let bin = std::env::args()
                .next()
                .and_then(|a| {
                    std::path::Path::new(&a)
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                })
                .unwrap_or_default();
            eprintln!("{bin}: {}", first.trim_start_matches("error: "));
            std::process::exit(2);
        }
    }
}

/// Network peers (a live viewer, a drive) must be on this machine unless the user allows
/// otherwise: a loop's samples are not for the network by accident. `url` is
/// `scheme://HOST:PORT/...`; `flag` names the option in the message.
pub fn require_loopback(flag: &str, url: &str, allow_remote: bool) -> Result<(), BadInput> {
    let rest = url.split_once("://").map_or("", |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or("");
    let host = match authority.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or(""),
        None => authority.rsplit_once(':').map_or(authority, |(h, _)| h),
    };
    if host.is_empty() {
        return Err(BadInput(format!(
            "{flag} {url}: expected scheme://HOST:PORT"
        )));
    }
    let loopback = host == "localhost" || host == "::1" || host.starts_with("127.");
    if !loopback && !allow_remote {
        return Err(BadInput(format!(
            "{flag} {url}: not a loopback address; add --allow-remote to reach off this machine"
        )));
    }
    Ok(())
}

/// Flags of the loop's clock master, the plant or the drive bridge (`hil up` sets them).
#[derive(Debug, Clone, clap::Args)]
pub struct ClockMasterArgs {
    /// Whether a logger takes part: the start barrier waits for its subscriptions.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub logger: bool,
    /// Extra subscribers of every logged stream to wait for (viewer bridges).
    #[arg(long, default_value_t = 0)]
    pub extra_subscribers: usize,
    /// How long to wait for the other processes before tick 0.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub attach_timeout: f64,
    /// Spin this long before blocking when waiting for a command.
    #[arg(long, default_value_t = 20, value_name = "US")]
    pub spin_us: u64,
    /// Of that, spin without yielding this long first (the rest yields between polls).
    #[arg(long, default_value_t = 0, value_name = "US")]
    pub hot_spin_us: u64,
    /// SCHED_FIFO priority in real-time mode (needs root; degraded without).
    #[arg(long, default_value_t = 80)]
    pub fifo_priority: i32,
    /// Write this process's counts and timing as JSON here when it ends.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
}

impl ClockMasterArgs {
    pub fn wait_policy(&self) -> WaitPolicy {
        WaitPolicy {
            spin: std::time::Duration::from_micros(self.spin_us),
            hot_spin: std::time::Duration::from_micros(self.hot_spin_us),
            ..WaitPolicy::default()
        }
    }
}

/// A binary of the product: beside the running one, else on PATH.
pub fn product_binary(name: &str) -> PathBuf {
    installed(name).unwrap_or_else(|| PathBuf::from(name))
}

/// Where binary `name` of the product is, if it is installed: beside the running binary (as
/// `install.sh` links them all into one directory), or on PATH.
pub fn installed(name: &str) -> Option<PathBuf> {
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|dir| dir.join(name)));
    let on_path = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|paths| std::env::split_paths(&paths).collect::<Vec<_>>())
        .map(|dir| dir.join(name));
    beside.into_iter().chain(on_path).find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_peers_without_permission() {
        assert!(require_loopback("--viewer", "rerun+http://127.0.0.1:9876/proxy", false).is_ok());
        assert!(require_loopback("--viewer", "rerun+http://localhost:9876/proxy", false).is_ok());
        assert!(require_loopback("--viewer", "rerun+http://[::1]:9876/proxy", false).is_ok());
        assert!(require_loopback("--viewer", "rerun+http://10.0.0.7:9876/proxy", false).is_err());
        assert!(require_loopback("--viewer", "rerun+http://10.0.0.7:9876/proxy", true).is_ok());
        assert!(require_loopback("--drive", "garbage", true).is_err());
    }
}
