//! Effects beyond the EMPS axis's declared model `M q̈ = τ − Fv q̇ − Fc sign(q̇) − offset`, as
//! `hil ident --data` finds them in a record and writes them back into the rig
//! (`[[rig.effects]]`).
//!
//! Each effect has one definition here, used both ways. For identification: its regressors,
//! because the force it adds is linear in its coefficients once its shape (a Stribeck speed, a
//! ripple period, a resonance, a gap, a pre-sliding distance) is fixed. For simulation: the same
//! force on the moving axis (`hil_sim::axis` integrates it). [`EffectKind`] owns what each kind
//! is: its coefficients and shape parameters with their units, its regressors, the range its
//! shape is searched over, and the [`Effect`] it makes; [`DeclaredTerm`] the same for the
//! declared model's terms. Pointwise effects are functions of where the axis is ([`Point`]);
//! the dynamic ones (`compliance`, `backlash`, `lugre`, `bouc_wen`) carry state, and their regressors come
//! from running the measured motion through that state ([`EffectKind::dynamic_columns`]).

use serde::{Deserialize, Serialize};

use crate::learned::{self, Multiplier, Variable};

/// Where the axis is: what a pointwise term depends on.
#[derive(Debug, Clone, Copy, Default)]
pub struct Point {
    pub q: f64,
    pub qd: f64,
    pub qdd: f64,
    /// A measured external force on the axis [N].
    pub load: f64,
    /// Time since the record's (or the run's) start [s].
    pub t: f64,
    /// The force the drive is commanded to make [N].
    pub input: f64,
}

/// Harmonics a position ripple may have (the first, the lead's, and three more).
pub const MAX_HARMONICS: usize = 4;

/// A term of the declared rigid-axis model. Its coefficient is the rig's nominal value of the
/// same name (`hil_rig::emps::EmpsNominal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeclaredTerm {
    /// `M·q̈`
    Inertia,
    /// `Fv·q̇`
    Viscous,
    /// `Fc·sign(q̇)`
    Coulomb,
    /// A constant force
    Offset,
    /// `k·q`: a spring to the position's zero (an oscillator's, a flexure's). Not the rig's
    /// nominal: a declared spring runs as a `position_spring` effect.
    Stiffness,
}

impl DeclaredTerm {
    /// The rigid axis: the rig's nominal model, and what `--declared` means by default.
    pub const RIGID_AXIS: [DeclaredTerm; 4] = [
        DeclaredTerm::Inertia,
        DeclaredTerm::Viscous,
        DeclaredTerm::Coulomb,
        DeclaredTerm::Offset,
    ];

    /// The terms linear in the motion (mass, damping, spring): by the axis's own equation the
    /// drive's command is made of them, which the choice of the input delay and a table of
    /// the command are judged beside.
    pub const LINEAR_IN_THE_MOTION: [DeclaredTerm; 3] = [
        DeclaredTerm::Inertia,
        DeclaredTerm::Viscous,
        DeclaredTerm::Stiffness,
    ];

    /// Every term a user can declare.
    pub const ALL: [DeclaredTerm; 5] = [
        DeclaredTerm::Inertia,
        DeclaredTerm::Viscous,
        DeclaredTerm::Coulomb,
        DeclaredTerm::Offset,
        DeclaredTerm::Stiffness,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DeclaredTerm::Inertia => "inertia",
            DeclaredTerm::Viscous => "viscous",
            DeclaredTerm::Coulomb => "coulomb",
            DeclaredTerm::Offset => "offset",
            DeclaredTerm::Stiffness => "stiffness",
        }
    }

    pub fn from_name(name: &str) -> Option<DeclaredTerm> {
        DeclaredTerm::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The coefficient, named with its unit as the rig's nominal value is.
    pub fn parameter(self) -> &'static str {
        match self {
            DeclaredTerm::Inertia => "mass_kg",
            DeclaredTerm::Viscous => "viscous_n_s_m",
            DeclaredTerm::Coulomb => "coulomb_n",
            DeclaredTerm::Offset => "offset_n",
            DeclaredTerm::Stiffness => "stiffness_n_m",
        }
    }

    pub fn regressor(self, x: Point) -> f64 {
        match self {
            DeclaredTerm::Inertia => x.qdd,
            DeclaredTerm::Viscous => x.qd,
            DeclaredTerm::Coulomb => sign0(x.qd),
            DeclaredTerm::Offset => 1.0,
            DeclaredTerm::Stiffness => x.q,
        }
    }
}

/// The effects beyond the declared model, by kind: what identification searches for, in the
/// order it names them when the record supports them equally, and what `[[rig.effects]]`
/// holds ([`Effect`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EffectKind {
    AsymmetricViscous,
    AsymmetricCoulomb,
    Stribeck,
    PositionRipple,
    PositionSpring,
    QuadraticDrag,
    LoadCoulomb,
    Compliance,
    Backlash,
    Lugre,
    BoucWen,
    ViscousDrift,
    PeriodicDisturbance,
    PositionCoulomb,
}

/// A shape parameter of an effect and the range identification searches it over.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeRange {
    /// Its name, as [`Effect`]'s field (`period_m`).
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    /// Points of the coarse grid, spaced evenly in the logarithm.
    pub points: usize,
    /// 0 for a positive parameter; for one of either sign, the scale of its range: its grid
    /// is spaced evenly in asinh(x / scale), as fine near zero as the logarithm is and as
    /// coarse far from it.
    pub signed_scale: f64,
}

