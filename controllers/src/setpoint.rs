//! The controller of an axis whose drive closes its own loops (CiA 402 CSP, CSV): it sends the
//! drive set points from the reference, as a motion controller (a PLC's axis, a CNC's
//! interpolator) does.
//!
//! - `position_setpoint` (CSP): `target_position_k = r_k`; the drive's position loop does the
//!   rest.
//! - `velocity_setpoint` (CSV): `target_velocity_k = (r_k − r_k−1)/dt + kp·(r_k − y_k)`, a
//!   proportional position loop with the reference's own rate as feed-forward, around the
//!   drive's velocity loop.
//!
//! Both also publish the following error `r_k − y_k`.

use hil_contract::Layout;
use serde::{Deserialize, Serialize};

use crate::parameters::{self, ParameterError, Tunable, positive};
use crate::{Controller, ControllerError, Needs};

pub const POSITION_COMMAND_SIGNALS: [&str; 2] = ["target_position", "following_error"];
pub const VELOCITY_COMMAND_SIGNALS: [&str; 2] = ["target_velocity", "following_error"];
pub const NEEDS: Needs = Needs {
    sensor: &["position_m"],
    reference: &["position_m"],
};

/// What `hil set` may change in a running set-point controller.
pub const PARAMETERS: [Tunable<SetpointGains>; 1] =
    [positive("kp_1_s", "1/s", 1000.0, |g| &mut g.kp_1_s)];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SetpointGains {
    /// Position loop gain of `velocity_setpoint` [1/s] (`position_setpoint` leaves the
    /// position loop to the drive).
    pub kp_1_s: f64,
}

impl Default for SetpointGains {
    fn default() -> Self {
        // The crossover of the default drive tuning's own position loop (`hil_sim::servo`).
        SetpointGains { kp_1_s: 25.0 }
    }
}

impl SetpointGains {
    pub fn validate(&self) -> Result<(), ControllerError> {
        if !(self.kp_1_s.is_finite() && self.kp_1_s > 0.0) {
            return Err(ControllerError(format!(
                "kp_1_s = {}: must be positive",
                self.kp_1_s
            )));
        }
        Ok(())
    }
}

/// Which set point the drive takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Position,
    Velocity,
}

pub struct Setpoint {
    target: Target,
    gains: SetpointGains,
    dt_s: f64,
    position_index: usize,
    reference_index: usize,
    last_reference: Option<f64>,
}

impl Setpoint {
    pub fn new(
        target: Target,
        gains: SetpointGains,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Setpoint, ControllerError> {
        gains.validate()?;
        let err = |e: hil_contract::layout::MissingSignal| ControllerError(e.to_string());
        Ok(Setpoint {
            position_index: sensor.require("sensor", NEEDS.sensor[0]).map_err(err)?,
            reference_index: reference
                .require("reference", NEEDS.reference[0])
                .map_err(err)?,
            target,
            gains,
            dt_s,
            last_reference: None,
        })
    }
}

impl Controller for Setpoint {
    fn update(&mut self, _tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]) {
        let r = reference[self.reference_index];
        let error = r - sensor[self.position_index];
        let set_point = match self.target {
            Target::Position => r,
            Target::Velocity => {
                let feed_forward = (r - self.last_reference.unwrap_or(r)) / self.dt_s;
                feed_forward + self.gains.kp_1_s * error
            }
        };
        self.last_reference = Some(r);
        command[..2].copy_from_slice(&[set_point, error]);
    }

    fn set_parameter(&mut self, index: usize, value: f64) -> Result<f64, ParameterError> {
        let (gains, old) = parameters::changed(&PARAMETERS, &self.gains, index, value)?;
        self.gains = gains;
        Ok(old)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(target: Target) -> Setpoint {
        let layout = Layout::new(["position_m"]);
        Setpoint::new(target, SetpointGains::default(), &layout, &layout, 0.001).unwrap()
    }

    #[test]
    fn a_position_set_point_is_the_reference() {
        let mut c = build(Target::Position);
        let mut command = [0.0; 2];
        c.update(0, &[0.001], &[0.003], &mut command);
        assert_eq!(command, [0.003, 0.002]);
    }

    #[test]
    fn a_velocity_set_point_is_the_references_rate_plus_a_position_correction() {
        let mut c = build(Target::Velocity);
        let mut command = [0.0; 2];
        // Tick 0: no rate yet; 25·0.002 = 0.05.
        c.update(0, &[0.001], &[0.003], &mut command);
        assert!((command[0] - 0.05).abs() < 1e-12);
        // Tick 1: the reference moved 1 µm in 1 ms (1 mm/s), error 1 µm: 0.001 + 25e-6.
        c.update(1, &[0.003], &[0.003001], &mut command);
        assert!((command[0] - (0.001 + 25.0 * 1e-6)).abs() < 1e-12);
        assert!((command[1] - 1e-6).abs() < 1e-15);
    }
}
