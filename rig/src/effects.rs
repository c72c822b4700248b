//! Effects beyond the EMPS axis's declared model `M q̈ = τ − Fv q̇ − Fc sign(q̇) − offset`, as
//! `hil ident --data` finds them in a record and writes them back into the rig
//! (`[[rig.effects]]`).
//!
//! Each effect has one definition here, used both ways. For identification: its regressors,
//! because the force it adds is linear in its coefficients once its shape (a Stribeck speed, a
//! ripple period, a resonance, a gap, a pre-sliding distance) is fixed. For simulation: the same
//! force on the moving axis (`hil_sim::axis` integrates it). Pointwise effects are functions of where the axis is ([`Point`]);
//! the dynamic ones (`compliance`, `backlash`, `lugre`) carry state, and their regressors come
//! from running the measured motion through that state ([`dynamic_regressors`]).

use serde::{Deserialize, Serialize};

/// Where the axis is: what a pointwise term depends on.
#[derive(Debug, Clone, Copy, Default)]
pub struct Point {
    pub q: f64,
    pub qd: f64,
    pub qdd: f64,
    /// A measured external force on the axis [N].
    pub load: f64,
}

/// The declared terms and the pointwise effects, with their coefficients' names.
pub const POINTWISE: [&str; 11] = [
    "inertia",
    "viscous",
    "coulomb",
    "offset",
    "asymmetric_viscous",
    "asymmetric_coulomb",
    "stribeck",
    "position_ripple",
    "position_spring",
    "quadratic_drag",
    "load_coulomb",
];

/// The effects with state of their own.
pub const DYNAMIC: [&str; 3] = ["compliance", "backlash", "lugre"];

/// A pointwise term's coefficient names and its regressors at `x` (up to two), for the shape
/// parameter `p` where it has one. `None`: not a pointwise term.
pub fn regressors(term: &str, p: f64, x: Point) -> Option<(&'static [&'static str], [f64; 2])> {
    let sign = sign0(x.qd);
    let pos = if x.qd > 0.0 { 1.0 } else { 0.0 };
    let neg = if x.qd < 0.0 { 1.0 } else { 0.0 };
    let phase = std::f64::consts::TAU * x.q / p;
    Some(match term {
        "inertia" => (&["mass"], [x.qdd, 0.0]),
        "viscous" => (&["viscous"], [x.qd, 0.0]),
        "coulomb" => (&["coulomb"], [sign, 0.0]),
        "offset" => (&["offset"], [1.0, 0.0]),
        "asymmetric_viscous" => (&["viscous_difference"], [x.qd.abs(), 0.0]),
        "asymmetric_coulomb" => (&["coulomb_positive", "coulomb_negative"], [pos, -neg]),
        "stribeck" => (
            &["stribeck_peak_minus_coulomb"],
            [sign * (-(x.qd / p).powi(2)).exp(), 0.0],
        ),
        "position_ripple" => (&["ripple_sin", "ripple_cos"], [phase.sin(), phase.cos()]),
        "position_spring" => (&["stiffness"], [x.q, 0.0]),
        "quadratic_drag" => (&["quadratic"], [x.qd * x.qd.abs(), 0.0]),
        "load_coulomb" => (&["coulomb_per_load"], [x.load.abs() * sign, 0.0]),
        _ => return None,
    })
}

