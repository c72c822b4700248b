//! Ctrl-C and SIGTERM become a flag that loops poll at tick boundaries, so that a stop always
//! ends on a whole tick and every recording is finalised. SIGUSR1 asks for a quick stop: the
//! same stop, and a drive behind the bridge is sent the CiA 402 quick stop before the link
//! closes (`hil stop`, or a second Ctrl-C at `hil up`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The signal that asks a clock master for a quick stop.
pub const QUICK_STOP_SIGNAL: i32 = signal_hook::consts::SIGUSR1;

#[derive(Clone, Debug)]
pub struct StopFlag {
    stop: Arc<AtomicBool>,
    quick: Arc<AtomicBool>,
}

impl StopFlag {
    /// Registers SIGINT and SIGTERM (stop) and SIGUSR1 (quick stop). A second signal of the
    /// same kind is not special here: the loop stops at its next tick boundary either way.
    pub fn install() -> std::io::Result<Self> {
        let flag = StopFlag::never();
        signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&flag.stop))?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&flag.stop))?;
        // The quick flag first: a loop that sees the stop must see why.
        signal_hook::flag::register(QUICK_STOP_SIGNAL, Arc::clone(&flag.quick))?;
        signal_hook::flag::register(QUICK_STOP_SIGNAL, Arc::clone(&flag.stop))?;
        Ok(flag)
    }

    /// A flag no signal sets, for in-process use and tests.
    pub fn never() -> Self {
        StopFlag {
            stop: Arc::new(AtomicBool::new(false)),
            quick: Arc::new(AtomicBool::new(false)),
        }
    }

    pub fn is_set(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Whether the stop asked for is a quick stop.
    pub fn is_quick(&self) -> bool {
        self.quick.load(Ordering::Relaxed)
    }

    pub fn set(&self) {
        self.stop.store(true, Ordering::Relaxed)
    }
}

/// How many stop signals (SIGINT, SIGTERM) came, for a supervisor that treats a second one as
/// a quick stop.
#[derive(Clone, Debug)]
pub struct StopCount(Arc<std::sync::atomic::AtomicUsize>);

impl StopCount {
    pub fn install() -> std::io::Result<Self> {
        let count = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            let seen = Arc::clone(&count);
            // SAFETY: the action is one atomic increment, which is async-signal-safe.
            unsafe {
                signal_hook::low_level::register(signal, move || {
                    seen.fetch_add(1, Ordering::Relaxed);
                })?;
            }
        }
        Ok(StopCount(count))
    }

    pub fn get(&self) -> usize {
        self.0.load(Ordering::Relaxed)
    }
}
