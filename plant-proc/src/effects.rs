//! Effects beyond the EMPS axis's declared model `M q̈ = τ − Fv q̇ − Fc sign(q̇) − offset`, as
//! `hil ident --data` finds them in a record and writes them back into the rig
//! (`[[rig.effects]]`).
//!
//! Each effect has one definition here, used both ways. For identification: its regressors,
//! because the force it adds is linear in its coefficients once its shape (a Stribeck speed, a
//! ripple period, a resonance, a gap, a pre-sliding distance) is fixed. For simulation: the same
//! force on the moving axis. Pointwise effects are functions of where the axis is ([`Point`]);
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
fn sign0(v: f64) -> f64 {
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
fn bristle(w: f64, v: f64, h: f64, presliding_m: f64) -> f64 {
    if v == 0.0 {
        return w;
    }
    let s = v.signum();
    s + (w - s) * (-v.abs() * h / presliding_m).exp()
}

/// How a load hangs behind the measured side: a spring of natural frequency `w` (for the
/// load's mass) and damping ratio `zeta`, acting only beyond half a gap each way.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coupling {
    w: f64,
    zeta: f64,
    gap_m: f64,
}

/// The load's motion.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Load {
    q: f64,
    v: f64,
}

impl Load {
    fn at_rest(q: f64, v: f64) -> Load {
        Load { q, v }
    }

    /// The load's acceleration: the coupling's force per unit of load mass.
    fn acceleration(&self, c: &Coupling, q_drive: f64, v_drive: f64) -> f64 {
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

    fn advance(&mut self, c: &Coupling, q_drive: f64, v_drive: f64, h: f64) {
        self.v += h * self.acceleration(c, q_drive, v_drive);
        self.q += h * self.v;
    }
}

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
    fn pointwise(&self) -> Option<(&'static str, f64, [f64; 2])> {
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

/// The axis with its declared friction and effects, integrated in sub-steps: what a rig with
/// `[[rig.effects]]` runs, and what identification simulates its models with.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The whole moving mass M [kg].
    pub mass_kg: f64,
    pub viscous_n_s_m: f64,
    pub coulomb_n: f64,
    pub offset_n: f64,
    pub effects: Vec<Effect>,
}

/// The state of an [`Axis`]: the measured side, and what the dynamic effects carry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisState {
    pub position_m: f64,
    pub velocity_m_s: f64,
    /// The loads of the `compliance` and `backlash` effects, in their order.
    loads: [Load; MAX_LOADS],
    /// The normalised bristle deflection (−1…1 while sliding).
    bristle: f64,
}

impl AxisState {
    pub fn at_rest(position_m: f64) -> AxisState {
        AxisState {
            position_m,
            loads: [Load::at_rest(position_m, 0.0); MAX_LOADS],
            ..AxisState::default()
        }
    }
}

/// Sub-steps per sample of the effects' integration.
const SUBSTEPS: usize = 20;

/// Loads behind couplings an axis can carry (one per `compliance` or `backlash` effect).
pub const MAX_LOADS: usize = 4;

impl Axis {
    /// The friction of the declared terms and the pointwise effects at speed `v`, including the
    /// Coulomb part not carried by bristles.
    fn pointwise_force(&self, q: f64, v: f64, load: f64) -> f64 {
        let x = Point {
            q,
            qd: v,
            qdd: 0.0,
            load,
        };
        let bristles = self.lugre().map_or(0.0, |(level, _, _)| level);
        let effects: f64 = self
            .effects
            .iter()
            .filter_map(Effect::pointwise)
            .map(|(term, p, c)| {
                regressors(term, p, x).map_or(0.0, |(_, r)| r[0] * c[0] + r[1] * c[1])
            })
            .sum();
        // Within the estimate's tolerance bristles may carry a little more than the level.
        let sliding = (self.coulomb_n - bristles).max(0.0);
        self.viscous_n_s_m * v + sliding * sign0(v) + self.offset_n + effects
    }

    /// The LuGre effect's bristle level, damping and pre-sliding distance (one at most).
    fn lugre(&self) -> Option<(f64, f64, f64)> {
        self.effects.iter().find_map(|e| match *e {
            Effect::Lugre {
                bristle_coulomb_n,
                bristle_damping_n_s_m,
                presliding_m,
            } => Some((bristle_coulomb_n, bristle_damping_n_s_m, presliding_m)),
            _ => None,
        })
    }