/// A dynamic effect's coefficient names and regressor columns over a trajectory sampled every
/// `dt_s` (position, velocity, acceleration of the measured side), for its shape `shape`.
///
/// - `compliance` (shape: resonance [Hz], damping ratio): a load mass m₂ on a spring behind the
///   measured side, which moves as `q₂ = H(s)·q` with `H = (2ζωs + ω²)/(s² + 2ζωs + ω²)`; the
///   drive force is `M q̈ + m₂ (q̈₂ − q̈)`, M the whole moving mass.
/// - `backlash` (shape: gap [m], contact resonance [Hz]): the same load mass, but its spring
///   only acts once the gap is closed; while the gap is crossed the load coasts on, and the
///   measured side moves with its own mass alone. The contact's damping ratio is fixed at
///   [`CONTACT_DAMPING`].
/// - `lugre` (shape: pre-sliding distance δ = Fc/σ₀ [m]): the Coulomb level carried by
///   bristles, `ẇ = (q̇ − |q̇| w)/δ`, force `a·w + σ₁·(q̇ − |q̇| w)` in place of `a·sign(q̇)`.
pub fn dynamic_regressors(
    term: &str,
    shape: &[f64],
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    dt_s: f64,
) -> Option<(&'static [&'static str], Vec<Vec<f64>>)> {
    let n = q.len();
    let coupling = match (term, shape) {
        ("compliance", &[frequency_hz, damping_ratio]) => Some((frequency_hz, damping_ratio, 0.0)),
        ("backlash", &[gap_m, frequency_hz]) => Some((frequency_hz, CONTACT_DAMPING, gap_m)),
        _ => None,
    };
    match (term, shape) {
        ("compliance" | "backlash", _) => {
            let (frequency_hz, damping_ratio, gap_m) = coupling?;
            let w = std::f64::consts::TAU * frequency_hz;
            let coupling = Coupling {
                w,
                zeta: damping_ratio,
                gap_m,
            };
            if gap_m == 0.0 {
                return Some((
                    &["load_mass"],
                    vec![compliant_column(w, damping_ratio, q, qdd, dt_s)],
                ));
            }
            let mut load = Load::at_rest(q[0], qd[0]);
            let sub = substeps(w, dt_s);
            let mut positions = Vec::with_capacity(n);
            for k in 0..n {
                positions.push(load.q);
                let next = (k + 1).min(n - 1);
                for i in 0..sub {
                    // The measured side between samples, linearly.
                    let f = (i as f64 + 0.5) / sub as f64;
                    let (qm, vm) = (q[k] + f * (q[next] - q[k]), qd[k] + f * (qd[next] - qd[k]));
                    load.advance(&coupling, qm, vm, dt_s / sub as f64);
                }
            }
            Some((&["load_mass"], vec![accelerations(&positions, qdd, dt_s)]))
        }
        ("lugre", &[presliding_m]) => {
            let mut w = 0.0;
            let mut level = Vec::with_capacity(n);
            let mut damping = Vec::with_capacity(n);
            for &v in qd {
                level.push(w - sign0(v));
                damping.push(v - v.abs() * w);
                w = bristle(w, v, dt_s, presliding_m);
            }
            Some((
                &["bristle_coulomb", "bristle_damping"],
                vec![level, damping],
            ))
        }
        _ => None,
    }
}

/// The load behind a spring follows `H(s) = (2ζωs + ω²)/(s² + 2ζωs + ω²)` of the measured
/// position; linear, so one biquad per sample (bilinear transform, pre-warped at ω) replaces
/// the sub-steps a gap needs. The column is the load's acceleration by the same central
/// differences as the measured side's, less that.
fn compliant_column(w: f64, zeta: f64, q: &[f64], qdd: &[f64], dt_s: f64) -> Vec<f64> {
    let n = q.len();
    let k = w / (0.5 * w * dt_s).tan();
    let (b1, b0) = (2.0 * zeta * w, w * w);
    let d0 = k * k + b1 * k + b0;
    let num = [(b1 * k + b0) / d0, 2.0 * b0 / d0, (b0 - b1 * k) / d0];
    let den = [(2.0 * b0 - 2.0 * k * k) / d0, (k * k - b1 * k + b0) / d0];
    let mut load = vec![0.0; n];
    let (mut x1, mut x2, mut y1, mut y2) = (q[0], q[0], q[0], q[0]);
    for (i, &x0) in q.iter().enumerate() {
        let y0 = num[0] * x0 + num[1] * x1 + num[2] * x2 - den[0] * y1 - den[1] * y2;
        load[i] = y0;
        (x2, x1, y2, y1) = (x1, x0, y1, y0);
    }
    accelerations(&load, qdd, dt_s)
}