impl ShapeRange {
    /// The parameter on the axis its grid is even on (the logarithm, or asinh(x / scale)).
    pub fn to_axis(&self, x: f64) -> f64 {
        if self.signed_scale > 0.0 {
            (x / self.signed_scale).asinh()
        } else {
            x.ln()
        }
    }

    pub fn from_axis(&self, u: f64) -> f64 {
        if self.signed_scale > 0.0 {
            self.signed_scale * u.sinh()
        } else {
            u.exp()
        }
    }

    /// Point `i` of its coarse grid.
    pub fn grid(&self, i: usize) -> f64 {
        let (lo, hi) = (self.to_axis(self.lo), self.to_axis(self.hi));
        self.from_axis(lo + (hi - lo) * i as f64 / (self.points - 1).max(1) as f64)
    }

    /// Whether `x` lies within a hundredth of the range's width of one of its ends.
    pub fn at_edge(&self, x: f64) -> bool {
        let (lo, hi, x) = (
            self.to_axis(self.lo),
            self.to_axis(self.hi),
            self.to_axis(x),
        );
        x - lo < 0.01 * (hi - lo) || hi - x < 0.01 * (hi - lo)
    }

    fn valid(&self) -> bool {
        self.lo.is_finite()
            && self.hi.is_finite()
            && self.lo < self.hi
            && (self.signed_scale > 0.0 || 0.0 < self.lo)
    }
}

/// What a record can show: the speeds and positions it covers and the band it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extents {
    /// The slowest speed kept, and the fastest [m/s].
    pub min_speed: f64,
    pub top_speed: f64,
    /// The speed nine in ten kept samples exceed [m/s].
    pub slow_speed: f64,
    /// The range of positions [m], and its ends.
    pub position_span: f64,
    pub position_from: f64,
    pub position_to: f64,
    /// The band the kept samples carry [Hz].
    pub band_hz: f64,
    /// The position filter's cut-off [Hz].
    pub cutoff_hz: f64,
    /// The time the kept samples span [s].
    pub duration_s: f64,
}

impl EffectKind {
    pub const ALL: [EffectKind; 14] = [
        EffectKind::AsymmetricViscous,
        EffectKind::AsymmetricCoulomb,
        EffectKind::Stribeck,
        EffectKind::PositionRipple,
        EffectKind::PositionSpring,
        EffectKind::QuadraticDrag,
        EffectKind::LoadCoulomb,
        EffectKind::ViscousDrift,
        EffectKind::PeriodicDisturbance,
        EffectKind::PositionCoulomb,
        EffectKind::Compliance,
        EffectKind::Backlash,
        EffectKind::Lugre,
        EffectKind::BoucWen,
    ];

