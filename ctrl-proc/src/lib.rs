//! Controllers: discrete updates at each tick, from sensor k and reference k to command k.
//!
//! A controller never reads a clock and never sees the plant's state: only the signals of the
//! sensor and reference streams, bound by name when it is built. The first
//! [`Controller::actuators`] signals of its command are what the plant applies; the rest are its
//! internal signals (estimates, errors), logged and viewed like any other.

pub mod cascade;

use hil_plant::RigConfig;
use hil_services::Layout;
use serde::{Deserialize, Serialize};

pub trait Controller: Send {
    fn command_layout(&self) -> Layout;
    fn actuators(&self) -> usize;
    fn update(&mut self, tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]);
}

/// `[controller]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum ControllerConfig {
    /// The EMPS benchmark's position/velocity cascade with its one-sample delay.
    #[serde(rename = "cascade")]
    Cascade(cascade::CascadeGains),
}

/// The controller of `hil up --plant sim` when none is named.
pub const DEFAULT_CONTROLLER: &str = "cascade";

#[derive(Debug, thiserror::Error)]
#[error("[controller] {0}")]
pub struct ControllerError(pub String);

impl ControllerConfig {
    pub fn name(&self) -> &'static str {
        match self {
            ControllerConfig::Cascade(_) => "cascade",
        }
    }

    pub fn build(
        &self,
        rig: &RigConfig,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        let _ = rig;
        match self {
            ControllerConfig::Cascade(gains) => Ok(Box::new(cascade::Cascade::new(
                gains.clone(),
                sensor,
                reference,
                dt_s,
            )?)),
        }
    }
}
