//! `hil status`: the running loops of this user and, for one loop, its processes, its streams'
//! ports and its clock, read from iceoryx2's node list, the services' port counts and the
//! loop's status stream (lossy by design). It never subscribes to a data stream, so it cannot
//! hold a loop back.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::Context;
use hil_services::host_load::proc_stat;
use hil_services::ipc::{LoopNode, Member, loop_members};
use hil_services::sample::StatusReport;
use hil_services::stop::StopFlag;
use hil_services::{Role, StatusSample};
use serde::Serialize;

use hil_services::settings::BadInput;

#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// The loop to look into; without it, every loop of this user and its processes.
    #[arg(long = "loop", value_name = "NAME")]
    pub loop_name: Option<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Refresh in place every second until Ctrl-C (on a terminal).
    #[arg(long)]
    pub watch: bool,
}

#[derive(Debug, Serialize)]
struct ProcessStatus {
    node: String,
    /// The binary, when the node is a known role.
    process: Option<&'static str>,
    pid: i64,
    alive: bool,
    /// `/proc/<pid>/stat`'s state letter (R, S, D, …).
    state: Option<char>,
    cpu_s: Option<f64>,
    /// CPU time per wall second over the look (about 0.3 s).
    cpu_share: Option<f64>,
}

#[derive(Debug, Serialize)]
struct StreamStatus {
    stream: &'static str,
    publishers: usize,
    subscribers: usize,
}

#[derive(Debug, Serialize)]
struct ClockStatus {
    ticks: u64,
    misses: u64,
    ticks_per_s: f64,
}

#[derive(Debug, Serialize)]
struct LoggerStatus {
    ticks_written: u64,
    tracking_rms: f64,
}

#[derive(Debug, Serialize)]
struct LoopStatus {
    #[serde(rename = "loop")]
    loop_name: String,
    processes: Vec<ProcessStatus>,
    streams: Vec<StreamStatus>,
    /// The clock master's last status sample; `None` before it published one.
    clock: Option<ClockStatus>,
    logger: Option<LoggerStatus>,
}

/// How long a look waits for the status samples (the clock master sends one every 100 ms, the
/// logger every 200 ms), and measures CPU shares over.
const LOOK: Duration = Duration::from_millis(300);

