//! EtherCAT for hil, the SubDevice's side: what a MainDevice sees of a drive on the bus.
//!
//! - [`wire`]: frames and datagrams, checked whole before they are served;
//! - [`esc`]: the SubDevice controller in software (registers, SII, sync managers, FMMUs, AL
//!   state machine, distributed-clock time, mailbox) around an [`esc::Application`];
//! - [`od`], [`coe`], [`sdo_info`]: the object dictionary, its SDO server and its SDO
//!   Information service;
//! - [`sii`]: the EEPROM image;
//! - [`servo`]: the CiA 402 servo's objects and the mapping a loop uses;
//! - [`esi`]: a drive's ESI file (identity, CoE, dictionary, PDOs, DC modes) and the PDOs
//!   chosen from it for what a loop needs; [`described`]: the dictionary of the drive a
//!   file describes, for the emulated drive to be that drive;
//! - [`socket`]: a raw Ethernet socket for EtherType 0x88A4 on one interface;
//! - [`maindevice`] (feature `maindevice`): the bus on `ethercrab`'s MainDevice, for the
//!   bridge and the benchmarks, and [`scan`]: what is on a bus, and whether a loop can run on
//!   its drive. The emulated drive does not link it.

pub mod coe;
pub mod described;
pub mod esc;
pub mod esi;
#[cfg(feature = "maindevice")]
pub mod maindevice;
pub mod od;
#[cfg(feature = "maindevice")]
pub mod scan;
pub mod sdo_info;
pub mod servo;
pub mod sii;
pub mod socket;
pub mod wire;
