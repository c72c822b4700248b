//! `hil status`: the running loops of this user and, for one loop, its processes, its streams'
//! ports and its clock, read from iceoryx2's node list, the services' port counts and the
//! loop's status stream (lossy by design). It never subscribes to a data stream, so it cannot
//! hold a loop back.

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::Context;
use hil_contract::sample::StatusReport;
use hil_contract::{Role, StatusSample, Stream};
use hil_runtime::host_load::proc_stat;
use hil_transport::stop::StopFlag;
use hil_transport::{LoopNode, Member, loop_members};
use serde::Serialize;

use hil_runtime::cli::BadInput;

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
    /// Samples its publisher had sent at its last report (the clock master's for the sensor,
    /// truth and timing streams, which carry one sample per tick); `None`: no report yet.
    sent: Option<u64>,
    /// Samples per second between the first and the last report of the look.
    rate_hz: Option<f64>,
    /// Sends that waited for a full subscriber, so far (controller, reference generator).
    backpressure_events: Option<u64>,
    /// The batch consumers' buffers (logger, viewer bridge): the most samples each found
    /// waiting at one drain during the look, of its buffer's size.
    buffers: Vec<BufferFill>,
}

#[derive(Debug, Clone, Serialize)]
struct BufferFill {
    consumer: &'static str,
    peak: u64,
    capacity: u64,
}

/// What a look saw of one stream's publisher: (sent at, samples sent) of its first and last
/// report, and the waits. The reports carry their send time (the machine's monotonic clock):
/// a look's first report may have waited in the buffer.
#[derive(Debug, Clone, Copy)]
struct Progress {
    first: (u64, f64),
    last: (u64, f64),
    backpressure_events: Option<f64>,
}

impl Progress {
    fn seen(
        entry: &mut Option<Progress>,
        stamp_ns: u64,
        sent: f64,
        backpressure_events: Option<f64>,
    ) {
        let now = (stamp_ns, sent);
        match entry {
            Some(p) => {
                p.last = now;
                p.backpressure_events = backpressure_events;
            }
            None => {
                *entry = Some(Progress {
                    first: now,
                    last: now,
                    backpressure_events,
                })
            }
        }
    }

    fn rate_hz(&self) -> Option<f64> {
        let dt = self.last.0.saturating_sub(self.first.0) as f64 * 1e-9;
        (dt > 0.05).then(|| (self.last.1 - self.first.1) / dt)
    }
}

#[derive(Debug, Serialize)]
struct ClockStatus {
    ticks: u64,
    misses: u64,
    ticks_per_s: f64,
}

/// The clock master's timing so far, µs.
#[derive(Debug, Serialize)]
struct TimingStatus {
    wake_late_p50_us: f64,
    wake_late_p99_us: f64,
    wake_late_max_us: f64,
    sensor_to_command_p50_us: f64,
    sensor_to_command_p99_us: f64,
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
    /// `None` before the clock master reported it.
    timing: Option<TimingStatus>,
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
    let Reports {
        clock,
        timing,
        logger,
        progress,
        buffers,
    } = last_reports(&node)?;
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
            .map(|(stream, publishers, subscribers)| {
                let seen = progress.get(&stream);
                StreamStatus {
                    stream: stream.name(),
                    publishers,
                    subscribers,
                    sent: seen.map(|p| p.last.1 as u64),
                    rate_hz: seen.and_then(Progress::rate_hz),
                    backpressure_events: seen.and_then(|p| p.backpressure_events).map(|b| b as u64),
                    buffers: buffers
                        .iter()
                        .filter(|((_, s), _)| *s == stream)
                        .map(|(_, fill)| fill.clone())
                        .collect(),
                }
            })
            .collect(),
        clock,
        timing,
        logger,
    })
}

struct Reports {
    clock: Option<ClockStatus>,
    timing: Option<TimingStatus>,
    logger: Option<LoggerStatus>,
    progress: BTreeMap<Stream, Progress>,
    /// The highest peak each consumer reported per stream during the look.
    buffers: BTreeMap<(Role, Stream), BufferFill>,
}

/// The latest clock master's and logger's status samples within [`LOOK`], and each stream's
/// progress over it.
fn last_reports(node: &LoopNode) -> anyhow::Result<Reports> {
    let mut inbox = node
        .inbox::<StatusSample>(None, 16, false)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut clock, mut logger, mut timing) = (None, None, None);
    let mut progress: BTreeMap<Stream, Option<Progress>> = BTreeMap::new();
    let mut buffers: BTreeMap<(Role, Stream), BufferFill> = BTreeMap::new();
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
                    });
                    for stream in [Stream::Sensor, Stream::Truth, Stream::Timing] {
                        let entry = progress.entry(stream).or_default();
                        Progress::seen(entry, frame.stamp_ns, ticks, None);
                    }
                }
                Some(StatusReport::ClockTiming {
                    wake_p50_us,
                    wake_p99_us,
                    wake_max_us,
                    latency_p50_us,
                    latency_p99_us,
                }) => {
                    timing = Some(TimingStatus {
                        wake_late_p50_us: wake_p50_us,
                        wake_late_p99_us: wake_p99_us,
                        wake_late_max_us: wake_max_us,
                        sensor_to_command_p50_us: latency_p50_us,
                        sensor_to_command_p99_us: latency_p99_us,
                    })
                }
                Some(StatusReport::Publisher {
                    stream,
                    sent,
                    backpressure_events,
                }) => Progress::seen(
                    progress.entry(stream).or_default(),
                    frame.stamp_ns,
                    sent,
                    Some(backpressure_events),
                ),
                Some(StatusReport::Buffer {
                    consumer,
                    stream,
                    peak,
                    capacity,
                }) => {
                    let fill = buffers.entry((consumer, stream)).or_insert(BufferFill {
                        consumer: consumer.node_name(),
                        peak: 0,
                        capacity: capacity as u64,
                    });
                    fill.peak = fill.peak.max(peak as u64);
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
    let progress = progress
        .into_iter()
        .filter_map(|(s, p)| Some((s, p?)))
        .collect();
    Ok(Reports {
        clock,
        timing,
        logger,
        progress,
        buffers,
    })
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
    if let Some(t) = &v.timing {
        lines.push(format!(
            "  timing: woke late p50 {:.0} µs  p99 {:.0} µs  max {:.0} µs;  sensor → command p50 {:.1} µs  p99 {:.1} µs",
            t.wake_late_p50_us,
            t.wake_late_p99_us,
            t.wake_late_max_us,
            t.sensor_to_command_p50_us,
            t.sensor_to_command_p99_us
        ));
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
        "  {:<10} {:>10} {:>11} {:>9} {:>9} {:>12}  {}",
        "stream", "publishers", "subscribers", "sent", "per s", "backpressure", "buffer peak"
    ));
    let or_dash = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for s in &v.streams {
        let fills: Vec<String> = s
            .buffers
            .iter()
            .map(|b| format!("{} {}/{}", b.consumer, b.peak, b.capacity))
            .collect();
        lines.push(format!(
            "  {:<10} {:>10} {:>11} {:>9} {:>9} {:>12}  {}",
            s.stream,
            s.publishers,
            s.subscribers,
            or_dash(s.sent.map(|n| n.to_string())),
            or_dash(s.rate_hz.map(|r| format!("{r:.0}"))),
            or_dash(s.backpressure_events.map(|n| n.to_string())),
            if fills.is_empty() {
                "-".to_string()
            } else {
                fills.join("  ")
            },
        ));
    }
    lines.join("\n")
}
