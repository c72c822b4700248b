//! The sample contract between the processes of a loop, and the iceoryx2 plumbing that carries it.
//!
//! Every process of a loop (plant, controller, reference generator, logger, bridges) depends on
//! this crate and on nothing else to talk to its peers. A sample is a tick, the tick's time and a
//! fixed-size vector of named signals; what the names are is declared by the model that produces
//! the stream (see [`layout`]), so the bytes on the wire never change shape between rigs.

pub mod clock;
pub mod ipc;
pub mod layout;
pub mod report;
pub mod sample;
pub mod settings;
pub mod stats;
pub mod stop;

pub use layout::Layout;
pub use sample::{
    CONTRACT_VERSION, CommandSample, Frame, FrameError, MAX_SIGNALS, ReferenceSample, SensorSample,
    StatusSample, Stream, TimingSample,
};
pub use settings::{LoopSettings, Mode};
