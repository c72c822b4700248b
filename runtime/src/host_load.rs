//! What the host did to the loop beside the loop itself: the time the hypervisor took from the
//! machine's CPUs (steal) and the preemptions a process suffered, so that a deadline miss can be
//! told apart as the host's or the loop's.
//!
//! Linux shows steal only in `/proc/stat`, per CPU, in units of `USER_HZ` (10 ms): the counter
//! steps when the stolen time adds up to another 10 ms, at the scheduler tick after it happened.
//! A watch thread reads it every [`STEAL_READ_PERIOD`] and keeps the intervals between two reads
//! in which it stepped; a miss *coincides with steal* when such an interval lies within
//! [`STEAL_SLACK`] of the tick it missed (see [`StealTrace::coincides`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hil_transport::clock::now_ns;

/// How often the watch reads `/proc/stat`: as often as the counter can step (one read costs
/// about 30 µs of a core here, which every loop of a multi-axis target pays).
pub const STEAL_READ_PERIOD: Duration = Duration::from_millis(10);

/// How far from a miss a step of the steal counter still counts as its cause: one unit of the
/// counter, since it steps only when the stolen time reaches the next 10 ms.
pub const STEAL_SLACK: Duration = Duration::from_millis(10);

/// Milliseconds per unit of `/proc/stat` (`USER_HZ` is 100 on every Linux architecture).
const MS_PER_USER_HZ: u64 = 10;

/// The machine's steal counter over all CPUs, in units of `USER_HZ`: the eighth value of the
/// `cpu` line of `/proc/stat`. `None` where the line does not have it (no `/proc`, an old
/// kernel).
pub fn parse_steal(proc_stat: &str) -> Option<u64> {
    let line = proc_stat.lines().find(|l| l.starts_with("cpu "))?;
    line.split_whitespace().nth(8)?.parse().ok()
}

fn read_steal() -> Option<u64> {
    parse_steal(&std::fs::read_to_string("/proc/stat").ok()?)
}

/// An interval between two reads in which the steal counter stepped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StealStep {
    /// The read before the step and the read that saw it (monotonic clock).
    pub from_ns: u64,
    pub to_ns: u64,
    /// Units of `USER_HZ` stolen in between.
    pub units: u64,
}

/// The steal seen over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StealTrace {
    pub steps: Vec<StealStep>,
    /// Whether the counter could be read at all.
    pub readable: bool,
}

impl StealTrace {
    /// The machine's stolen CPU time over the run, all CPUs together.
    pub fn stolen_ms(&self) -> u64 {
        self.steps.iter().map(|s| s.units).sum::<u64>() * MS_PER_USER_HZ
    }

    /// Whether the tick that missed its deadline at `miss_ns`, having started at
    /// `miss_ns - tick_ns`, overlaps a step of the steal counter widened by [`STEAL_SLACK`]
    /// on either side.
    pub fn coincides(&self, miss_ns: u64, tick_ns: u64) -> bool {
        let slack = STEAL_SLACK.as_nanos() as u64;
        let start = miss_ns.saturating_sub(tick_ns).saturating_sub(slack);
        let end = miss_ns.saturating_add(slack);
        self.steps
            .iter()
            .any(|s| s.to_ns >= start && s.from_ns <= end)
    }

    /// Of the misses at these times, how many coincide with steal.
    pub fn count_coinciding(&self, misses_ns: &[u64], tick_ns: u64) -> u64 {
        misses_ns
            .iter()
            .filter(|&&m| self.coincides(m, tick_ns))
            .count() as u64
    }
}

/// A deadline the loop missed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Miss {
    /// When the wait for the command gave up (monotonic clock).
    pub at_ns: u64,
    /// How late the tick's pace woke the clock master.
    pub woke_late_ns: u64,
}

/// Whose the misses were. A miss is the host's when it coincides with a step of the steal
/// counter, or when the clock master, running SCHED_FIFO above every other process of the
/// loop, woke more than half the command's budget late: only the kernel, its interrupts or
/// the hypervisor hold such a task off, and the controller was left too little of the tick.
/// The rest are the loop's own.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Attribution {
    /// Coinciding with steal; `None` without a readable steal counter.
    pub steal: Option<u64>,
    /// The clock master held off; `None` when it did not run SCHED_FIFO (then another process
    /// of the loop may have held it off).
    pub held_off: Option<u64>,
    /// Neither.
    pub loop_caused: u64,
}

