//! Ping-pong over dora-rs, the peer framework `hil bench` measures beside its own transports.
//!
//! What is measured: the round trip of one message and its echo between two dora nodes,
//! `hil-dora-ping` and `hil-dora-pong` (peers/dora), in a two-node dataflow started with
//! `dora run`. Ping timestamps (`CLOCK_MONOTONIC`, via `Instant`) before its send, pong echoes a
//! message of the same length carrying ping's sequence number, ping stops the clock when that
//! echo comes out of its event stream. As in [`super::pingpong`], `rounds` round trips are kept
//! after `max(rounds / 10, 100)` unmeasured ones, and both sides write only the 8-byte header
//! into the buffer the framework hands out (`send_output_raw`), never the rest of the payload.
//!
//! How it compares with the iceoryx2 ping-pong of [`super::pingpong`]: there every message is
//! loaned from shared memory (up to 1 KiB a fixed-size sample, written whole; above, a waveform
//! block of which only the header is stamped), and the other side either busy-polls
//! (`iceoryx2_poll`) or is woken by an iceoryx2 event (`iceoryx2_event`, `iceoryx2_hil`). dora 1.1 sends an output
//! straight to its consumers over zenoh (peer to peer over loopback TCP; the dataflow's daemon
//! only gets a fire-and-forget note of each send) and the receiver blocks in its event stream,
//! so dora is closest to `iceoryx2_event`. Every message is framed as an Arrow IPC stream of a
//! `UInt8` array: about 400 bytes of headers plus a validity bitmap of size / 8 bytes, which
//! `send_output_raw` writes on every send (128 KiB of it at 1 MiB), so dora writes more than the
//! header even though the payload itself stays untouched. Streams from dora's zero-copy
//! threshold on (`DORA_ZERO_COPY_THRESHOLD`, 4096 bytes, reached by payloads of 3265 bytes) are
//! allocated in zenoh shared memory and only a descriptor crosses the socket; smaller ones are
//! heap buffers copied through it. So at 64 B and 1 KiB dora copies its payload where iceoryx2
//! does not; from 64 KiB on both are zero-copy.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hil_runtime::stats::Distribution;

/// The dataflow: ping's output feeds pong, pong's feeds ping. Its placeholders take JSON strings,
/// which YAML reads as double-quoted scalars.
const TEMPLATE: &str = include_str!("../../peers/dora/dataflow.yml.in");

/// Bytes of the header, the sequence number, at the start of every message.
const HEADER: usize = 8;

/// The dora peer as installed by scripts/peers.sh, or why it is not.
#[derive(Debug, Clone)]
pub struct DoraPeer {
    /// The dora CLI.
    pub dora: PathBuf,
    /// The measuring node.
    pub ping: PathBuf,
    /// The echo node.
    pub pong: PathBuf,
}

/// An environment variable's value, unset when empty, as `${VAR:-default}` has it.
fn var(name: &str) -> Option<PathBuf> {
    std::env::var_os(name)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
}

/// `$HOME/.cache/<dir>`, where scripts/peers.sh installs by default.
fn cache(dir: &str) -> Result<PathBuf, String> {
    var("HOME")
        .map(|home| home.join(".cache").join(dir))
        .ok_or_else(|| "dora peer: HOME is not set, so there is no default install".to_string())
}

/// Finds the dora CLI (`HIL_DORA`, else `${HIL_PEERS_DIR:-$HOME/.cache/hil-peers}/venv/bin/dora`)
/// and the nodes (`${HIL_PEERS_TARGET:-$HOME/.cache/hil-target-peers}/release/`).
pub fn find() -> Result<DoraPeer, String> {
    let dora = match var("HIL_DORA") {
        Some(dora) => dora,
        None => match var("HIL_PEERS_DIR") {
            Some(dir) => dir,
            None => cache("hil-peers")?,
        }
        .join("venv/bin/dora"),
    };
    let release = match var("HIL_PEERS_TARGET") {
        Some(target) => target,
        None => cache("hil-target-peers")?,
    }
    .join("release");
    let peer = DoraPeer {
        dora,
        ping: release.join("hil-dora-ping"),
        pong: release.join("hil-dora-pong"),
    };
    for (what, path) in [
        ("dora CLI", &peer.dora),
        ("ping node", &peer.ping),
        ("pong node", &peer.pong),
    ] {
        if !path.is_file() {
            return Err(format!(
                "dora peer: no {what} at {} (run scripts/peers.sh)",
                path.display()
            ));
        }
    }
    Ok(peer)
}