/// The load's acceleration by the central differences the measured side's has, less that:
/// the two then average the forces over the same window.
fn accelerations(load: &[f64], qdd: &[f64], dt_s: f64) -> Vec<f64> {
    let n = load.len();
    (0..n)
        .map(|i| {
            if i == 0 || i + 1 == n {
                0.0
            } else {
                (load[i + 1] - 2.0 * load[i] + load[i - 1]) / (dt_s * dt_s) - qdd[i]
            }
        })
        .collect()
}

/// How many coefficients a term has, without building its columns.
pub fn coefficient_count(term: &str) -> Option<usize> {
    if let Some((names, _)) = regressors(term, 1.0, Point::default()) {
        return Some(names.len());
    }
    match term {
        "compliance" | "backlash" => Some(1),
        "lugre" => Some(2),
        _ => None,
    }
}

/// Sub-steps that resolve a resonance at `w` rad/s within a sample.
fn substeps(w: f64, dt_s: f64) -> usize {
    ((w * dt_s / 0.003).ceil() as usize).clamp(1, 1000)
}

/// Bristles may carry the Coulomb level within this estimation tolerance of it: beyond, the
/// sliding part would be negative.
pub const BRISTLE_TOLERANCE: f64 = 1.05;

/// The sign of a speed, zero at rest.
pub fn sign0(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The damping ratio of a backlash's contact once the gap is closed: steel on steel through
/// a film of grease, well damped but not dead.
pub const CONTACT_DAMPING: f64 = 0.3;

/// The normalised bristle deflection after `h` at constant speed `v` (exact: it relaxes
/// exponentially toward `sign(v)` with the distance travelled).
pub fn bristle(w: f64, v: f64, h: f64, presliding_m: f64) -> f64 {
    if v == 0.0 {
        return w;
    }
    let s = v.signum();
    s + (w - s) * (-v.abs() * h / presliding_m).exp()
}

/// How a load hangs behind the measured side: a spring of natural frequency `w` (for the
/// load's mass) and damping ratio `zeta`, acting only beyond half a gap each way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coupling {
    pub w: f64,
    pub zeta: f64,
    pub gap_m: f64,
}

/// The load's motion.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Load {
    pub q: f64,
    pub v: f64,
}

impl Load {
    pub fn at_rest(q: f64, v: f64) -> Load {
        Load { q, v }
    }

    /// The load's acceleration: the coupling's force per unit of load mass.
    pub fn acceleration(&self, c: &Coupling, q_drive: f64, v_drive: f64) -> f64 {
        let deflection = q_drive - self.q;
        let half = 0.5 * c.gap_m;
        if c.gap_m > 0.0 && deflection.abs() <= half {
            return 0.0;
        }
        let beyond = deflection - half * deflection.signum();
        let a = c.w * c.w * beyond + 2.0 * c.zeta * c.w * (v_drive - self.v);
        // A contact pushes, it cannot pull: when the bodies part faster than the spring
        // relaxes, the damper's share stops at zero force.
        if c.gap_m > 0.0 && a * beyond < 0.0 {
            0.0
        } else {
            a
        }
    }

    pub fn advance(&mut self, c: &Coupling, q_drive: f64, v_drive: f64, h: f64) {
        self.v += h * self.acceleration(c, q_drive, v_drive);
        self.q += h * self.v;
    }
}

/// Loads behind couplings an axis can carry (one per `compliance` or `backlash` effect).
pub const MAX_LOADS: usize = 4;

