//! The EMPS benchmark's controller: a proportional position loop around a proportional
//! velocity loop, `ν = kv·(kp·(q_r − q) − q̇_est)`, with the velocity estimated by a two-tap
//! filter of the encoder, a one-sample computation delay and ±10 V saturation (benchmark PDF,
//! and the authors' Simulink model).

use hil_contract::Layout;
use serde::{Deserialize, Serialize};

use crate::parameters::{self, ParameterError, Tunable, positive};
use crate::{Controller, ControllerError, Needs};

pub const COMMAND_SIGNALS: [&str; 4] = ["vir_v", "nu_v", "velocity_est_m_s", "position_error_m"];
pub const NEEDS: Needs = Needs {
    sensor: &["position_m"],
    reference: &["position_m"],
};

/// What `hil set` may change in a running cascade. The bounds keep a typo from reaching the
/// drive: the benchmark's gains are about 160 1/s and 243 V·s/m, its drive takes ±10 V.
pub const PARAMETERS: [Tunable<CascadeGains>; 3] = [
    positive("kp_1_s", "1/s", 1000.0, |g| &mut g.kp_1_s),
    positive("kv_v_s_m", "V·s/m", 1000.0, |g| &mut g.kv_v_s_m),
    positive("saturation_v", "V", 10.0, |g| &mut g.saturation_v),
];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CascadeGains {
    /// kp, position-loop gain [1/s].
    pub kp_1_s: f64,
    /// kv, velocity-loop gain [V/(m/s)].
    pub kv_v_s_m: f64,
    /// Drive command limit, symmetric [V].
    pub saturation_v: f64,
    /// Whole samples between the computation and its application (the benchmark's unit delay).
    pub delay_samples: u32,
}

impl CascadeGains {
    pub fn validate(&self) -> Result<(), ControllerError> {
        for (name, v) in [
            ("kp_1_s", self.kp_1_s),
            ("kv_v_s_m", self.kv_v_s_m),
            ("saturation_v", self.saturation_v),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControllerError(format!("{name} = {v}: must be positive")));
            }
        }
        if self.delay_samples > 1 {
            return Err(ControllerError(format!(
                "delay_samples = {}: must be 0 or 1",
                self.delay_samples
            )));
        }
        Ok(())
    }
}

impl Default for CascadeGains {
    fn default() -> Self {
        CascadeGains {
            kp_1_s: 160.18,
            kv_v_s_m: 243.45,
            saturation_v: 10.0,
            delay_samples: 1,
        }
    }
}

/// State of the cascade between ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CascadeState {
    previous_position_m: Option<f64>,
    previous_filtered_m: f64,
    /// The computed command waiting out the delay.
    pending_v: f64,
}

/// What one update produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeOutput {
    /// Applied over [t_k, t_k+1): the delayed, saturated command.
    pub vir_v: f64,
    /// Computed from sensor k, before delay and saturation.
    pub nu_v: f64,
    pub velocity_est_m_s: f64,
    pub position_error_m: f64,
}

pub fn update(
    g: &CascadeGains,
    x: &CascadeState,
    position_m: f64,
    reference_m: f64,
    dt_s: f64,
) -> (CascadeState, CascadeOutput) {
    let previous = x.previous_position_m.unwrap_or(position_m);
    let filtered = 0.5 * position_m + 0.5 * previous;
    let previous_filtered = if x.previous_position_m.is_some() {
        x.previous_filtered_m
    } else {
        filtered
    };
    let velocity = (filtered - previous_filtered) / dt_s;
    let error = reference_m - position_m;
    let nu = g.kv_v_s_m * (g.kp_1_s * error - velocity);
    let saturate = |v: f64| v.clamp(-g.saturation_v, g.saturation_v);
    let (applied, pending) = if g.delay_samples == 0 {
        (saturate(nu), 0.0)
    } else {
        (saturate(x.pending_v), nu)
    };
    (
        CascadeState {
            previous_position_m: Some(position_m),
            previous_filtered_m: filtered,
            pending_v: pending,
        },
        CascadeOutput {
            vir_v: applied,
            nu_v: nu,
            velocity_est_m_s: velocity,
            position_error_m: error,
        },
    )
}