pub fn attribute(
    misses: &[Miss],
    steal: Option<&StealTrace>,
    fifo: bool,
    budget_ns: u64,
    tick_ns: u64,
) -> Attribution {
    let stolen = |m: &Miss| steal.is_some_and(|t| t.coincides(m.at_ns, tick_ns));
    let held_off = |m: &Miss| fifo && m.woke_late_ns > budget_ns / 2;
    Attribution {
        steal: steal.map(|_| misses.iter().filter(|m| stolen(m)).count() as u64),
        held_off: fifo.then(|| misses.iter().filter(|m| held_off(m)).count() as u64),
        loop_caused: misses.iter().filter(|m| !stolen(m) && !held_off(m)).count() as u64,
    }
}

/// A thread reading the steal counter until it is finished.
pub struct StealWatch {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<StealTrace>,
}

impl StealWatch {
    /// Starts watching; the thread runs at the process's normal priority, so that it never takes
    /// a core from the loop's real-time threads.
    pub fn start() -> std::io::Result<StealWatch> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("steal-watch".into())
            .spawn(move || watch(&flag))?;
        Ok(StealWatch { stop, thread })
    }

    pub fn finish(self) -> StealTrace {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

fn watch(stop: &AtomicBool) -> StealTrace {
    let Some(mut last) = read_steal() else {
        return StealTrace::default();
    };
    let mut trace = StealTrace {
        steps: Vec::new(),
        readable: true,
    };
    let mut last_ns = now_ns();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(STEAL_READ_PERIOD);
        let Some(now) = read_steal() else { break };
        let now_at = now_ns();
        if now > last {
            trace.steps.push(StealStep {
                from_ns: last_ns,
                to_ns: now_at,
                units: now - last,
            });
        }
        (last, last_ns) = (now, now_at);
    }
    trace
}

/// What `/proc/<pid>/stat` says of a process: its scheduler state and CPU time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcStat {
    /// `R` running, `S` sleeping, `D` waiting on I/O, `Z` zombie, `T` stopped, …
    pub state: char,
    /// User and system time, in units of `USER_HZ`.
    pub cpu_units: u64,
}

impl ProcStat {
    pub fn cpu_s(&self) -> f64 {
        self.cpu_units as f64 * MS_PER_USER_HZ as f64 * 1e-3
    }
}

