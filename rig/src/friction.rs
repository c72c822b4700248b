//! Friction as the rigs' papers describe it: the LuGre model (Canudas de Wit, Olsson, Åström,
//! Lischinsky 1995) with direction-dependent levels and frictional memory.
//!
//! `ż = v − σ0·|v|·z / g(v)`, `F = σ0·z + σ1·ż + σ2·v`, with `g` and `σ2` per direction,
//! `g(v) = Fc + (Fs − Fc)·exp(−(v_m/vs)²)`, where `v_m` is the velocity seen through a
//! first-order lag of time constant `τ_m`: the Stribeck curve is then traversed with a delay,
//! which is the frictional memory (hysteresis of friction against velocity) of Hess and Soom.
//!
//! The parameters and the static curve `g` live here, where controllers and identification
//! read them; advancing the bristle state in time is the simulation's (`hil_sim::friction`).

use serde::{Deserialize, Serialize};

/// The static friction curve of one direction, as magnitudes: `g(v)` and the viscous term.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Levels {
    pub coulomb: f64,
    /// The peak of the Stribeck curve at zero speed (the break-away level).
    pub stribeck_peak: f64,
    /// σ2, viscous friction [force per unit velocity].
    pub viscous: f64,
    /// vs, Stribeck velocity.
    pub stribeck_velocity: f64,
}

impl Levels {
    fn validate(&self, prefix: &str) -> Result<(), String> {
        let checks = [
            ("coulomb", self.coulomb, true),
            ("stribeck_peak", self.stribeck_peak, true),
            ("viscous", self.viscous, false),
            ("stribeck_velocity", self.stribeck_velocity, true),
        ];
        for (name, v, strictly) in checks {
            let ok = v.is_finite() && if strictly { v > 0.0 } else { v >= 0.0 };
            if !ok {
                let need = if strictly {
                    "positive"
                } else {
                    "zero or positive"
                };
                return Err(format!("{prefix}{name} = {v}: must be {need}"));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LuGreParams {
    /// σ0, bristle stiffness [force per unit displacement].
    pub sigma0: f64,
    /// σ1, bristle damping [force per unit velocity].
    pub sigma1: f64,
    /// τ_m, lag of the velocity that the Stribeck curve sees; 0 = no memory [s].
    pub memory_s: f64,
    pub positive: Levels,
    pub negative: Levels,
}

impl LuGreParams {
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        for (name, v, strictly) in [
            ("sigma0", self.sigma0, true),
            ("sigma1", self.sigma1, false),
            ("memory_s", self.memory_s, false),
        ] {
            let ok = v.is_finite() && if strictly { v > 0.0 } else { v >= 0.0 };
            if !ok {
                let need = if strictly {
                    "positive"
                } else {
                    "zero or positive"
                };
                return Err(format!("{prefix}{name} = {v}: must be {need}"));
            }
        }
        self.positive.validate(&format!("{prefix}positive."))?;
        self.negative.validate(&format!("{prefix}negative."))
    }

    /// The levels for motion in the direction of `v` (`v = 0` counts as positive).
    pub fn levels(&self, v: f64) -> Levels {
        if v < 0.0 {
            self.negative
        } else {
            self.positive
        }
    }
}

/// The Stribeck curve `g(v)` for the given levels, always positive.
pub fn stribeck(levels: Levels, v: f64) -> f64 {
    let r = v / levels.stribeck_velocity;
    levels.coulomb + (levels.stribeck_peak - levels.coulomb) * (-r * r).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stribeck_curve_falls_from_the_peak_to_coulomb() {
        let l = Levels {
            coulomb: 0.022,
            stribeck_peak: 0.028,
            viscous: 3e-5,
            stribeck_velocity: 3.0,
        };
        assert_eq!(stribeck(l, 0.0), 0.028);
        // At v = vs the excess is e^-1 of the peak's.
        assert!((stribeck(l, 3.0) - (0.022 + 0.006 * (-1.0f64).exp())).abs() < 1e-15);
        assert!((stribeck(l, 300.0) - 0.022).abs() < 1e-15);
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = LuGreParams {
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
        };
        assert!(p.validate("friction.").is_ok());
        p.sigma0 = 0.0;
        assert!(
            p.validate("friction.")
                .unwrap_err()
                .contains("friction.sigma0")
        );
    }
}
