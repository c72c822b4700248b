//! Simulated rigs: the plant models a loop runs when no drive is connected. A model is its
//! rig's parameters (a value) plus an explicit state and pure functions over them; the
//! [`Plant`] trait wraps both for the loop, so the plant process and the in-process runner
//! execute exactly the same arithmetic.
//!
//! What a rig exchanges with the loop (its signals, inputs, rate) is the rig's description in
//! `hil-rig`; a model here writes its rig's sensor signals in that order and takes its inputs.
//!
//! Timing contract: [`Plant::measure`] gives the sensor sample at `t_k` from the state at `t_k`;
//! [`Plant::advance`] integrates over `[t_k, t_k+1)` holding command k constant (zero-order hold).

pub mod axis;
pub mod ells;
pub mod emps;
pub mod friction;
pub mod positioning;

use hil_rig::{RigConfig, RigError};
use hil_services::Layout;

/// A simulated rig as the loop drives it.
pub trait Plant: Send {
    /// Sensor sample k into `out`, in the order of the rig's sensor signals.
    fn measure(&self, tick: u64, out: &mut [f64]);
    /// The truth at t_k into `out`, in the order of the rig's truth signals.
    fn truth(&self, out: &mut [f64]);
    /// Integrates over one tick with the actuator inputs `command` held; `reference` is the
    /// scenario's sample k, from which the disturbances the model bound are read.
    fn advance(&mut self, command: &[f64], reference: &[f64]);
}

/// The simulated plant of `rig` at sample time `dt_s`; `seed` seeds its noise sources; the
/// rig's disturbances are bound by name to the scenario's `reference` layout.
pub fn build(
    rig: &RigConfig,
    reference: &Layout,
    dt_s: f64,
    seed: u64,
) -> Result<Box<dyn Plant>, RigError> {
    Ok(match rig {
        RigConfig::Emps(r) => Box::new(emps::EmpsPlant::new(r.clone(), dt_s)?.bound(reference)),
        RigConfig::EmpsLqg(r) => {
            Box::new(positioning::PositioningPlant::new(r.clone(), dt_s, seed)?.bound(reference))
        }
        RigConfig::Ells(r) => {
            Box::new(ells::EllsPlant::new(r.clone(), dt_s, seed)?.bound(reference))
        }
    })
}