pub struct Cascade {
    gains: CascadeGains,
    state: CascadeState,
    dt_s: f64,
    position_index: usize,
    reference_index: usize,
}

impl Cascade {
    pub fn new(
        gains: CascadeGains,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Self, ControllerError> {
        gains.validate()?;
        let err = |e: hil_contract::layout::MissingSignal| ControllerError(e.to_string());
        Ok(Cascade {
            position_index: sensor.require("sensor", "position_m").map_err(err)?,
            reference_index: reference.require("reference", "position_m").map_err(err)?,
            gains,
            state: CascadeState::default(),
            dt_s,
        })
    }
}

impl Controller for Cascade {
    fn update(&mut self, _tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]) {
        let (state, out) = update(
            &self.gains,
            &self.state,
            sensor[self.position_index],
            reference[self.reference_index],
            self.dt_s,
        );
        self.state = state;
        command[..4].copy_from_slice(&[
            out.vir_v,
            out.nu_v,
            out.velocity_est_m_s,
            out.position_error_m,
        ]);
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

    #[test]
    fn delays_by_one_sample_and_saturates() {
        let g = CascadeGains::default();
        let x = CascadeState::default();
        let (x, out0) = update(&g, &x, 0.0, 1e-4, 1e-3);
        assert_eq!(
            out0.vir_v, 0.0,
            "nothing computed before tick 0 is applied at tick 0"
        );
        let expected_nu = 243.45 * 160.18 * 1e-4;
        assert!((out0.nu_v - expected_nu).abs() < 1e-12);
        let (_, out1) = update(&g, &x, 0.0, 1.0, 1e-3);
        assert!((out1.vir_v - expected_nu).abs() < 1e-12);
        assert!(out1.nu_v > 10.0);
        let (_, out2) = update(&g, &update(&g, &x, 0.0, 1.0, 1e-3).0, 0.0, 1.0, 1e-3);
        assert_eq!(out2.vir_v, 10.0);
    }

    #[test]
    fn velocity_estimate_is_the_two_tap_filter() {
        let g = CascadeGains::default();
        let dt = 1e-3;
        let (x, _) = update(&g, &CascadeState::default(), 0.0, 0.0, dt);
        let (x, o1) = update(&g, &x, 1e-4, 0.0, dt);
        // qf: 0 → 0.5e-4: v = 0.05 m/s
        assert!((o1.velocity_est_m_s - 0.05).abs() < 1e-12);
        let (_, o2) = update(&g, &x, 2e-4, 0.0, dt);
        // qf: 0.5e-4 → 1.5e-4: v = 0.1 m/s
        assert!((o2.velocity_est_m_s - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_gain_changed_between_ticks_acts_from_the_next_update_and_keeps_the_state() {
        let layout = Layout::new(["position_m"]);
        let mut c = Cascade::new(CascadeGains::default(), &layout, &layout, 1e-3).unwrap();
        let mut out = [0.0; 4];
        for k in 0..10 {
            c.update(k, &[k as f64 * 1e-5], &[1e-3], &mut out);
        }
        let before = c.state;
        assert_eq!(c.set_parameter(0, 200.0), Ok(160.18));
        c.update(10, &[1e-4], &[1e-3], &mut out);
        let stiffer = CascadeGains {
            kp_1_s: 200.0,
            ..CascadeGains::default()
        };
        let (_, expected) = update(&stiffer, &before, 1e-4, 1e-3, 1e-3);
        assert_eq!(
            out[1], expected.nu_v,
            "the new kp on the state the old one left"
        );
        assert!(c.set_parameter(0, 5000.0).is_err());
        assert!(
            c.set_parameter(2, 12.0).is_err(),
            "beyond the drive's ±10 V"
        );
        assert_eq!(c.gains, stiffer, "a refused change changes nothing");
    }
}