    /// Its name, as `[[rig.effects]]`'s `effect` key holds it.
    pub fn name(self) -> &'static str {
        match self {
            EffectKind::AsymmetricViscous => "asymmetric_viscous",
            EffectKind::AsymmetricCoulomb => "asymmetric_coulomb",
            EffectKind::Stribeck => "stribeck",
            EffectKind::PositionRipple => "position_ripple",
            EffectKind::PositionSpring => "position_spring",
            EffectKind::QuadraticDrag => "quadratic_drag",
            EffectKind::LoadCoulomb => "load_coulomb",
            EffectKind::Compliance => "compliance",
            EffectKind::Backlash => "backlash",
            EffectKind::Lugre => "lugre",
            EffectKind::BoucWen => "bouc_wen",
            EffectKind::ViscousDrift => "viscous_drift",
            EffectKind::PeriodicDisturbance => "periodic_disturbance",
            EffectKind::PositionCoulomb => "position_coulomb",
        }
    }

    pub fn from_name(name: &str) -> Option<EffectKind> {
        EffectKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The coefficients least squares fits, in the order of the regressors, named with their
    /// units as [`Effect`]'s fields.
    pub fn coefficients(self) -> &'static [&'static str] {
        match self {
            EffectKind::AsymmetricViscous => &["viscous_difference_n_s_m"],
            EffectKind::AsymmetricCoulomb => &["coulomb_positive_n", "coulomb_negative_n"],
            EffectKind::Stribeck => &["peak_minus_coulomb_n"],
            EffectKind::PositionRipple => &["sin_n", "cos_n"],
            EffectKind::PositionSpring => &["stiffness_n_m"],
            EffectKind::QuadraticDrag => &["n_s2_m2"],
            EffectKind::LoadCoulomb => &["coulomb_per_load"],
            EffectKind::Compliance | EffectKind::Backlash => &["load_mass_kg"],
            EffectKind::Lugre => &["bristle_coulomb_n", "bristle_damping_n_s_m"],
            EffectKind::BoucWen => &["hysteresis_stiffness_n_m"],
            EffectKind::ViscousDrift => &["n_s_m_per_s"],
            EffectKind::PeriodicDisturbance => &["sin_n", "cos_n"],
            EffectKind::PositionCoulomb => {
                &["profile_1_n", "profile_2_n", "profile_3_n", "profile_4_n"]
            }
        }
    }

    /// The coefficients for this shape: a ripple of `h` harmonics (`shape[1]`) has a sine and
    /// a cosine per harmonic (`sin_n`, `cos_n`, then `sin_2_n`, `cos_2_n`, …).
    pub fn coefficient_names(self, shape: &[f64]) -> Vec<String> {
        let base = self.coefficients().iter().map(|n| n.to_string());
        if self != EffectKind::PositionRipple {
            return base.collect();
        }
        base.chain(
            (2..=harmonics(shape)).flat_map(|h| [format!("sin_{h}_n"), format!("cos_{h}_n")]),
        )
        .collect()
    }

    /// The shape parameters, which the force is not linear in and identification searches.
    pub fn shape(self) -> &'static [&'static str] {
        match self {
            EffectKind::Stribeck => &["speed_m_s"],
            EffectKind::PositionRipple => &["period_m"],
            EffectKind::Compliance => &["frequency_hz", "damping_ratio"],
            EffectKind::Backlash => &["gap_m", "contact_frequency_hz"],
            EffectKind::Lugre => &["presliding_m"],
            EffectKind::BoucWen => &["beta_gamma_per_m", "beta_delta_per_m"],
            EffectKind::PeriodicDisturbance => &["frequency_hz"],
            EffectKind::PositionCoulomb => &["from_m", "to_m"],
            _ => &[],
        }
    }

    /// Whether the effect needs a measured external load.
    pub fn needs_load(self) -> bool {
        self == EffectKind::LoadCoulomb
    }

    /// Whether the effect has state of its own (its regressors come from running the
    /// measured motion through it, [`EffectKind::dynamic_columns`]).
    pub fn is_dynamic(self) -> bool {
        matches!(
            self,
            EffectKind::Compliance | EffectKind::Backlash | EffectKind::Lugre | EffectKind::BoucWen
        )
    }

    /// Regressor `i` of a pointwise effect at `x` for its `shape`, in the order of
    /// [`EffectKind::coefficient_names`]; 0 for the dynamic ones (their columns come from
    /// [`EffectKind::dynamic_columns`]).
    pub fn regressor(self, shape: &[f64], x: Point, i: usize) -> f64 {
        let sign = sign0(x.qd);
        let p = shape.first().copied().unwrap_or(1.0);
        let pair = |phase: f64| {
            if i.is_multiple_of(2) {
                phase.sin()
            } else {
                phase.cos()
            }
        };
        match self {
            EffectKind::AsymmetricViscous => x.qd.abs(),
            EffectKind::AsymmetricCoulomb if i == 0 => f64::from(u8::from(x.qd > 0.0)),
            EffectKind::AsymmetricCoulomb => -f64::from(u8::from(x.qd < 0.0)),
            EffectKind::Stribeck => sign * (-(x.qd / p).powi(2)).exp(),
            EffectKind::PositionRipple => {
                let harmonic = (i / 2 + 1) as f64;
                pair(std::f64::consts::TAU * harmonic * x.q / p)
            }
            EffectKind::PositionSpring => x.q,
            EffectKind::QuadraticDrag => x.qd * x.qd.abs(),
            EffectKind::LoadCoulomb => x.load.abs() * sign,
            EffectKind::ViscousDrift => x.qd * x.t,
            EffectKind::PeriodicDisturbance => pair(std::f64::consts::TAU * p * x.t),
            EffectKind::PositionCoulomb => {
                let to = shape.get(1).copied().unwrap_or(p + 1.0);
                sign * legendre(i + 1, along(x.q, p, to))
            }
            EffectKind::Compliance
            | EffectKind::Backlash
            | EffectKind::Lugre
            | EffectKind::BoucWen => 0.0,
        }
    }

    /// The effect with these shape parameters and coefficients.
    pub fn effect(self, shape: &[f64], coefficients: &[f64]) -> Option<Effect> {
        let c = |i: usize| coefficients.get(i).copied();
        let s = |i: usize| shape.get(i).copied();
        Some(match self {
            EffectKind::AsymmetricViscous => Effect::AsymmetricViscous {
                viscous_difference_n_s_m: c(0)?,
            },
            EffectKind::AsymmetricCoulomb => Effect::AsymmetricCoulomb {
                coulomb_positive_n: c(0)?,
                coulomb_negative_n: c(1)?,
            },
            EffectKind::Stribeck => Effect::Stribeck {
                peak_minus_coulomb_n: c(0)?,
                speed_m_s: s(0)?,
            },
            EffectKind::PositionRipple => Effect::PositionRipple {
                sin_n: c(0)?,
                cos_n: c(1)?,
                period_m: s(0)?,
                harmonics: (1..harmonics(shape))
                    .map(|h| {
                        Some(Harmonic {
                            sin_n: c(2 * h)?,
                            cos_n: c(2 * h + 1)?,
                        })
                    })
                    .collect::<Option<Vec<_>>>()?,
            },
            EffectKind::PositionSpring => Effect::PositionSpring {
                stiffness_n_m: c(0)?,
            },
            EffectKind::QuadraticDrag => Effect::QuadraticDrag { n_s2_m2: c(0)? },
            EffectKind::LoadCoulomb => Effect::LoadCoulomb {
                coulomb_per_load: c(0)?,
            },
            EffectKind::Compliance => Effect::Compliance {
                load_mass_kg: c(0)?,
                frequency_hz: s(0)?,
                damping_ratio: s(1)?,
            },
            EffectKind::Backlash => Effect::Backlash {
                load_mass_kg: c(0)?,
                gap_m: s(0)?,
                contact_frequency_hz: s(1)?,
            },
            EffectKind::Lugre => Effect::Lugre {
                bristle_coulomb_n: c(0)?,
                bristle_damping_n_s_m: c(1)?,
                presliding_m: s(0)?,
            },
            EffectKind::BoucWen => Effect::BoucWen {
                hysteresis_stiffness_n_m: c(0)?,
                beta_gamma_per_m: s(0)?,
                beta_delta_per_m: s(1)?,
            },
            EffectKind::ViscousDrift => Effect::ViscousDrift { n_s_m_per_s: c(0)? },
            EffectKind::PeriodicDisturbance => Effect::PeriodicDisturbance {
                sin_n: c(0)?,
                cos_n: c(1)?,
                frequency_hz: s(0)?,
            },
            EffectKind::PositionCoulomb => Effect::PositionCoulomb {
                profile_1_n: c(0)?,
                profile_2_n: c(1)?,
                profile_3_n: c(2)?,
                profile_4_n: c(3)?,
                from_m: s(0)?,
                to_m: s(1)?,
            },
        })
    }

    /// The shape a record fixes rather than identification searches: a friction profile spans
    /// the travel the record covers. `None` for the kinds whose shape is searched.
    pub fn fixed_shape(self, e: &Extents) -> Option<Vec<f64>> {
        (self == EffectKind::PositionCoulomb && e.position_to > e.position_from)
            .then(|| vec![e.position_from, e.position_to])
    }

    /// The range each shape parameter is searched over on a record of these extents; `None`
    /// when the record cannot show the effect at all (an empty range).
    pub fn shape_ranges(self, e: &Extents) -> Option<Vec<ShapeRange>> {
        let span = e.position_span;
        let range = |name, lo: f64, hi: f64, points| ShapeRange {
            name,
            lo,
            hi,
            points,
            signed_scale: 0.0,
        };
        let ranges = match self {
            // A curve whose speed lies below the slowest kept sample still shows its tail on the
            // slow samples (exp(−(v/vs)²) is 0.1 at 1.5·vs): a third of that speed is where the
            // tail vanishes into the noise. Beyond a fifth of the top speed the curve would
            // only bend the viscous line, which quadratic drag and asymmetric viscosity
            // describe.
            EffectKind::Stribeck => {
                vec![range("speed_m_s", e.min_speed / 3.0, 0.2 * e.top_speed, 60)]
            }
            // A ripple is seen only where it passes the filters, at speeds below period × band:
            // the shortest period searched is seen on at least a tenth of the samples. Shorter
            // ones survive only near standstill and fit the filters' smear there (a clean
            // record from the product's own simulated axis showed one at 0.23 mm without this
            // bound).
            EffectKind::PositionRipple => {
                let shortest = (e.slow_speed / e.band_hz).max(span * 2e-4);
                let longest = span / 10.0;
                if shortest >= longest {
                    return None;
                }
                vec![range("period_m", shortest, longest, 400)]
            }
            // A resonance the filtered position can show: from a tenth of the kept band up to
            // the position filter's cut-off (above the band it still bends the response to the
            // accelerations the band holds).
            EffectKind::Compliance => vec![
                range("frequency_hz", 0.1 * e.band_hz, e.cutoff_hz, 24),
                range("damping_ratio", 0.01, 0.7, 4),
            ],
            EffectKind::Backlash => vec![
                range("gap_m", span * 1e-5, span * 1e-2, 20),
                range("contact_frequency_hz", 0.1 * e.band_hz, e.cutoff_hz, 5),
            ],
            EffectKind::Lugre => vec![range("presliding_m", span * 1e-6, span * 1e-2, 40)],
            // The hysteresis bends its branches over a travel of 1/|βγ ± βδ|: from a hundred
            // half spans (a spring, nearly) to a hundredth of one (a Coulomb level, nearly),
            // of either sign (a branch that saturates, or stiffens).
            EffectKind::BoucWen => {
                let per_half_span = 2.0 / span;
                let signed = |name| ShapeRange {
                    name,
                    lo: -100.0 * per_half_span,
                    hi: 100.0 * per_half_span,
                    points: 25,
                    signed_scale: 0.1 * per_half_span,
                };
                vec![signed("beta_gamma_per_m"), signed("beta_delta_per_m")]
            }
            // A disturbance periodic in time: from three periods over the record up to the
            // band the samples carry (its lines are searched like a ripple's, in time).
            EffectKind::PeriodicDisturbance => {
                vec![range("frequency_hz", 3.0 / e.duration_s, e.band_hz, 400)]
            }
            _ => Vec::new(),
        };
        // A range the record cannot fill (no motion, a cut-off below the band's tenth) holds
        // no shape to search.
        ranges.iter().all(ShapeRange::valid).then_some(ranges)
    }

    /// A dynamic effect's regressor columns over a trajectory sampled every `dt_s` (position,
    /// velocity, acceleration of the measured side), for its `shape`; `None` for pointwise
    /// effects or a shape of the wrong length.
    ///
    /// - `compliance` (shape: resonance [Hz], damping ratio): a load mass m₂ on a spring behind
    ///   the measured side, which moves as `q₂ = H(s)·q` with `H = (2ζωs + ω²)/(s² + 2ζωs +
    ///   ω²)`; the drive force is `M q̈ + m₂ (q̈₂ − q̈)`, M the whole moving mass.
    /// - `backlash` (shape: gap [m], contact resonance [Hz]): the same load mass, but its
    ///   spring only acts once the gap is closed; while the gap is crossed the load coasts on,
    ///   and the measured side moves with its own mass alone. The contact's damping ratio is
    ///   fixed at [`CONTACT_DAMPING`].
    /// - `lugre` (shape: pre-sliding distance δ = Fc/σ₀ [m]): the Coulomb level carried by
    ///   bristles, `ẇ = (q̇ − |q̇| w)/δ`, force `a·w + σ₁·(q̇ − |q̇| w)` in place of
    ///   `a·sign(q̇)`.
    /// - `bouc_wen` (shape: βγ, βδ [1/m]): the hysteretic displacement `w` of
    ///   [`bouc_wen_advance`] along the measured position, force `α·w`.
    pub fn dynamic_columns(
        self,
        shape: &[f64],
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        dt_s: f64,
    ) -> Option<Vec<Vec<f64>>> {
        let n = q.len();
        let coupling = match (self, shape) {
            (EffectKind::Compliance, &[frequency_hz, damping_ratio]) => {
                Some((frequency_hz, damping_ratio, 0.0))
            }
            (EffectKind::Backlash, &[gap_m, frequency_hz]) => {
                Some((frequency_hz, CONTACT_DAMPING, gap_m))
            }
            _ => None,
        };
        match (self, shape) {
            (EffectKind::Compliance | EffectKind::Backlash, _) => {
                let (frequency_hz, damping_ratio, gap_m) = coupling?;
                let w = std::f64::consts::TAU * frequency_hz;
                let coupling = Coupling {
                    w,
                    zeta: damping_ratio,
                    gap_m,
                };
                if gap_m == 0.0 {
                    return Some(vec![compliant_column(w, damping_ratio, q, qdd, dt_s)]);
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
                        let (qm, vm) =
                            (q[k] + f * (q[next] - q[k]), qd[k] + f * (qd[next] - qd[k]));
                        load.advance(&coupling, qm, vm, dt_s / sub as f64);
                    }
                }
                Some(vec![accelerations(&positions, qdd, dt_s)])
            }
            (EffectKind::BoucWen, &[beta_gamma_per_m, beta_delta_per_m]) => {
                let mut w = 0.0;
                let mut column = Vec::with_capacity(n);
                let mut last = q.first().copied().unwrap_or(0.0);
                for &x in q {
                    w = bouc_wen_advance(w, x - last, beta_gamma_per_m, beta_delta_per_m);
                    last = x;
                    column.push(w);
                }
                column.iter().all(|w| w.is_finite()).then_some(vec![column])
            }
            (EffectKind::Lugre, &[presliding_m]) => {
                let mut w = 0.0;
                let mut level = Vec::with_capacity(n);
                let mut damping = Vec::with_capacity(n);
                for &v in qd {
                    level.push(w - sign0(v));
                    damping.push(v - v.abs() * w);
                    w = bristle(w, v, dt_s, presliding_m);
                }
                Some(vec![level, damping])
            }
            _ => None,
        }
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