    /// The couplings of the loads, with their masses (`EmpsParams` validation keeps them to
    /// [`MAX_LOADS`]).
    fn couplings(&self) -> impl Iterator<Item = (f64, Coupling)> + '_ {
        self.effects
            .iter()
            .filter_map(|e| match *e {
                Effect::Compliance {
                    load_mass_kg,
                    frequency_hz,
                    damping_ratio,
                } => Some((
                    load_mass_kg,
                    Coupling {
                        w: std::f64::consts::TAU * frequency_hz,
                        zeta: damping_ratio,
                        gap_m: 0.0,
                    },
                )),
                Effect::Backlash {
                    load_mass_kg,
                    gap_m,
                    contact_frequency_hz,
                } => Some((
                    load_mass_kg,
                    Coupling {
                        w: std::f64::consts::TAU * contact_frequency_hz,
                        zeta: CONTACT_DAMPING,
                        gap_m,
                    },
                )),
                _ => None,
            })
            .take(MAX_LOADS)
    }

    /// One sample of `dt_s` with the drive force and the external load held; at standstill the
    /// axis sticks while the other forces stay between the friction of the two directions.
    pub fn step(&self, x: &mut AxisState, drive_n: f64, load_n: f64, dt_s: f64) {
        let mut couplings = [(
            0.0,
            Coupling {
                w: 0.0,
                zeta: 0.0,
                gap_m: 0.0,
            },
        ); MAX_LOADS];
        let mut loads = 0;
        for (slot, coupling) in couplings.iter_mut().zip(self.couplings()) {
            *slot = coupling;
            loads += 1;
        }
        let couplings = &couplings[..loads];
        let fastest = couplings.iter().fold(0.0_f64, |m, (_, c)| m.max(c.w));
        // The coupling's force is taken from the load's state at the start of a sub-step, a
        // first-order error: resonances get ten times finer sub-steps than the regressors
        // need (at 12 Hz and 1 kHz, 25 sub-steps left a tenth of the load's force unexplained).
        let sub = SUBSTEPS
            .max((fastest * dt_s / 3e-4).ceil() as usize)
            .min(5000);
        let h = dt_s / sub as f64;
        let motor_mass = self.mass_kg - couplings.iter().map(|(m, _)| m).sum::<f64>();
        let lugre = self.lugre();
        for _ in 0..sub {
            let (q, v) = (x.position_m, x.velocity_m_s);
            // Forces on the measured side from the effects' own state.
            let mut other: f64 = couplings
                .iter()
                .zip(&x.loads)
                .map(|((m, c), load)| m * load.acceleration(c, q, v))
                .sum();
            if let Some((level, damping, _)) = lugre {
                other += level * x.bristle + damping * (v - v.abs() * x.bristle);
            }
            let net = drive_n + load_n - other;
            if v == 0.0 {
                let up = self.pointwise_force(q, f64::MIN_POSITIVE, load_n);
                let down = self.pointwise_force(q, -f64::MIN_POSITIVE, load_n);
                if net > up {
                    x.velocity_m_s = h * (net - up) / motor_mass;
                } else if net < down {
                    x.velocity_m_s = h * (net - down) / motor_mass;
                }
            } else {
                let next = v + h * (net - self.pointwise_force(q, v, load_n)) / motor_mass;
                x.velocity_m_s = if next * v < 0.0 { 0.0 } else { next };
            }
            x.position_m += x.velocity_m_s * h;
            let (q, v_after) = (x.position_m, x.velocity_m_s);
            for ((_, c), load) in couplings.iter().zip(x.loads.iter_mut()) {
                load.advance(c, q, v_after, h);
            }
            if let Some((_, _, presliding_m)) = lugre {
                x.bristle = bristle(x.bristle, 0.5 * (v + v_after), h, presliding_m);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(effects: Vec<Effect>) -> Axis {
        Axis {
            mass_kg: 95.0,
            viscous_n_s_m: 200.0,
            coulomb_n: 20.0,
            offset_n: -3.0,
            effects,
        }
    }

    /// The drive force an axis needs along a smooth trajectory, measured by simulating it
    /// under a force that makes it follow: compares an effect's regressors with its
    /// simulation by inverse dynamics on the simulated motion.
    fn equation_error(effect: Effect, term: &str, shape: &[f64]) -> (f64, f64) {
        let a = axis(vec![effect.clone()]);
        let dt = 1e-3;
        let n = 6000;
        let mut x = AxisState::at_rest(0.0);
        let (mut q, mut qd, mut force) = (Vec::new(), Vec::new(), Vec::new());
        let mut previous = 0.0;
        for k in 0..n {
            let t = k as f64 * dt;
            let reference = 0.02 * (std::f64::consts::TAU * 0.7 * t).sin();
            let speed = (x.position_m - previous) / dt;
            previous = x.position_m;
            let f = 4000.0 * (reference - x.position_m) * 40.0 - 1500.0 * speed;
            q.push(x.position_m);
            qd.push(x.velocity_m_s);
            force.push(f);
            a.step(&mut x, f, 0.0, dt);
        }
        // Velocity and acceleration at the sample instants, from the exact motion.
        let mut acc = vec![0.0; n];
        for k in 1..n - 1 {
            acc[k] = (q[k + 1] - 2.0 * q[k] + q[k - 1]) / (dt * dt);
        }
        let (names, columns) = dynamic_regressors(term, shape, &q, &qd, &acc, dt).unwrap();
        let coefficients: Vec<f64> = match effect {
            Effect::Compliance { load_mass_kg, .. } | Effect::Backlash { load_mass_kg, .. } => {
                vec![load_mass_kg]
            }
            Effect::Lugre {
                bristle_coulomb_n,
                bristle_damping_n_s_m,
                ..
            } => vec![bristle_coulomb_n, bristle_damping_n_s_m],
            _ => unreachable!(),
        };
        assert_eq!(names.len(), coefficients.len());
        let (mut with, mut without) = (0.0, 0.0);
        for k in 100..n - 3 {
            // Standstill, where friction is static, is not what the regressors describe.
            if (k - 3..k + 3).any(|i| qd[i].abs() < 2e-3) {
                continue;
            }
            // Force held over [k, k+1): what central differences at k see is its mean with k−1.
            let applied = 0.5 * (force[k] + force[k - 1]);
            let declared = 95.0 * acc[k] + 200.0 * qd[k] + 20.0 * qd[k].signum() - 3.0;
            let extra: f64 = columns
                .iter()
                .zip(&coefficients)
                .map(|(c, t)| c[k] * t)
                .sum();
            without += (applied - declared).powi(2);
            with += (applied - declared - extra).powi(2);
        }
        (with.sqrt(), without.sqrt())
    }

    #[test]
    fn dynamic_regressors_explain_what_the_simulation_of_the_effect_adds() {
        for (effect, term, shape) in [
            (
                Effect::Compliance {
                    load_mass_kg: 30.0,
                    frequency_hz: 12.0,
                    damping_ratio: 0.05,
                },
                "compliance",
                vec![12.0, 0.05],
            ),
            (
                Effect::Lugre {
                    bristle_coulomb_n: 20.0,
                    bristle_damping_n_s_m: 300.0,
                    presliding_m: 2e-4,
                },
                "lugre",
                vec![2e-4],
            ),
            (
                Effect::Backlash {
                    load_mass_kg: 30.0,
                    gap_m: 5e-4,
                    contact_frequency_hz: 30.0,
                },
                "backlash",
                vec![5e-4, 30.0],
            ),
        ] {
            let (with, without) = equation_error(effect.clone(), term, &shape);
            assert!(with < 0.1 * without, "{effect:?}: {with} vs {without}");
        }
    }

    /// Without effects the sub-stepped axis is the rig's exact piecewise solution, within the
    /// sub-steps' error.
    #[test]
    fn without_effects_the_axis_follows_the_exact_solution() {
        let p = crate::emps::EmpsParams::default();
        let mut a = p.axis();
        a.effects.clear();
        let mut exact = crate::emps::EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.0,
        };
        let mut x = AxisState::at_rest(0.0);
        for k in 0..3000 {
            // Moves both ways, stops and sticks in between.
            let u = 2.0 * (std::f64::consts::TAU * k as f64 / 1000.0).sin();
            exact = crate::emps::step(&p, &exact, u, 1e-3);
            a.step(&mut x, p.drive_gain_n_v * u, 0.0, 1e-3);
        }
        // 20 Euler sub-steps per millisecond: a few micrometres over 35 mm and three
        // reversals.
        assert!(
            (x.position_m - exact.position_m).abs() < 1e-5,
            "{x:?} vs {exact:?}"
        );
        assert!(
            (x.velocity_m_s - exact.velocity_m_s).abs() < 1e-5,
            "{x:?} vs {exact:?}"
        );
    }

    #[test]
    fn pointwise_effects_add_their_regressors_times_coefficients() {
        let ripple = Effect::PositionRipple {
            sin_n: 2.0,
            cos_n: -1.0,
            period_m: 2.5e-3,
        };
        let a = axis(vec![ripple]);
        let q = 0.3e-3;
        let phase = std::f64::consts::TAU * q / 2.5e-3;
        let f = a.pointwise_force(q, 0.1, 0.0);
        let expected = 200.0 * 0.1 + 20.0 - 3.0 + 2.0 * phase.sin() - phase.cos();
        assert!((f - expected).abs() < 1e-12);
        let round_trip = Effect::from_term("position_ripple", &[2.5e-3], &[2.0, -1.0]);
        assert_eq!(round_trip.as_ref(), a.effects.first());
    }

    #[test]
    fn the_gap_is_crossed_with_the_motor_mass_alone() {
        let a = axis(vec![Effect::Backlash {
            load_mass_kg: 60.0,
            gap_m: 1e-3,
            contact_frequency_hz: 50.0,
        }]);
        let mut x = AxisState::at_rest(0.0);
        // Free in the gap: only 35 kg accelerate, until the gap's half is crossed.
        a.step(&mut x, 100.0, 0.0, 1e-3);
        let free = x.velocity_m_s;
        let expected = (100.0 - 20.0 + 3.0) / 35.0 * 1e-3;
        assert!(
            (free - expected).abs() < 0.02 * expected,
            "{free} vs {expected}"
        );
        // Once the gap is closed the load is dragged along: the whole mass moves.
        for _ in 0..4000 {
            a.step(&mut x, 100.0, 0.0, 1e-3);
        }
        let steady = (100.0 - 20.0 + 3.0) / 200.0;
        assert!((x.velocity_m_s - steady).abs() < 0.01 * steady, "{x:?}");
        assert!((x.loads[0].v - steady).abs() < 0.01 * steady, "{x:?}");
    }
}
