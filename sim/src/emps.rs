//! The EMPS axis: a DC motor and ball screw moving a carriage, seen from the load side,
//! `M q̈ = gτ·u − Fv·q̇ − Fc·sign(q̇) − offset` (Janot, Gautier, Brunot, 2019).
//!
//! Between ticks the drive force is constant, so the motion is solved exactly, piece by piece:
//! while sliding in one direction the equation is linear; when the velocity reaches zero the
//! axis sticks unless the drive force exceeds the Coulomb level. No chattering from a bare
//! `sign()`, and no step-size parameter.

use hil_contract::Layout;
use hil_rig::RigError;
use hil_rig::emps::{EmpsNominal, EmpsRig};

use crate::Plant;
use crate::axis::{Axis, AxisState};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmpsState {
    pub position_m: f64,
    pub velocity_m_s: f64,
}

/// The state after `dt_s` under a constant drive force `gτ·u_v` (the motion is exact).
pub fn step(p: &EmpsNominal, x: &EmpsState, u_v: f64, dt_s: f64) -> EmpsState {
    let drive_n = p.drive_gain_n_v * u_v - p.offset_n;
    let (mut q, mut v) = (x.position_m, x.velocity_m_s);
    let mut remaining = dt_s;
    // Each pass ends at the step's end or at a velocity reversal; two reversals within one
    // step cannot happen with constant force, the bound is a guard.
    for _ in 0..4 {
        if remaining <= 0.0 {
            break;
        }
        let direction = if v != 0.0 {
            v.signum()
        } else if drive_n.abs() > p.coulomb_n {
            drive_n.signum()
        } else {
            break; // stuck: static friction balances the drive
        };
        let slide = Slide::new(p, v, drive_n - p.coulomb_n * direction, direction);
        match slide.stop_time().filter(|&t| t < remaining) {
            Some(t) => {
                q += slide.at(t).0;
                v = 0.0;
                remaining -= t;
            }
            None => {
                let (dq, v_end) = slide.at(remaining);
                q += dq;
                v = v_end;
                remaining = 0.0;
            }
        }
    }
    EmpsState {
        position_m: q,
        velocity_m_s: v,
    }
}

/// Motion while sliding in one direction under a constant non-viscous force.
struct Slide {
    v0: f64,
    /// Acceleration without the viscous term [m/s²].
    a: f64,
    /// Fv / M [1/s].
    lambda: f64,
    decelerating: bool,
}

impl Slide {
    fn new(p: &EmpsNominal, v0: f64, force_n: f64, direction: f64) -> Slide {
        Slide {
            v0,
            a: force_n / p.mass_kg,
            lambda: p.viscous_n_s_m / p.mass_kg,
            decelerating: v0 != 0.0 && force_n * direction < 0.0,
        }
    }

    /// When the velocity reaches zero, if it does.
    fn stop_time(&self) -> Option<f64> {
        if !self.decelerating {
            return None;
        }
        if self.lambda == 0.0 {
            return Some(-self.v0 / self.a);
        }
        let v_inf = self.a / self.lambda;
        Some(((self.v0 - v_inf) / -v_inf).ln() / self.lambda)
    }

    /// Displacement and velocity after t.
    fn at(&self, t: f64) -> (f64, f64) {
        if self.lambda == 0.0 {
            return (self.v0 * t + 0.5 * self.a * t * t, self.v0 + self.a * t);
        }
        let v_inf = self.a / self.lambda;
        // (1 − e^{−λt})/λ without cancellation for small λt.
        let integral = -(-self.lambda * t).exp_m1() / self.lambda;
        let decay = (-self.lambda * t).exp();
        (
            v_inf * t + (self.v0 - v_inf) * integral,
            v_inf + (self.v0 - v_inf) * decay,
        )
    }
}

/// Incremental encoder: counts of `step` metres, nearest count.
pub fn encoder(position_m: f64, step_m: f64) -> f64 {
    if step_m > 0.0 {
        (position_m / step_m).round() * step_m
    } else {
        position_m
    }
}

pub struct EmpsPlant {
    rig: EmpsRig,
    state: EmpsState,
    /// The axis with its effects, when it has any.
    with_effects: Option<(Axis, AxisState)>,
    dt_s: f64,
    disturbance_index: Option<usize>,
    load_index: Option<usize>,
    /// The commands on their way to the drive, oldest first (with an input delay).
    in_flight: std::collections::VecDeque<f64>,
}

