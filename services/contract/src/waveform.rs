//! Waveforms: a block of samples per message (an oversampled phase current within one tick, a
//! scope capture, a batch of encoder edges), carried zero-copy whatever its size. The producer
//! writes the values straight into the loaned shared memory and the consumer reads them where
//! they lie: the transport's cost does not grow with the block, where a socket copies it twice.
//!
//! A waveform stream is `[f64]` slices under a [`WaveformHeader`]; the slice is at most the
//! `max_values` the service was opened with.

use iceoryx2::prelude::ZeroCopySend;

/// What a block is: the tick it belongs to and its shape, channels × samples per channel,
/// stored channel after channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hil.WaveformHeader.v1")]
pub struct WaveformHeader {
    pub tick: u64,
    pub time_ns: u64,
    pub channels: u32,
    pub samples_per_channel: u32,
}

impl WaveformHeader {
    /// Values the block holds.
    pub fn len(&self) -> usize {
        self.channels as usize * self.samples_per_channel as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
