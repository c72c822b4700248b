//! Plant models. A model is parameters (a value) plus an explicit state struct and pure
//! functions over them; the [`Plant`] trait wraps both for the loop, so the plant process and
//! the in-process runner execute exactly the same arithmetic.
//!
//! Timing contract: [`Plant::measure`] gives the sensor sample at `t_k` from the state at `t_k`;
//! [`Plant::advance`] integrates over `[t_k, t_k+1)` holding command k constant (zero-order hold).

pub mod effects;
pub mod ells;
pub mod emps;
pub mod friction;
pub mod positioning;

use hil_services::Layout;
use serde::{Deserialize, Serialize};

/// A plant as the loop drives it.
pub trait Plant: Send {
    fn sensor_layout(&self) -> Layout;
    /// How many leading signals of a command sample are actuator inputs of this plant.
    fn inputs(&self) -> usize;
    /// Binds the exogenous inputs this plant knows to signals of the scenario, by name, and
    /// says which it bound.
    fn bind_disturbances(&mut self, reference: &Layout) -> Vec<&'static str>;
    /// The signal the loop's tracking error is measured on, with the reference's
    /// `position_m`-style signal of the same name.
    fn tracked_signal(&self) -> &'static str;
    fn measure(&self, tick: u64, out: &mut [f64]);
    fn advance(&mut self, command: &[f64], reference: &[f64]);
}

/// `[rig]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum RigConfig {
    /// The EMPS benchmark axis (ONERA/LS2N), rigid, with Coulomb and viscous friction.
    #[serde(rename = "emps")]
    Emps(emps::EmpsParams),
    /// The positioning system of the LQG friction compensation study: two masses coupled
    /// elastically, ball screw, LuGre friction with memory, tachometer and encoder.
    #[serde(rename = "emps-lqg")]
    EmpsLqg(positioning::PositioningParams),
    /// The electric linear load simulator of the OBAC study: force control against a moving
    /// actuator under test, improved LuGre friction with load effect.
    #[serde(rename = "ells")]
    Ells(ells::EllsParams),
}

/// The rig of `hil up --plant sim` when none is named.
pub const DEFAULT_RIG: &str = "emps";

#[derive(Debug, thiserror::Error)]
#[error("[rig] {0}")]
pub struct RigError(pub String);

impl RigConfig {
    pub fn name(&self) -> &'static str {
        match self {
            RigConfig::Emps(_) => "emps",
            RigConfig::EmpsLqg(_) => "emps-lqg",
            RigConfig::Ells(_) => "ells",
        }
    }

    /// The rig's own sample rate, used when the loop's configuration names none.
    pub fn natural_rate_hz(&self) -> f64 {
        match self {
            RigConfig::Emps(_) => 1000.0,
            RigConfig::EmpsLqg(_) => positioning::RATE_HZ,
            RigConfig::Ells(_) => ells::RATE_HZ,
        }
    }

    /// The plant at sample time `dt_s`; `seed` seeds its noise sources.
    pub fn build(&self, dt_s: f64, seed: u64) -> Result<Box<dyn Plant>, RigError> {
        match self {
            RigConfig::Emps(params) => Ok(Box::new(emps::EmpsPlant::new(params.clone(), dt_s)?)),
            RigConfig::EmpsLqg(params) => Ok(Box::new(positioning::PositioningPlant::new(
                params.clone(),
                dt_s,
                seed,
            )?)),
            RigConfig::Ells(params) => {
                Ok(Box::new(ells::EllsPlant::new(params.clone(), dt_s, seed)?))
            }
        }
    }
}
