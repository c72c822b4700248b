//! The sample contract of a loop: what lies in shared memory between its processes.
//!
//! A sample is a tick, the tick's time and a fixed-size vector of named signals ([`Frame`]);
//! what the names are is declared by the model that produces the stream (see [`layout`]), so
//! the bytes in shared memory never change shape between rigs. Beside the per-tick streams:
//! parameter requests and changes ([`parameters`]), waveform blocks ([`waveform`]), what a
//! running loop may change and in which range ([`tunable`]), and how much every service holds
//! ([`sizing`]), and a program of the user's in a place of the loop ([`process`]). Nothing here opens a port or reads a clock: that is `hil-transport`'s.

pub mod layout;
pub mod parameters;
pub mod process;
pub mod sample;
pub mod sizing;
pub mod tunable;
pub mod waveform;

pub use layout::Layout;
pub use sample::{
    CONTRACT_VERSION, CommandSample, EndFault, Frame, FrameError, HostName, MAX_SIGNALS,
    ReferenceSample, Role, Sample, SensorSample, StatusReport, StatusSample, Stream,
    TIMING_SIGNALS, TimingSample, TruthSample,
};