/// Sub-steps that resolve a resonance at `w` rad/s within a sample.
fn substeps(w: f64, dt_s: f64) -> usize {
    ((w * dt_s / 0.003).ceil() as usize).clamp(1, 1000)
}

/// Bristles may carry the Coulomb level within this estimation tolerance of it: beyond, the
/// sliding part would be negative.
pub const BRISTLE_TOLERANCE: f64 = 1.05;

/// The position mapped from [from, to] onto [−1, 1], held at the ends beyond.
fn along(q: f64, from: f64, to: f64) -> f64 {
    (2.0 * (q - from) / (to - from) - 1.0).clamp(-1.0, 1.0)
}

/// The Legendre polynomial of degree `n` at `x` (Bonnet's recursion).
pub fn legendre(n: usize, x: f64) -> f64 {
    let (mut previous, mut current) = (1.0, x);
    if n == 0 {
        return previous;
    }
    for k in 1..n {
        let k = k as f64;
        (previous, current) = (
            current,
            ((2.0 * k + 1.0) * x * current - k * previous) / (k + 1.0),
        );
    }
    current
}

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

/// The hysteretic displacement of a Bouc–Wen element of exponent 1 (Bouc 1967, Wen 1976) after
/// the position moves by `dq`: `dw = dq − βγ·|dq|·w − βδ·dq·|w|`, whose force is `α·w` (the
/// Bouc–Wen benchmark's `ż = αẏ − β(γ|ẏ|z + δẏ|z|)` with z = α·w). Rate-independent, and
/// linear in `w` on each side of zero for a move of one sign, so solved exactly: an
/// exponential approach (or growth) at rate βγ + βδ away from zero and βγ − βδ towards it,
/// split where `w` crosses zero. Odd: a move down is the mirror of a move up.
pub fn bouc_wen_advance(w: f64, dq: f64, beta_gamma_per_m: f64, beta_delta_per_m: f64) -> f64 {
    if dq < 0.0 {
        return -bouc_wen_advance(-w, -dq, beta_gamma_per_m, beta_delta_per_m);
    }
    // Along a move up: dw/dq = 1 − λ·w with λ the rate on w's side.
    let along = |w: f64, h: f64, rate: f64| {
        let grow = if (rate * h).abs() < 1e-12 {
            h
        } else {
            -(-rate * h).exp_m1() / rate
        };
        w * (-rate * h).exp() + grow
    };
    let (away, towards) = (
        beta_gamma_per_m + beta_delta_per_m,
        beta_gamma_per_m - beta_delta_per_m,
    );
    if w >= 0.0 {
        return along(w, dq, away);
    }
    // Below zero the move up reaches zero after (1/λ)·ln(1 − λ·w), if it does at all.
    let reach = if towards.abs() < 1e-300 {
        -w
    } else {
        (-towards * w).ln_1p() / towards
    };
    if reach.is_finite() && reach >= 0.0 && reach < dq {
        along(0.0, dq - reach, away)
    } else {
        along(w, dq, towards)
    }
}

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

