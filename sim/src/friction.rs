//! The LuGre model in time: its bristle state advanced over a step (the parameters and the
//! static curve are `hil_rig::friction`'s).
//!
//! The bristle equation is stiff at speed (`σ0·|v|/g` reaches 10⁵–10⁶ 1/s), so `z` is advanced
//! exactly for the step's velocity, `z(h) = z∞ + (z − z∞)·e^{−a·h}`, instead of by an explicit
//! formula that would need nanosecond steps. `ż` in `F` is the step's mean rate, so the
//! dissipated work is consistent with the step.

use hil_rig::friction::{Levels, LuGreParams, stribeck};

/// Internal state: bristle deflection and the remembered velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LuGreState {
    pub z: f64,
    pub memory_velocity: f64,
}

/// Advances the state over `h` at velocity `v` with the given levels (scaled by the caller,
/// e.g. with a normal load), and returns the friction force over the step, opposing motion.
pub fn step(p: &LuGreParams, levels: Levels, x: &mut LuGreState, v: f64, h: f64) -> f64 {
    if p.memory_s > 0.0 {
        let w = -(-h / p.memory_s).exp_m1();
        x.memory_velocity += (v - x.memory_velocity) * w;
    } else {
        x.memory_velocity = v;
    }
    let g = stribeck(levels, x.memory_velocity);
    let rate = p.sigma0 * v.abs() / g;
    let z0 = x.z;
    x.z = if rate * h < 1e-12 {
        z0 + v * h
    } else {
        let z_inf = v / rate;
        z_inf + (z0 - z_inf) * (-rate * h).exp()
    };
    let z_dot = (x.z - z0) / h;
    p.sigma0 * x.z + p.sigma1 * z_dot + levels.viscous * v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> LuGreParams {
        LuGreParams {
            sigma0: 30.0,
            sigma1: 0.03,
            memory_s: 0.0,
            positive: Levels {
                coulomb: 0.022,
                stribeck_peak: 0.028,
                viscous: 3e-5,
                stribeck_velocity: 3.0,
            },
            negative: Levels {
                coulomb: 0.020,
                stribeck_peak: 0.025,
                viscous: 4e-5,
                stribeck_velocity: 2.0,
            },
        }
    }

    #[test]
    fn steady_sliding_gives_the_stribeck_curve_plus_viscous() {
        let p = params();
        for v in [-50.0, -2.0, 0.5, 3.0, 100.0] {
            let mut x = LuGreState::default();
            let mut f = 0.0;
            for _ in 0..20_000 {
                f = step(&p, p.levels(v), &mut x, v, 1e-5);
            }
            let levels = p.levels(v);
            let expected = v.signum() * stribeck(levels, v) + levels.viscous * v;
            assert!((f - expected).abs() < 1e-9, "v {v}: {f} vs {expected}");
        }
    }

    #[test]
    fn presliding_behaves_as_a_spring() {
        // A displacement much smaller than g/σ0 is resisted elastically: F ≈ σ0·Δ.
        let p = params();
        let mut x = LuGreState::default();
        let (v, h) = (1e-3, 1e-5);
        let mut f = 0.0;
        for _ in 0..100 {
            f = step(&p, p.levels(v), &mut x, v, h);
        }
        let displacement = v * h * 100.0;
        let spring = f - p.sigma1 * v;
        assert!(
            (spring - p.sigma0 * displacement).abs() < 0.01 * spring,
            "{f}"
        );
    }

    #[test]
    fn memory_makes_friction_lag_the_velocity() {
        // Decelerating through the Stribeck region: with memory, the remembered velocity is
        // higher than the present one, so friction is lower than on the way up.
        let mut p = params();
        p.memory_s = 0.01;
        let mut x = LuGreState::default();
        let h = 1e-5;
        let mut up = Vec::new();
        let mut down = Vec::new();
        let n = 20_000;
        for i in 0..=n {
            let v = 10.0 * i as f64 / n as f64;
            up.push(step(&p, p.levels(v), &mut x, v, h));
        }
        for i in (0..=n).rev() {
            let v = 10.0 * i as f64 / n as f64;
            down.push(step(&p, p.levels(v), &mut x, v, h));
        }
        down.reverse();
        let at = n / 10; // v = 1.0
        assert!(down[at] < up[at] - 1e-4, "{} vs {}", down[at], up[at]);
    }
}
