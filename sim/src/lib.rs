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
pub mod described;
pub mod ells;
pub mod emps;
pub mod friction;
pub mod positioning;
pub mod servo;

use hil_contract::Layout;
use hil_rig::{RigConfig, RigError};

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
        RigConfig::Described(r) => Box::new(described::DescribedAxis::new(r, dt_s)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each model fills exactly its rig's sensor and truth signals: the loop hands it slices of
    /// the rig's lengths, so a model that wrote more would panic and one that wrote fewer would
    /// leave NaN.
    #[test]
    fn every_model_writes_its_rigs_signals() {
        let described: hil_rig::described::DescribedRig = toml::from_str(
            r#"
            name = "lab-axis"
            rate_hz = 1000
            tracked = "position_m"
            sensor = [{ name = "position_m", unit = "m" }, { name = "motor_current_a", unit = "A" }]
            inputs = [{ name = "vir_v", unit = "V" }]
            "#,
        )
        .unwrap();
        for rig in [
            RigConfig::Emps(Default::default()),
            RigConfig::EmpsLqg(Default::default()),
            RigConfig::Ells(Default::default()),
            RigConfig::Described(described),
        ] {
            let signals = rig.signals();
            let reference = Layout::new(["position_m", "velocity_m_s", "acceleration_m_s2"]);
            let dt_s = 1.0 / rig.natural_rate_hz();
            let mut plant = build(&rig, &reference, dt_s, 1).unwrap();
            let mut sensor = vec![f64::NAN; signals.sensor.len()];
            let mut truth = vec![f64::NAN; signals.truth.len()];
            for k in 0..10 {
                plant.advance(&[0.5], &[0.0; 3]);
                plant.measure(k, &mut sensor);
                plant.truth(&mut truth);
            }
            assert!(
                sensor.iter().all(|v| v.is_finite()),
                "{}: {sensor:?}",
                rig.name()
            );
            assert!(
                truth.iter().all(|v| v.is_finite()),
                "{}: {truth:?}",
                rig.name()
            );
        }
    }
}
