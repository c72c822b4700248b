//! MCAP recordings of a loop.
//!
//! One channel per stream, topic `/hil/<loop>/<stream>`, schema `ros2msg` with `cdr` messages:
//! the encoding Foxglove, PlotJuggler, Rerun's MCAP importer and the Python `mcap_ros2` decoder
//! all read as typed fields. Each message is `uint64 tick`, `float64 time_s`, then one
//! `float64` per signal of the stream's layout. Log and publish time are the tick's time of
//! validity, so a lockstep recording is a pure function of its configuration.

pub mod join;
pub mod parts;
pub mod reader;
pub mod recover;
pub mod replay;
pub mod views;
pub mod writer;

pub use reader::{Recording, RecordingError};
pub use recover::{Recovered, recover};
pub use writer::{RecordError, Recorder};
