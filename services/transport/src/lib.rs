//! How the processes of a loop reach each other: iceoryx2 nodes and ports for the contract's
//! samples, configured so that nothing is lost silently, and how a process waits and wakes.
//!
//! - [`node`]: one process's membership in a loop (`LoopNode`), this user's private iceoryx2
//!   configuration, and which dead nodes a joining process may clean.
//! - [`ports`]: publishers and subscribers of the per-tick streams. Logged streams disable safe
//!   overflow: a publisher whose subscriber's buffer is full retries instead of overwriting, and
//!   one stalled longer than [`STALL_TIMEOUT`] is an error. Only the status stream is lossy.
//! - [`wait`]: the wait strategy (spin, yield, block on the stream's event); [`clock`] and
//!   [`stop`]: the monotonic clock, absolute sleeps and the stop signals it watches.
//! - [`barrier`]: the start barrier; [`liveness`]: dead and departed peers.
//! - [`assembly`]: whole ticks out of batched subscribers, for recorders.
//! - [`parameters`], [`waveform`]: the ports of the event services beside the streams.
//!
//! Processes create their subscribers before their publishers, so that a peer that sees a
//! publisher knows that process is fully attached (the start barrier relies on it).

pub mod assembly;
pub mod barrier;
pub mod clock;
pub mod error;
pub mod liveness;
pub mod node;
pub mod parameters;
pub mod ports;
pub mod stop;
pub mod wait;
pub mod waveform;

#[cfg(test)]
mod tests;

pub use barrier::Attendance;
pub use error::IpcError;
pub use liveness::{
    DeadPeer, LIVENESS_CHECK, LivenessWatch, LostPeer, Member, dead_peers, loop_members,
};
pub use node::{Joining, LoopNode, iceoryx_config, private_root, quiet_iceoryx_logs, service_name};
pub use ports::{Inbox, Outbox, STALL_TIMEOUT};
pub use stop::StopFlag;
pub use wait::{WaitPolicy, Waited, wait_for};
