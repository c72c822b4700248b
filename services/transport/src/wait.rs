//! How a process waits for a peer: spin, then yield, then block on the stream's event, in
//! slices short enough to see a stop request or a deadline.

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;

use crate::clock::now_ns;
use crate::error::IpcError;
use crate::stop::StopFlag;

/// How a consumer waits for its next frame (see [`wait_for`]).
#[derive(Debug, Clone, Copy)]
pub struct WaitPolicy {
    /// Pure spinning first: a peer that answers within this time is seen at once.
    pub hot_spin: Duration,
    /// Then spinning with yields until this much time has passed since the wait began.
    pub spin: Duration,
    /// Longest single block, so that stop requests and deadlines are seen promptly.
    pub slice: Duration,
    /// With no deadline: how long silence lasts before the peer is reported.
    pub peer_timeout: Duration,
}

impl Default for WaitPolicy {
    fn default() -> Self {
        WaitPolicy {
            hot_spin: Duration::ZERO,
            spin: Duration::from_micros(20),
            slice: Duration::from_millis(10),
            peer_timeout: Duration::from_secs(10),
        }
    }
}

/// How a wait ended.
#[derive(Debug)]
pub enum Waited<T> {
    Got(T),
    /// The deadline passed first.
    Deadline,
    /// No deadline was given and nothing came within the peer timeout (seconds waited).
    Silent(f64),
}

/// The product's wait strategy, for anything that can be polled: poll, spin for
/// `policy.hot_spin`, spin with yields until `policy.spin`, then block on the listener (or sleep briefly without one) in slices, until
/// `poll` yields, the deadline passes, or the stop flag is set. Spinning first keeps the
/// critical path short when the peer answers within microseconds; blocking after that gives
/// the core back, which matters with more processes than cores. Notifications queue in the
/// listener, so a send between the last poll and the block is never missed.
pub fn wait_for<T>(
    policy: &WaitPolicy,
    deadline_ns: Option<u64>,
    stop: &StopFlag,
    listener: Option<&Listener<ipc::Service>>,
    mut poll: impl FnMut() -> Result<Option<T>, IpcError>,
) -> Result<Waited<T>, IpcError> {
    let start = now_ns();
    let spin_ns = policy.spin.as_nanos() as u64;
    let hot_ns = policy.hot_spin.as_nanos() as u64;
    loop {
        if let Some(got) = poll()? {
            return Ok(Waited::Got(got));
        }
        let now = now_ns();
        let elapsed = now - start;
        if let Some(deadline) = deadline_ns {
            if now >= deadline {
                return Ok(Waited::Deadline);
            }
        } else if elapsed > policy.peer_timeout.as_nanos() as u64 {
            return Ok(Waited::Silent(elapsed as f64 * 1e-9));
        }
        if stop.is_set() {
            return Err(IpcError::Stopped);
        }
        if elapsed < hot_ns {
            std::hint::spin_loop();
            continue;
        }
        if elapsed < spin_ns {
            // Yield while spinning: a batch consumer that wakes on this core runs now instead of
            // preempting the peer, and the spin resumes the moment it sleeps again.
            std::thread::yield_now();
            continue;
        }
        let mut slice = policy.slice;
        if let Some(deadline) = deadline_ns {
            slice = slice.min(Duration::from_nanos(deadline - now));
        }
        match listener {
            Some(listener) => {
                if let Err(e) = listener.timed_wait(|_| {}, slice) {
                    // A signal interrupts the wait; the stop flag above decides what it means.
                    if !matches!(e, ListenerWaitError::InterruptSignal) {
                        return Err(IpcError::Listener(format!("{e:?}")));
                    }
                }
            }
            None => std::thread::sleep(slice.min(Duration::from_micros(200))),
        }
    }
}