/// An effect with its coefficients, as `[[rig.effects]]` holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "effect", rename_all = "snake_case", deny_unknown_fields)]
pub enum Effect {
    /// Viscous friction that differs by direction: `+ d·|q̇|` (Fv+ = Fv + d, Fv− = Fv − d).
    AsymmetricViscous { viscous_difference_n_s_m: f64 },
    /// Coulomb levels by direction, on top of the symmetric one.
    AsymmetricCoulomb {
        coulomb_positive_n: f64,
        coulomb_negative_n: f64,
    },
    /// `(Fs − Fc)·sign(q̇)·exp(−(q̇/vs)²)`.
    Stribeck {
        peak_minus_coulomb_n: f64,
        speed_m_s: f64,
    },
    /// A force periodic in position (cogging, screw lead): `a·sin(2πq/p) + b·cos(2πq/p)`.
    PositionRipple {
        sin_n: f64,
        cos_n: f64,
        period_m: f64,
    },
    /// A spring to the position origin (a cable chain, a bellows): `k·q`.
    PositionSpring { stiffness_n_m: f64 },
    /// `c·q̇·|q̇|`.
    QuadraticDrag { n_s2_m2: f64 },
    /// Coulomb friction that grows with the external load: `c·|load|·sign(q̇)`.
    LoadCoulomb { coulomb_per_load: f64 },
    /// A load mass on a spring behind the measured side.
    Compliance {
        load_mass_kg: f64,
        frequency_hz: f64,
        damping_ratio: f64,
    },
    /// A load mass behind a gap, on a contact of this resonance once the gap is closed.
    Backlash {
        load_mass_kg: f64,
        gap_m: f64,
        contact_frequency_hz: f64,
    },
    /// The part `bristle_coulomb_n` of the Coulomb level carried by LuGre bristles
    /// (σ₀ = level/δ), with bristle damping σ₁.
    Lugre {
        bristle_coulomb_n: f64,
        bristle_damping_n_s_m: f64,
        presliding_m: f64,
    },
}

impl Effect {
    /// The effect from identification's term name, shape and coefficients.
    pub fn from_term(term: &str, shape: &[f64], theta: &[f64]) -> Option<Effect> {
        let c = |i: usize| theta.get(i).copied();
        let s = |i: usize| shape.get(i).copied();
        Some(match term {
            "asymmetric_viscous" => Effect::AsymmetricViscous {
                viscous_difference_n_s_m: c(0)?,
            },
            "asymmetric_coulomb" => Effect::AsymmetricCoulomb {
                coulomb_positive_n: c(0)?,
                coulomb_negative_n: c(1)?,
            },
            "stribeck" => Effect::Stribeck {
                peak_minus_coulomb_n: c(0)?,
                speed_m_s: s(0)?,
            },
            "position_ripple" => Effect::PositionRipple {
                sin_n: c(0)?,
                cos_n: c(1)?,
                period_m: s(0)?,
            },
            "position_spring" => Effect::PositionSpring {
                stiffness_n_m: c(0)?,
            },
            "quadratic_drag" => Effect::QuadraticDrag { n_s2_m2: c(0)? },
            "load_coulomb" => Effect::LoadCoulomb {
                coulomb_per_load: c(0)?,
            },
            "compliance" => Effect::Compliance {
                load_mass_kg: c(0)?,
                frequency_hz: s(0)?,
                damping_ratio: s(1)?,
            },
            "backlash" => Effect::Backlash {
                load_mass_kg: c(0)?,
                gap_m: s(0)?,
                contact_frequency_hz: s(1)?,
            },
            "lugre" => Effect::Lugre {
                bristle_coulomb_n: c(0)?,
                bristle_damping_n_s_m: c(1)?,
                presliding_m: s(0)?,
            },
            _ => return None,
        })
    }

    /// The pointwise term this effect is, its shape and coefficients; `None` for the dynamic
    /// ones.
    pub fn pointwise(&self) -> Option<(&'static str, f64, [f64; 2])> {
        Some(match *self {
            Effect::AsymmetricViscous {
                viscous_difference_n_s_m,
            } => ("asymmetric_viscous", 1.0, [viscous_difference_n_s_m, 0.0]),
            Effect::AsymmetricCoulomb {
                coulomb_positive_n,
                coulomb_negative_n,
            } => (
                "asymmetric_coulomb",
                1.0,
                [coulomb_positive_n, coulomb_negative_n],
            ),
            Effect::Stribeck {
                peak_minus_coulomb_n,
                speed_m_s,
            } => ("stribeck", speed_m_s, [peak_minus_coulomb_n, 0.0]),
            Effect::PositionRipple {
                sin_n,
                cos_n,
                period_m,
            } => ("position_ripple", period_m, [sin_n, cos_n]),
            Effect::PositionSpring { stiffness_n_m } => {
                ("position_spring", 1.0, [stiffness_n_m, 0.0])
            }
            Effect::QuadraticDrag { n_s2_m2 } => ("quadratic_drag", 1.0, [n_s2_m2, 0.0]),
            Effect::LoadCoulomb { coulomb_per_load } => {
                ("load_coulomb", 1.0, [coulomb_per_load, 0.0])
            }
            Effect::Compliance { .. } | Effect::Backlash { .. } | Effect::Lugre { .. } => {
                return None;
            }
        })
    }

