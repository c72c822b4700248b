//! The drive link: how a hardware bridge and a drive talk, cycle by cycle.
//!
//! - [`frame`]: the one wire frame (fixed size, checksummed) and its decoder;
//! - [`cia402`]: the drive state machine both ends agree on;
//! - [`transport`]: what carries frames (UDP here; EtherCAT or CAN beside it);
//! - [`sequence`]: lost, duplicated and reordered feedback, counted exactly;
//! - [`session`]: the bridge's side of a session (configure, enable, cycle, stop).
//!
//! Protocol only: the drive's side as a simulated rig is `hil-drive-emu`.
//!
//! `docs/drive-link.md` is the protocol as a drive implementer would read it.

pub mod cia402;
pub mod config;
pub mod frame;
pub mod sequence;
pub mod session;
pub mod transport;

pub use cia402::OperatingMode;
pub use config::{
    DriveConfig, ETHERCAT_TIMING_SIGNALS, LINK_TIMING_SIGNALS, ObjectMap, ObjectType, OnFault,
    SyncMode,
};
pub use frame::{DecodeError, FRAME_BYTES, Kind, LinkFrame};
pub use transport::{DriveUrl, Transport};