/// The harmonics of a ripple's shape (`shape[1]`, one when absent).
fn harmonics(shape: &[f64]) -> usize {
    shape
        .get(1)
        .map_or(1, |h| (*h as usize).clamp(1, MAX_HARMONICS))
}

/// A ripple's harmonic beyond the first: `a·sin(2πhq/p) + b·cos(2πhq/p)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    pub sin_n: f64,
    pub cos_n: f64,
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
    /// A force periodic in position (cogging, screw lead): `a·sin(2πq/p) + b·cos(2πq/p)`,
    /// and its harmonics 2, 3, … in order.
    PositionRipple {
        sin_n: f64,
        cos_n: f64,
        period_m: f64,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        harmonics: Vec<Harmonic>,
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
    /// A Bouc–Wen hysteresis of exponent 1: the force `α·w`, `w` the hysteretic displacement
    /// of [`bouc_wen_advance`] from 0 at the start (the benchmark's z = α·w; β and γ, β and δ
    /// appear only as products).
    BoucWen {
        hysteresis_stiffness_n_m: f64,
        beta_gamma_per_m: f64,
        beta_delta_per_m: f64,
    },
    /// Viscous friction that changes at a constant rate over the run (a rig warming up):
    /// `r·t·q̇`, t from the start, on top of the declared `Fv·q̇`.
    ViscousDrift { n_s_m_per_s: f64 },
    /// A force periodic in time (a fan, a neighbouring machine, a mains ripple):
    /// `a·sin(2πft) + b·cos(2πft)`, t from the start.
    PeriodicDisturbance {
        sin_n: f64,
        cos_n: f64,
        frequency_hz: f64,
    },
    /// A Coulomb level that changes along the travel (a guide's or a screw's friction profile):
    /// `sign(q̇)·Σ cₖ·Pₖ(x)`, Pₖ the Legendre polynomials of degree 1–4 and `x` the position
    /// mapped from [from, to] onto [−1, 1] (held at the ends beyond).
    PositionCoulomb {
        profile_1_n: f64,
        profile_2_n: f64,
        profile_3_n: f64,
        profile_4_n: f64,
        from_m: f64,
        to_m: f64,
    },
    /// A force that is a free-form function of one variable (a table, [`crate::learned`]),
    /// optionally times the direction, the velocity or the acceleration: what identification
    /// learns where no effect of the library explains the record as well.
    Learned {
        variable: Variable,
        #[serde(default)]
        times: Multiplier,
        knots: Vec<f64>,
        /// One per knot, in the unit [`Multiplier::value_unit`] gives.
        values: Vec<f64>,
    },
}