/// Parses a `/proc/<pid>/stat` line. The command name (second field) is in parentheses and may
/// itself hold spaces and parentheses, so the fields are counted from its last `)`.
pub fn parse_proc_stat(line: &str) -> Option<ProcStat> {
    let rest = &line[line.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the name: state is field 3 of the line, utime 14 and stime 15.
    let state = fields.first()?.chars().next()?;
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(ProcStat {
        state,
        cpu_units: utime + stime,
    })
}

pub fn proc_stat(pid: i64) -> Option<ProcStat> {
    parse_proc_stat(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)
}

/// Context switches of this process so far, all its threads: voluntary (it waited) and
/// involuntary (it was preempted).
pub fn context_switches() -> (u64, u64) {
    // SAFETY: getrusage fills the struct we pass; RUSAGE_SELF always exists.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    (usage.ru_nvcsw as u64, usage.ru_nivcsw as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    // The first lines of /proc/stat as a 6.x kernel prints them.
    const PROC_STAT: &str = "cpu  1341552 0 112909 736683 8207 0 3342 3521 0 0\n\
        cpu0 655684 0 54153 387424 3051 0 1118 1776 0 0\n\
        cpu1 685868 0 58755 349258 5155 0 2224 1744 0 0\nintr 1 2 3\n";

    #[test]
    fn steal_is_the_eighth_value_of_the_cpu_line() {
        assert_eq!(parse_steal(PROC_STAT), Some(3521));
        // Per-CPU lines are not the machine's total.
        assert_eq!(parse_steal("cpu0 1 2 3 4 5 6 7 8 9\n"), None);
        assert_eq!(parse_steal("cpu  1 2 3 4 5 6 7\n"), None, "no steal column");
        assert_eq!(parse_steal("cpu  1 2 3 4 5 6 7 x\n"), None);
    }

    fn trace(steps: &[(u64, u64, u64)]) -> StealTrace {
        StealTrace {
            steps: steps
                .iter()
                .map(|&(from_ns, to_ns, units)| StealStep {
                    from_ns,
                    to_ns,
                    units,
                })
                .collect(),
            readable: true,
        }
    }

    #[test]
    fn a_miss_coincides_with_a_step_within_the_slack_of_its_tick() {
        let ms = 1_000_000;
        // Steal stepped between the reads at 100 ms and 102 ms; ticks of 1 ms.
        let t = trace(&[(100 * ms, 102 * ms, 1)]);
        assert!(t.coincides(101 * ms, ms), "inside the step");
        assert!(
            t.coincides(111 * ms, ms),
            "the tick began 10 ms after the step"
        );
        assert!(!t.coincides(114 * ms, ms), "3 ms beyond the slack");
        assert!(
            t.coincides(90 * ms, ms),
            "the step came within 10 ms after the miss"
        );
        assert!(!t.coincides(89 * ms, ms));
        // A longer tick reaches further back.
        assert!(t.coincides(120 * ms, 10 * ms));
        assert_eq!(
            t.count_coinciding(&[50 * ms, 101 * ms, 111 * ms, 200 * ms], ms),
            2
        );
        assert_eq!(t.stolen_ms(), 10);
    }

    #[test]
    fn a_miss_is_the_hosts_when_stolen_or_when_the_fifo_clock_master_woke_too_late() {
        let ms = 1_000_000;
        let t = trace(&[(100 * ms, 102 * ms, 1)]);
        let miss = |at_ms: u64, late_us: u64| Miss {
            at_ns: at_ms * ms,
            woke_late_ns: late_us * 1000,
        };
        // Budget 800 µs: woken more than 400 µs late is held off.
        let misses = [
            miss(101, 10),
            miss(300, 900),
            miss(400, 401),
            miss(500, 399),
            miss(101, 950),
        ];
        let a = attribute(&misses, Some(&t), true, 800_000, ms);
        assert_eq!(a.steal, Some(2));
        assert_eq!(a.held_off, Some(3));
        // Counted once when both: the one at 101 ms woken 950 µs late.
        assert_eq!(a.loop_caused, 1, "only the tick that woke 399 µs late");
        // Without SCHED_FIFO a late wake may be the loop's own doing.
        let a = attribute(&misses, Some(&t), false, 800_000, ms);
        assert_eq!((a.held_off, a.loop_caused), (None, 3));
        let a = attribute(&misses, None, true, 800_000, ms);
        assert_eq!((a.steal, a.held_off, a.loop_caused), (None, Some(3), 2));
    }

    #[test]
    fn no_steal_means_no_miss_is_the_hosts() {
        let t = trace(&[]);
        assert!(!t.coincides(5_000_000, 1_000_000));
        assert_eq!(t.stolen_ms(), 0);
        assert_eq!(trace(&[(0, 1, 2), (5, 9, 3)]).stolen_ms(), 50);
    }

    #[test]
    fn the_watch_reads_this_machine_and_stops() {
        let watch = StealWatch::start().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let trace = watch.finish();
        assert_eq!(trace.readable, read_steal().is_some());
        assert!(
            trace
                .steps
                .iter()
                .all(|s| s.from_ns < s.to_ns && s.units > 0)
        );
    }

    #[test]
    fn proc_stat_is_read_past_a_name_with_spaces_and_parentheses() {
        // proc(5): pid (comm) state ppid pgrp session tty_nr tpgid flags minflt cminflt
        // majflt cmajflt utime stime …
        let line = "4242 (hil (x) y) S 1 4242 4242 0 -1 4194560 900 0 0 0 125 37 0 0 20 0 3 0 100 \
                    0 0";
        assert_eq!(
            parse_proc_stat(line),
            Some(ProcStat {
                state: 'S',
                cpu_units: 162
            })
        );
        assert!((parse_proc_stat(line).unwrap().cpu_s() - 1.62).abs() < 1e-12);
        assert_eq!(parse_proc_stat("4242 (cut short) R 1 2"), None);
        // This process (its main thread waits for the test threads): a state and a CPU time.
        let me = proc_stat(i64::from(std::process::id())).unwrap();
        assert!("RSD".contains(me.state), "{me:?}");
        assert_eq!(proc_stat(-1), None);
    }

    #[test]
    fn a_process_that_sleeps_switches_voluntarily() {
        let (before, _) = context_switches();
        std::thread::sleep(Duration::from_millis(2));
        let (after, _) = context_switches();
        assert!(after > before);
    }
}