impl EmpsPlant {
    pub fn new(rig: EmpsRig, dt_s: f64) -> Result<Self, RigError> {
        rig.validate()?;
        let start = rig.simulated.initial_position_m;
        let with_effects = (!rig.simulated.effects.is_empty())
            .then(|| (Axis::of_emps(&rig), AxisState::at_rest(start)));
        Ok(EmpsPlant {
            state: EmpsState {
                position_m: start,
                velocity_m_s: 0.0,
            },
            with_effects,
            rig,
            dt_s,
            disturbance_index: None,
            load_index: None,
            in_flight: std::collections::VecDeque::new(),
        })
    }

    /// Binds the disturbances of `hil_rig::emps::DISTURBANCES` the scenario has.
    pub fn bound(mut self, reference: &Layout) -> Self {
        // Added to the saturated command before the drive gain, as in the benchmark's model.
        self.disturbance_index = reference.position("input_disturbance_v");
        // An external force on the carriage, positive along positive motion.
        self.load_index = reference.position("load_force_n");
        self
    }

    pub fn state(&self) -> EmpsState {
        self.state
    }
}

impl Plant for EmpsPlant {
    fn measure(&self, _tick: u64, out: &mut [f64]) {
        out[0] = encoder(self.state.position_m, self.rig.nominal.encoder_step_m);
    }

    fn truth(&self, out: &mut [f64]) {
        out[0] = self.state.position_m;
        out[1] = self.state.velocity_m_s;
    }

    fn advance(&mut self, command: &[f64], reference: &[f64]) {
        let n = &self.rig.nominal;
        let disturbance_v = self.disturbance_index.map_or(0.0, |i| reference[i]);
        let load_n = self.load_index.map_or(0.0, |i| reference[i]);
        let mut u_v = command[0] + disturbance_v;
        if n.input_delay_samples > 0 {
            if self.in_flight.is_empty() {
                self.in_flight
                    .extend(std::iter::repeat_n(u_v, n.input_delay_samples));
            }
            self.in_flight.push_back(u_v);
            u_v = self.in_flight.pop_front().unwrap_or(u_v);
        }
        match &mut self.with_effects {
            Some((axis, x)) => {
                axis.step(x, n.drive_gain_n_v * u_v, load_n, self.dt_s);
                self.state = EmpsState {
                    position_m: x.position_m,
                    velocity_m_s: x.velocity_m_s,
                };
            }
            None => {
                // The exact solution has the offset inside the drive force.
                let load_v = load_n / n.drive_gain_n_v;
                self.state = step(n, &self.state, u_v + load_v, self.dt_s);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> EmpsNominal {
        EmpsNominal::default()
    }

    #[test]
    fn sticks_while_the_drive_force_is_below_coulomb() {
        let p = params();
        let x = EmpsState {
            position_m: 0.1,
            velocity_m_s: 0.0,
        };
        // gτ·u − offset = 35.15·0.4 + 3.16 = 17.2 N < Fc = 20.4 N
        let y = step(&p, &x, 0.4, 1e-3);
        assert_eq!(y, x);
        let y = step(&p, &x, 0.7, 1e-3);
        assert!(y.velocity_m_s > 0.0 && y.position_m > x.position_m);
    }

    #[test]
    fn comes_to_rest_exactly_instead_of_chattering() {
        let p = params();
        let mut x = EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.05,
        };
        for _ in 0..2000 {
            x = step(&p, &x, 0.0, 1e-3);
        }
        assert_eq!(x.velocity_m_s, 0.0);
        assert!(x.position_m > 0.0);
    }

    #[test]
    fn sliding_matches_the_closed_form_steady_state() {
        let p = params();
        let mut x = EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.0,
        };
        let u = 3.0;
        // 30 s is about 64 time constants M/Fv: the transient is below 1e-27 of v∞.
        for _ in 0..30_000 {
            x = step(&p, &x, u, 1e-3);
        }
        let v_inf = (p.drive_gain_n_v * u - p.offset_n - p.coulomb_n) / p.viscous_n_s_m;
        assert!((x.velocity_m_s - v_inf).abs() < 1e-12, "{x:?} vs {v_inf}");
    }

    #[test]
    fn one_step_equals_many_small_steps() {
        let p = params();
        let x = EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.01,
        };
        let big = step(&p, &x, -2.0, 1e-2);
        let mut small = x;
        for _ in 0..100 {
            small = step(&p, &small, -2.0, 1e-4);
        }
        assert!((big.position_m - small.position_m).abs() < 1e-12);
        assert!((big.velocity_m_s - small.velocity_m_s).abs() < 1e-12);
    }

    #[test]
    fn encoder_quantises_to_counts() {
        assert_eq!(encoder(1.234_567_89e-3, 5e-8), (24691.0_f64).round() * 5e-8);
    }
}