impl Effect {
    /// Its name, as `[[rig.effects]]`'s `effect` key holds it.
    pub fn name(&self) -> &'static str {
        self.kind().map_or("learned", EffectKind::name)
    }

    /// Its kind in the library; `None` for a learned effect.
    pub fn kind(&self) -> Option<EffectKind> {
        Some(match self {
            Effect::Learned { .. } => return None,
            Effect::AsymmetricViscous { .. } => EffectKind::AsymmetricViscous,
            Effect::AsymmetricCoulomb { .. } => EffectKind::AsymmetricCoulomb,
            Effect::Stribeck { .. } => EffectKind::Stribeck,
            Effect::PositionRipple { .. } => EffectKind::PositionRipple,
            Effect::PositionSpring { .. } => EffectKind::PositionSpring,
            Effect::QuadraticDrag { .. } => EffectKind::QuadraticDrag,
            Effect::LoadCoulomb { .. } => EffectKind::LoadCoulomb,
            Effect::Compliance { .. } => EffectKind::Compliance,
            Effect::Backlash { .. } => EffectKind::Backlash,
            Effect::Lugre { .. } => EffectKind::Lugre,
            Effect::BoucWen { .. } => EffectKind::BoucWen,
            Effect::ViscousDrift { .. } => EffectKind::ViscousDrift,
            Effect::PeriodicDisturbance { .. } => EffectKind::PeriodicDisturbance,
            Effect::PositionCoulomb { .. } => EffectKind::PositionCoulomb,
        })
    }

    /// The force a pointwise effect adds at `x`: its coefficients times its regressors (the
    /// definitions identification fits); 0 for the dynamic ones, whose force comes from their
    /// state.
    pub fn pointwise_force(&self, x: Point) -> f64 {
        let Some(kind) = self.kind() else {
            return match self {
                Effect::Learned {
                    variable,
                    times,
                    knots,
                    values,
                } => learned::force(*variable, *times, knots, values, x),
                _ => 0.0,
            };
        };
        let r = |shape: &[f64], i: usize| kind.regressor(shape, x, i);
        match self {
            Effect::AsymmetricViscous {
                viscous_difference_n_s_m,
            } => r(&[], 0) * viscous_difference_n_s_m,
            Effect::AsymmetricCoulomb {
                coulomb_positive_n,
                coulomb_negative_n,
            } => r(&[], 0) * coulomb_positive_n + r(&[], 1) * coulomb_negative_n,
            Effect::Stribeck {
                peak_minus_coulomb_n,
                speed_m_s,
            } => r(&[*speed_m_s], 0) * peak_minus_coulomb_n,
            Effect::PositionRipple {
                sin_n,
                cos_n,
                period_m,
                harmonics,
            } => {
                let shape = [*period_m, (1 + harmonics.len()) as f64];
                let first = r(&shape, 0) * sin_n + r(&shape, 1) * cos_n;
                harmonics.iter().enumerate().fold(first, |f, (j, h)| {
                    f + r(&shape, 2 * j + 2) * h.sin_n + r(&shape, 2 * j + 3) * h.cos_n
                })
            }
            Effect::PositionSpring { stiffness_n_m } => r(&[], 0) * stiffness_n_m,
            Effect::QuadraticDrag { n_s2_m2 } => r(&[], 0) * n_s2_m2,
            Effect::LoadCoulomb { coulomb_per_load } => r(&[], 0) * coulomb_per_load,
            Effect::ViscousDrift { n_s_m_per_s } => r(&[], 0) * n_s_m_per_s,
            Effect::PeriodicDisturbance {
                sin_n,
                cos_n,
                frequency_hz,
            } => r(&[*frequency_hz], 0) * sin_n + r(&[*frequency_hz], 1) * cos_n,
            Effect::PositionCoulomb {
                profile_1_n,
                profile_2_n,
                profile_3_n,
                profile_4_n,
                from_m,
                to_m,
            } => [profile_1_n, profile_2_n, profile_3_n, profile_4_n]
                .iter()
                .enumerate()
                .map(|(i, c)| r(&[*from_m, *to_m], i) * *c)
                .sum(),
            Effect::Compliance { .. }
            | Effect::Backlash { .. }
            | Effect::Lugre { .. }
            | Effect::BoucWen { .. }
            | Effect::Learned { .. } => 0.0,
        }
    }

    /// Whether its force depends on the acceleration (a simulation solves for it).
    pub fn reads_acceleration(&self) -> bool {
        matches!(self, Effect::Learned { variable, times, .. }
            if *variable == Variable::Acceleration || *times == Multiplier::Acceleration)
    }

    /// The elasto-slide elements of a learned table of the position's history: (elastic
    /// range [m], slip force [N]) each; empty for every other effect.
    pub fn history_elements(&self) -> Vec<(f64, f64)> {
        match self {
            Effect::Learned {
                variable,
                knots,
                values,
                ..
            } if variable.has_memory() => {
                knots.iter().copied().zip(values.iter().copied()).collect()
            }
            _ => Vec::new(),
        }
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
        match self.clone() {
            Effect::Learned {
                variable,
                times,
                knots,
                values,
            } => {
                learned::check(variable, &knots, &values).map_err(|e| format!("{at}: {e}"))?;
                if variable.has_memory() && times != Multiplier::One {
                    return Err(format!(
                        "{at}: the position's history is a force of its own (times = \"one\"), \
                         not times = \"{}\"",
                        times.name()
                    ));
                }
            }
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
                harmonics,
            } => {
                finite.extend([("sin_n", sin_n), ("cos_n", cos_n)]);
                positive.push(("period_m", period_m));
                if harmonics.len() >= MAX_HARMONICS {
                    return Err(format!(
                        "{at}.harmonics: {} beyond the first, at most {}",
                        harmonics.len(),
                        MAX_HARMONICS - 1
                    ));
                }
                if harmonics
                    .iter()
                    .any(|h| !(h.sin_n.is_finite() && h.cos_n.is_finite()))
                {
                    return Err(format!(
                        "{at}.harmonics: every sin_n and cos_n must be finite"
                    ));
                }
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
            Effect::BoucWen {
                hysteresis_stiffness_n_m,
                beta_gamma_per_m,
                beta_delta_per_m,
            } => finite.extend([
                ("hysteresis_stiffness_n_m", hysteresis_stiffness_n_m),
                ("beta_gamma_per_m", beta_gamma_per_m),
                ("beta_delta_per_m", beta_delta_per_m),
            ]),
            Effect::ViscousDrift { n_s_m_per_s } => finite.push(("n_s_m_per_s", n_s_m_per_s)),
            Effect::PeriodicDisturbance {
                sin_n,
                cos_n,
                frequency_hz,
            } => {
                finite.extend([("sin_n", sin_n), ("cos_n", cos_n)]);
                positive.push(("frequency_hz", frequency_hz));
            }
            Effect::PositionCoulomb {
                profile_1_n,
                profile_2_n,
                profile_3_n,
                profile_4_n,
                from_m,
                to_m,
            } => {
                finite.extend([
                    ("profile_1_n", profile_1_n),
                    ("profile_2_n", profile_2_n),
                    ("profile_3_n", profile_3_n),
                    ("profile_4_n", profile_4_n),
                    ("from_m", from_m),
                    ("to_m", to_m),
                ]);
                if to_m <= from_m {
                    return Err(format!(
                        "{at}.to_m = {to_m}: must be beyond from_m = {from_m}"
                    ));
                }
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
        if let Some(load_mass_kg) = self.load_mass_kg()
            && load_mass_kg >= mass_kg
        {
            return Err(format!(
                "{at}.load_mass_kg = {load_mass_kg}: must be below the axis's whole mass {mass_kg}"
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact step against the rate equation integrated in a million small steps, on both
    /// sides of zero and across it, for a branch that saturates and one that stiffens (the
    /// benchmark's βγ = 800, βδ = −1100 per metre).
    #[test]
    fn the_bouc_wen_step_is_the_rate_equation_solved() {
        let fine = |mut w: f64, dq: f64, bg: f64, bd: f64| {
            let steps = 1_000_000;
            let h = dq / steps as f64;
            for _ in 0..steps {
                w += h - bg * h.abs() * w - bd * h * w.abs();
            }
            w
        };
        for (bg, bd) in [
            (800.0, -1100.0),
            (3000.0, 1500.0),
            (0.0, 0.0),
            (-200.0, 100.0),
        ] {
            for (w, dq) in [
                (0.0, 1e-3),
                (2e-4, 5e-4),
                (-4e-4, 1e-3),
                (-4e-4, 1e-4),
                (3e-4, -1.2e-3),
                (-1e-4, -2e-4),
            ] {
                let exact = bouc_wen_advance(w, dq, bg, bd);
                let reference = fine(w, dq, bg, bd);
                assert!(
                    (exact - reference).abs() < 1e-6 * (1e-4 + reference.abs()),
                    "βγ {bg} βδ {bd} from {w} by {dq}: {exact} vs {reference}"
                );
            }
        }
        // Rate-independent: one move equals the same move in parts.
        let parts = (0..10).fold(-3e-4, |w, _| bouc_wen_advance(w, 1e-4, 800.0, -1100.0));
        assert!((parts - bouc_wen_advance(-3e-4, 1e-3, 800.0, -1100.0)).abs() < 1e-15);
    }

    /// One name per parameter: identification's coefficients and shape parameters are the
    /// fields `[[rig.effects]]` writes, and each kind makes its own effect back.
    #[test]
    fn each_kinds_parameters_are_its_effects_fields() {
        for kind in EffectKind::ALL {
            let shape: Vec<f64> = (0..kind.shape().len()).map(|i| 1.0 + i as f64).collect();
            let coefficients: Vec<f64> = (0..kind.coefficients().len())
                .map(|i| 0.5 + i as f64)
                .collect();
            let effect = kind.effect(&shape, &coefficients).unwrap();
            assert_eq!(effect.kind(), Some(kind));
            assert_eq!(EffectKind::from_name(kind.name()), Some(kind));
            let table = toml::Table::try_from(&effect).unwrap();
            let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
            keys.sort();
            let mut names: Vec<&str> = ["effect"]
                .iter()
                .chain(kind.coefficients())
                .chain(kind.shape())
                .copied()
                .collect();
            names.sort();
            assert_eq!(keys, names, "{kind:?}");
            assert_eq!(table["effect"].as_str(), Some(kind.name()));
        }
    }

    /// `scipy.special.eval_legendre(n, 0.37)` for n = 0–4.
    #[test]
    fn legendre_polynomials_are_scipys() {
        let want = [1.0, 0.37, -0.29465, -0.4283675, -0.05638045625];
        for (n, w) in want.iter().enumerate() {
            assert!((legendre(n, 0.37) - w).abs() < 1e-12, "P{n}");
        }
        // A friction profile over [0.1, 0.3]: its regressors are the polynomials at the mapped
        // position, signed by the motion, and held at the ends beyond.
        let kind = EffectKind::PositionCoulomb;
        let at = |q: f64, qd: f64| Point {
            q,
            qd,
            ..Point::default()
        };
        let shape = [0.1, 0.3];
        assert!((kind.regressor(&shape, at(0.237, 1.0), 1) - legendre(2, 0.37)).abs() < 1e-12);
        assert!((kind.regressor(&shape, at(0.237, -1.0), 0) + 0.37).abs() < 1e-12);
        assert_eq!(kind.regressor(&shape, at(0.5, 1.0), 3), 1.0);
        assert_eq!(kind.regressor(&shape, at(-0.5, 1.0), 0), -1.0);
    }

    #[test]
    fn the_declared_terms_fit_the_rigs_nominal_values() {
        let names: Vec<&str> = DeclaredTerm::RIGID_AXIS
            .iter()
            .map(|t| t.parameter())
            .collect();
        assert_eq!(names, ["mass_kg", "viscous_n_s_m", "coulomb_n", "offset_n"]);
        let x = Point {
            q: 0.1,
            qd: -0.2,
            qdd: 3.0,
            ..Point::default()
        };
        let r: Vec<f64> = DeclaredTerm::ALL.iter().map(|t| t.regressor(x)).collect();
        assert_eq!(r, [3.0, -0.2, -1.0, 1.0, 0.1]);
        // A declared spring's coefficient is a position spring's.
        assert_eq!(
            DeclaredTerm::Stiffness.parameter(),
            EffectKind::PositionSpring.coefficients()[0]
        );
    }

    #[test]
    fn a_ripple_regresses_on_its_phase_in_position() {
        let x = Point {
            q: 0.3e-3,
            qd: 0.1,
            ..Point::default()
        };
        let ripple = EffectKind::PositionRipple;
        let phase = std::f64::consts::TAU * 0.3e-3 / 2.5e-3;
        assert_eq!(ripple.regressor(&[2.5e-3], x, 0), phase.sin());
        assert_eq!(ripple.regressor(&[2.5e-3], x, 1), phase.cos());
        // With harmonics: the second's phase is twice the first's.
        assert_eq!(ripple.regressor(&[2.5e-3, 2.0], x, 3), (2.0 * phase).cos());
        assert_eq!(
            ripple.coefficient_names(&[2.5e-3, 2.0]),
            ["sin_n", "cos_n", "sin_2_n", "cos_2_n"]
        );
        let extents = Extents {
            min_speed: 1e-3,
            top_speed: 0.2,
            slow_speed: 0.01,
            position_span: 0.2,
            position_from: 0.0,
            position_to: 0.2,
            band_hz: 40.0,
            cutoff_hz: 100.0,
            duration_s: 25.0,
        };
        let range = &EffectKind::PositionRipple.shape_ranges(&extents).unwrap()[0];
        assert_eq!(range.name, "period_m");
        assert!((range.lo - 2.5e-4).abs() < 1e-15 && (range.hi - 0.02).abs() < 1e-15);
        let none = Extents {
            position_span: 0.0,
            ..extents
        };
        assert!(EffectKind::Backlash.shape_ranges(&none).is_none());
    }
}
