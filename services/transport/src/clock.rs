//! The monotonic clock that paces real-time loops and stamps samples for latency figures.

/// Nanoseconds on `CLOCK_MONOTONIC`, comparable across the processes of one machine.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until an absolute time on `CLOCK_MONOTONIC`, so that periodic loops do not drift:
/// a late wake-up shortens the next sleep instead of shifting every later tick.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Waits until one of `fds` is readable or `CLOCK_MONOTONIC` passes `deadline_ns`, and says
/// which are (none at the deadline, or when a signal interrupts the wait: callers loop). The
/// wait is `ppoll`, whose timeout is a high-resolution timer: `SO_RCVTIMEO` counts in
/// scheduler ticks and oversleeps a 1 kHz cycle's deadline by milliseconds.
pub fn wait_readable<const N: usize>(
    fds: [std::os::fd::BorrowedFd<'_>; N],
    deadline_ns: u64,
) -> std::io::Result<[bool; N]> {
    use std::os::fd::AsRawFd;
    let left = deadline_ns.saturating_sub(now_ns());
    let mut polled = fds.map(|fd| libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    });
    let timeout = libc::timespec {
        tv_sec: (left / 1_000_000_000) as libc::time_t,
        tv_nsec: (left % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: N valid pollfds and a valid timespec, no signal mask change.
    let r = unsafe {
        libc::ppoll(
            polled.as_mut_ptr(),
            N as libc::nfds_t,
            &timeout,
            std::ptr::null(),
        )
    };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
        return Ok([false; N]);
    }
    Ok(polled.map(|p| p.revents & libc::POLLIN != 0))
}

/// What the process may ask of the scheduler, and what it got.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct RealtimeGrant {
    pub fifo_priority: Option<i32>,
    pub memory_locked: bool,
    pub note: String,
}

/// Asks for SCHED_FIFO at `priority` and locked memory. Without root both fail; the loop then
/// runs degraded at normal priority and says so, rather than refusing to run.
pub fn request_realtime(priority: i32) -> RealtimeGrant {
    // Normal tasks' timers may fire up to 50 µs late by default ("timer slack"): half a period
    // at 10 kHz. One nanosecond is allowed to every user and is what a periodic loop wants.
    // SAFETY: prctl with PR_SET_TIMERSLACK takes a plain integer.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    if priority <= 0 {
        return RealtimeGrant {
            fifo_priority: None,
            memory_locked: false,
            note: "normal scheduling, as asked".to_string(),
        };
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscalls on the calling process with valid arguments.
    let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
    // Without root, MCL_FUTURE under the default 8 MiB memlock limit makes later allocations
    // and thread starts fail: lock memory only where the limit does not apply.
    let root = unsafe { libc::geteuid() } == 0;
    let locked = root && unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    let note = match (fifo, locked) {
        (true, true) => format!("SCHED_FIFO priority {priority}, memory locked"),
        (true, false) => format!("SCHED_FIFO priority {priority}, memory not locked"),
        (false, _) => "normal scheduling: SCHED_FIFO refused (needs root or CAP_SYS_NICE); \
                       expect late wake-ups under load"
            .to_string(),
    };
    RealtimeGrant {
        fifo_priority: fifo.then_some(priority),
        memory_locked: locked,
        note,
    }
}
