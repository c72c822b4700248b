//! How much every stream's shared memory holds. Every process of a loop opens a service with the
//! same sizes: the first to open it sizes it, and a later one asking for more is refused.

/// Buffer of a subscriber that must see every sample of a stream while draining in batches.
pub const DRAIN_BUFFER: usize = 8192;
/// Samples each publisher of a logged stream keeps after sending them, for a logger started in
/// a dead one's place (see [`Joining::Resume`]). It must cover what the dead logger held in its
/// buffers (a full drain buffer: publishers wait on it until its node is cleaned up), what it
/// had taken but not flushed (one chunk, about 1400 ticks), the reference's lookahead (at most
/// `DRAIN_BUFFER / 2`) and the new logger's own start; twice the drain buffer does.
pub const RETAINED: usize = 2 * DRAIN_BUFFER;

/// Whether a loop's publishers retain what they sent, for a logger in a dead one's place
/// (`[loop] logger_restart`). Every process of a loop must agree: the first to open a stream's
/// service sizes it, and a later one asking for more is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Retention {
    /// [`RETAINED`] samples per publisher: a loop's shared memory is about 119 MB.
    #[default]
    ForLoggerRestart,
    /// None, and subscriber buffers of [`DRAIN_BUFFER`]: about 52 MB; a logger that dies ends
    /// the loop.
    Off,
}

impl Retention {
    /// A logged stream's subscriber buffer.
    pub fn buffer(self) -> usize {
        match self {
            Retention::ForLoggerRestart => RETAINED,
            Retention::Off => DRAIN_BUFFER,
        }
    }

    /// Samples a logged stream's publisher keeps after sending them.
    pub fn history(self) -> usize {
        match self {
            Retention::ForLoggerRestart => RETAINED,
            Retention::Off => 0,
        }
    }
}