    /// The mass of the load a `compliance` or `backlash` effect hangs behind the axis.
    pub fn load_mass_kg(&self) -> Option<f64> {
        match *self {
            Effect::Compliance { load_mass_kg, .. } | Effect::Backlash { load_mass_kg, .. } => {
                Some(load_mass_kg)
            }
            _ => None,
        }
    }

    pub fn validate(&self, at: &str, mass_kg: f64) -> Result<(), String> {
        let mut positive = Vec::new();
        let mut finite = Vec::new();
        match *self {
            Effect::AsymmetricViscous {
                viscous_difference_n_s_m,
            } => finite.push(("viscous_difference_n_s_m", viscous_difference_n_s_m)),
            Effect::AsymmetricCoulomb {
                coulomb_positive_n,
                coulomb_negative_n,
            } => finite.extend([
                ("coulomb_positive_n", coulomb_positive_n),
                ("coulomb_negative_n", coulomb_negative_n),
            ]),
            Effect::Stribeck {
                peak_minus_coulomb_n,
                speed_m_s,
            } => {
                finite.push(("peak_minus_coulomb_n", peak_minus_coulomb_n));
                positive.push(("speed_m_s", speed_m_s));
            }
            Effect::PositionRipple {
                sin_n,
                cos_n,
                period_m,
            } => {
                finite.extend([("sin_n", sin_n), ("cos_n", cos_n)]);
                positive.push(("period_m", period_m));
            }
            Effect::PositionSpring { stiffness_n_m } => {
                finite.push(("stiffness_n_m", stiffness_n_m))
            }
            Effect::QuadraticDrag { n_s2_m2 } => finite.push(("n_s2_m2", n_s2_m2)),
            Effect::LoadCoulomb { coulomb_per_load } => {
                finite.push(("coulomb_per_load", coulomb_per_load))
            }
            Effect::Compliance {
                load_mass_kg,
                frequency_hz,
                damping_ratio,
            } => {
                positive.extend([
                    ("load_mass_kg", load_mass_kg),
                    ("frequency_hz", frequency_hz),
                ]);
                finite.push(("damping_ratio", damping_ratio));
                if damping_ratio < 0.0 {
                    return Err(format!("{at}.damping_ratio = {damping_ratio}: must be ≥ 0"));
                }
            }
            Effect::Backlash {
                load_mass_kg,
                gap_m,
                contact_frequency_hz,
            } => positive.extend([
                ("load_mass_kg", load_mass_kg),
                ("gap_m", gap_m),
                ("contact_frequency_hz", contact_frequency_hz),
            ]),
            Effect::Lugre {
                bristle_coulomb_n,
                bristle_damping_n_s_m,
                presliding_m,
            } => {
                finite.extend([
                    ("bristle_coulomb_n", bristle_coulomb_n),
                    ("bristle_damping_n_s_m", bristle_damping_n_s_m),
                ]);
                positive.push(("presliding_m", presliding_m));
            }
        }
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{at}.{name} = {v}: must be positive"));
            }
        }
        for (name, v) in finite {
            if !v.is_finite() {
                return Err(format!("{at}.{name} = {v}: must be finite"));
            }
        }
        if let Effect::Compliance { load_mass_kg, .. } | Effect::Backlash { load_mass_kg, .. } =
            *self
            && load_mass_kg >= mass_kg
        {
            return Err(format!(
                "{at}.load_mass_kg = {load_mass_kg}: must be below the axis's whole mass {mass_kg}"
            ));
        }
        Ok(())
    }
}