pub fn status(args: &StatusArgs) -> anyhow::Result<()> {
    let stop = StopFlag::install().context("installing signal handlers")?;
    let watch = args.watch && std::io::stdout().is_terminal();
    loop {
        let text = match &args.loop_name {
            None => loops_table(args.json)?,
            Some(name) => {
                let view = look(name)?;
                if args.json {
                    serde_json::to_string_pretty(&view)?
                } else {
                    loop_table(&view)
                }
            }
        };
        let mut out = std::io::stdout();
        if watch {
            // Home and clear, so that the view refreshes in place.
            write!(out, "\x1b[H\x1b[2J")?;
        }
        writeln!(out, "{text}")?;
        out.flush()?;
        if !watch {
            return Ok(());
        }
        let until = Instant::now() + Duration::from_secs(1);
        while Instant::now() < until {
            if stop.is_set() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// The role of a node name, as the loop's processes name their nodes.
fn role_of(node: &str) -> Option<Role> {
    (1..=u8::MAX)
        .map_while(Role::from_code)
        .find(|r| r.node_name() == node)
}

fn loops_table(json: bool) -> anyhow::Result<String> {
    let me = i64::from(std::process::id());
    let loops = loop_members();
    if json {
        let view: serde_json::Map<String, serde_json::Value> = loops
            .iter()
            .map(|(name, members)| {
                let processes: Vec<serde_json::Value> = members
                    .iter()
                    .filter(|m| m.pid != me)
                    .map(|m| serde_json::json!({"node": m.node, "pid": m.pid, "alive": m.alive}))
                    .collect();
                (name.clone(), serde_json::Value::Array(processes))
            })
            .collect();
        return Ok(serde_json::to_string_pretty(&view)?);
    }
    if loops.is_empty() {
        return Ok("no loop of this user is running".into());
    }
    let mut lines = vec![format!("{:<28} processes", "loop")];
    for (name, members) in &loops {
        let each: Vec<String> = members
            .iter()
            .filter(|m| m.pid != me)
            .map(|m| {
                format!(
                    "{} {}{}",
                    m.node,
                    m.pid,
                    if m.alive { "" } else { " (dead)" }
                )
            })
            .collect();
        lines.push(format!("{name:<28} {}", each.join(", ")));
    }
    Ok(lines.join("\n"))
}

/// One look into loop `name`: its processes with their CPU over [`LOOK`], the port counts of
/// its streams, and the last status samples.
fn look(name: &str) -> anyhow::Result<LoopStatus> {
    let me = i64::from(std::process::id());
    let members: Vec<Member> = loop_members()
        .remove(name)
        .unwrap_or_default()
        .into_iter()
        .filter(|m| m.pid != me)
        .collect();
    if !members.iter().any(|m| m.alive) {
        return Err(BadInput(format!(
            "no running loop `{name}` of this user (`hil status` lists them)"
        ))
        .into());
    }
    let node = LoopNode::join(name, Role::Supervisor)
        .map_err(|e| anyhow::anyhow!("joining loop `{name}`: {e}"))?;
    let before: Vec<_> = members.iter().map(|m| proc_stat(m.pid)).collect();
    let started = Instant::now();
    let (clock, logger) = last_reports(&node)?;
    let wall = started.elapsed().as_secs_f64();
    let processes = members
        .iter()
        .zip(before)
        .map(|(m, before)| {
            let now = if m.alive { proc_stat(m.pid) } else { None };
            ProcessStatus {
                node: m.node.clone(),
                process: role_of(&m.node).map(Role::process),
                pid: m.pid,
                alive: m.alive,
                state: now.map(|s| s.state),
                cpu_s: now.map(|s| s.cpu_s()),
                cpu_share: now
                    .zip(before)
                    .map(|(n, b)| (n.cpu_s() - b.cpu_s()).max(0.0) / wall.max(1e-3)),
            }
        })
        .collect();
    Ok(LoopStatus {
        loop_name: name.to_string(),
        processes,
        streams: node
            .port_counts()
            .into_iter()
            .map(|(stream, publishers, subscribers)| StreamStatus {
                stream: stream.name(),
                publishers,
                subscribers,
            })
            .collect(),
        clock,
        logger,
    })
}

/// The latest clock master's and logger's status samples within [`LOOK`].
fn last_reports(node: &LoopNode) -> anyhow::Result<(Option<ClockStatus>, Option<LoggerStatus>)> {
    let mut inbox = node
        .inbox::<StatusSample>(None, 4, false)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut clock, mut logger) = (None, None);
    let until = Instant::now() + LOOK;
    while Instant::now() < until {
        while let Some(frame) = inbox.try_next().map_err(|e| anyhow::anyhow!("{e}"))? {
            match StatusReport::of(&frame) {
                Some(StatusReport::ClockMaster {
                    ticks,
                    misses,
                    ticks_per_s,
                }) => {
                    clock = Some(ClockStatus {
                        ticks: ticks as u64,
                        misses: misses as u64,
                        ticks_per_s,
                    })
                }
                Some(StatusReport::Logger {
                    ticks,
                    tracking_rms,
                }) => {
                    logger = Some(LoggerStatus {
                        ticks_written: ticks as u64,
                        tracking_rms,
                    })
                }
                None => {}
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok((clock, logger))
}

fn loop_table(v: &LoopStatus) -> String {
    let mut lines = vec![format!("loop `{}`", v.loop_name)];
    match &v.clock {
        Some(c) => lines.push(format!(
            "  clock: tick {}  {:.0} ticks/s  deadline misses {}",
            c.ticks, c.ticks_per_s, c.misses
        )),
        None => lines.push("  clock: no status yet (the loop is starting)".into()),
    }
    if let Some(l) = &v.logger {
        lines.push(format!(
            "  logger: {} ticks written  tracking rms {:.3e}",
            l.ticks_written, l.tracking_rms
        ));
    }
    lines.push(format!(
        "  {:<8} {:<18} {:>8} {:<6} {:>5} {:>9} {:>7}",
        "node", "process", "pid", "alive", "state", "cpu s", "cpu %"
    ));
    for p in &v.processes {
        lines.push(format!(
            "  {:<8} {:<18} {:>8} {:<6} {:>5} {:>9} {:>7}",
            p.node,
            p.process.unwrap_or("?"),
            p.pid,
            if p.alive { "yes" } else { "DEAD" },
            p.state.map_or("-".into(), |s| s.to_string()),
            p.cpu_s.map_or("-".into(), |s| format!("{s:.2}")),
            p.cpu_share
                .map_or("-".into(), |s| format!("{:.1}", s * 100.0)),
        ));
    }
    lines.push(format!(
        "  {:<10} {:>10} {:>11}",
        "stream", "publishers", "subscribers"
    ));
    for s in &v.streams {
        lines.push(format!(
            "  {:<10} {:>10} {:>11}",
            s.stream, s.publishers, s.subscribers
        ));
    }
    lines.join("\n")
}