/// `rounds` round trips of `size`-byte messages between the two nodes, in a dataflow run in
/// `work`, which keeps its YAML, dora's log and the raw round trips.
pub fn ping(
    peer: &DoraPeer,
    size: usize,
    rounds: u64,
    work: &Path,
) -> anyhow::Result<Distribution> {
    if size < HEADER {
        bail!("dora ping-pong: a message holds at least the {HEADER}-byte header, not {size}");
    }
    if rounds == 0 {
        bail!("dora ping-pong: no round trips to measure");
    }
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    // The nodes run in the YAML's directory, but what they are given must not depend on that.
    let work =
        std::path::absolute(work).with_context(|| format!("resolving {}", work.display()))?;
    let yaml = work.join(format!("dora-{size}B.yml"));
    let out = work.join(format!("dora-{size}B.rtt"));
    let log_path = work.join(format!("dora-{size}B.log"));
    // A file from an earlier run must not pass for this one's.
    match std::fs::remove_file(&out) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("removing {}", out.display()));
        }
        _ => {}
    }
    std::fs::write(&yaml, dataflow(peer, size, rounds, &out)?)
        .with_context(|| format!("writing {}", yaml.display()))?;

    let log =
        File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    // `dora run` needs no coordinator or daemon started beforehand: it runs the dataflow's
    // daemon in its own process and the nodes as its children, and ends with them. It stays in
    // our process group, so a Ctrl-C of `hil bench` stops the dataflow too.
    let mut child = Command::new(&peer.dora)
        .arg("run")
        .arg(&yaml)
        .current_dir(&work)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(log.try_clone().context("sharing dora's log file")?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("starting {}", peer.dora.display()))?;
    let limit = Duration::from_secs(60) + Duration::from_millis(rounds);
    let status = match wait(&mut child, limit) {
        Ok(Some(status)) => status,
        Ok(None) => {
            stop(&mut child);
            bail!(
                "dora run did not finish within {} s ({}: {})",
                limit.as_secs(),
                log_path.display(),
                log_gist(&log_path)
            );
        }
        Err(e) => {
            stop(&mut child);
            return Err(e).context("waiting for dora run");
        }
    };
    if !status.success() {
        bail!(
            "dora run failed ({status}; {}: {})",
            log_path.display(),
            log_gist(&log_path)
        );
    }

    let mut bytes = Vec::new();
    File::open(&out)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .with_context(|| {
            format!(
                "reading dora's round trips from {} ({}: {})",
                out.display(),
                log_path.display(),
                log_gist(&log_path)
            )
        })?;
    let expected = usize::try_from(rounds)?
        .checked_mul(8)
        .context("too many round trips")?;
    if bytes.len() != expected {
        bail!(
            "dora ping wrote {} bytes to {}, not the {expected} of {rounds} round trips",
            bytes.len(),
            out.display()
        );
    }
    let mut rtt = Distribution::default();
    for chunk in bytes.chunks_exact(8) {
        let mut ns = [0u8; 8];
        ns.copy_from_slice(chunk);
        rtt.record(u64::from_le_bytes(ns));
    }
    Ok(rtt)
}

/// The dataflow YAML for one run.
fn dataflow(peer: &DoraPeer, size: usize, rounds: u64, out: &Path) -> anyhow::Result<String> {
    let quote = |p: &Path| -> anyhow::Result<String> {
        let s = p
            .to_str()
            .with_context(|| format!("{} is not UTF-8, which YAML needs", p.display()))?;
        // dora expands `$VAR` in a node's environment, so a `$` would not reach the node intact.
        if s.contains('$') {
            bail!("{s} holds a `$`, which dora would expand");
        }
        Ok(serde_json::to_string(s)?)
    };
    // Quoted like the paths: dora hands string values to the node exactly as written.
    let number = |n: String| format!("\"{n}\"");
    Ok(TEMPLATE
        .replace("@PING@", &quote(&peer.ping)?)
        .replace("@PONG@", &quote(&peer.pong)?)
        .replace("@SIZE@", &number(size.to_string()))
        .replace("@ROUNDS@", &number(rounds.to_string()))
        .replace("@OUT@", &quote(out)?))
}

/// The child's exit status, or `None` if it was still running after `limit`.
fn wait(child: &mut Child, limit: Duration) -> std::io::Result<Option<ExitStatus>> {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        if start.elapsed() > limit {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Stops `dora run`: first as Ctrl-C would, so it stops the nodes and cleans up their shared
/// memory, then by force. Its nodes need no signal of ours: dora spawns them in process groups
/// of their own and they kill themselves once `dora run` is gone (dora's orphan guard).
fn stop(child: &mut Child) {
    if let Ok(pid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: kill(2) on our own child, which we have not reaped, so the pid is still ours.
        unsafe { libc::kill(pid, libc::SIGINT) };
        if matches!(wait(child, Duration::from_secs(5)), Ok(Some(_))) {
            return;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The line of dora's log that says what went wrong, to quote in an error: a node's own error
/// line (`hil-dora-ping: ...`, the first, as the others tend to follow from it), else the last
/// line before the `Location:` and backtrace that dora's own errors end with.
fn log_gist(log: &Path) -> String {
    let Ok(bytes) = std::fs::read(log) else {
        return "(no log)".into();
    };
    let text = String::from_utf8_lossy(&bytes);
    let lines = || text.lines().map(strip_escapes);
    if let Some(own) = lines().find_map(|l| {
        ["hil-dora-ping: ", "hil-dora-pong: "]
            .iter()
            .find_map(|node| l.find(node).map(|at| l[at..].trim().to_string()))
    }) {
        return own;
    }
    lines()
        .take_while(|l| !matches!(l.trim(), "Location:" | "Stack backtrace:"))
        .filter(|l| !l.trim().is_empty() && !l.trim().starts_with("---"))
        .last()
        .map(|l| l.trim().to_string())
        .unwrap_or_else(|| "(empty log)".into())
}

/// `line` without terminal colour codes (`ESC [ ... letter`), should dora colour it anyway.
fn strip_escapes(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            if chars.next() == Some('[') {
                for c in chars.by_ref() {
                    if c.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}
