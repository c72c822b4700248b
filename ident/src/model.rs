//! A model of the axis: the declared terms and the effects found, each with its shape
//! parameters; its regressor columns on the samples, its least squares, and the axis it
//! describes for simulation.

use hil_rig::effects::{DeclaredTerm, Effect, EffectKind, Point};
use hil_sim::axis::Axis;

use crate::errors::Errors;
use crate::learned::Learned;
use crate::regression::lstsq;
use crate::signal::Samples;
use crate::{IdentError, IdentResult};

/// A term of a model: the declared rigid axis's, or an effect beyond it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Term {
    Declared(DeclaredTerm),
    Effect(EffectKind),
    /// A free-form table; its shape is its knots.
    Learned(Learned),
}

impl Term {
    pub fn name(self) -> &'static str {
        match self {
            Term::Declared(d) => d.name(),
            Term::Effect(e) => e.name(),
            Term::Learned(_) => "learned",
        }
    }

    /// Its coefficients for this shape, named with their units (a table's: its basis's,
    /// `free_1` …).
    pub fn coefficient_names(self, shape: &[f64]) -> Vec<String> {
        match self {
            Term::Declared(d) => vec![d.parameter().to_string()],
            Term::Effect(e) => e.coefficient_names(shape),
            Term::Learned(l) => (1..=l.basis(shape).len())
                .map(|i| format!("free_{i}"))
                .collect(),
        }
    }

    pub fn needs_load(self) -> bool {
        match self {
            Term::Declared(_) => false,
            Term::Effect(e) => e.needs_load(),
            Term::Learned(l) => l.needs_load(),
        }
    }
}

/// A model: its terms with their shape parameters.
#[derive(Debug, Clone)]
pub struct Model {
    pub terms: Vec<(Term, Vec<f64>)>,
}

impl Model {
    pub fn columns(&self, s: &Samples) -> IdentResult<(Vec<String>, Vec<Vec<f64>>)> {
        let mut names = Vec::new();
        let mut cols = Vec::new();
        for (term, shape) in &self.terms {
            let (n, c) = term_columns(s, *term, shape).ok_or_else(|| {
                IdentError::Input(format!(
                    "effect `{}` needs a column this record does not have",
                    term.name()
                ))
            })?;
            names.extend(n);
            cols.extend(c);
        }
        Ok((names, cols))
    }

    /// The identified axis, or `None` without a positive mass (nothing to simulate).
    pub fn axis(&self, theta: &[f64], s: &Samples) -> Option<Axis> {
        let mut axis = Axis {
            mass_kg: 0.0,
            viscous_n_s_m: 0.0,
            coulomb_n: 0.0,
            offset_n: 0.0,
            effects: Vec::new(),
        };
        let mut at = 0;
        for (term, shape) in &self.terms {
            if term.needs_load() && !s.has_load {
                continue;
            }
            let n = term.coefficient_names(shape).len();
            let c = theta.get(at..at + n)?;
            at += n;
            match term {
                Term::Declared(DeclaredTerm::Inertia) => axis.mass_kg = c[0],
                Term::Declared(DeclaredTerm::Viscous) => axis.viscous_n_s_m = c[0],
                Term::Declared(DeclaredTerm::Coulomb) => axis.coulomb_n = c[0],
                Term::Declared(DeclaredTerm::Offset) => axis.offset_n = c[0],
                Term::Declared(DeclaredTerm::Stiffness) => {
                    axis.effects.push(Effect::PositionSpring {
                        stiffness_n_m: c[0],
                    })
                }
                Term::Effect(kind) => axis.effects.push(kind.effect(shape, c)?),
                Term::Learned(l) => axis.effects.push(Effect::Learned {
                    variable: l.variable,
                    times: l.times,
                    knots: shape.clone(),
                    values: l.values(shape, c),
                }),
            }
        }
        (axis.mass_kg > 0.0).then_some(axis)
    }

    /// Where the coefficients of term `at` lie among the model's (the names of two effects'
    /// coefficients may be the same: a ripple's and a periodic disturbance's `sin_n`).
    pub fn coefficients_of(&self, at: usize) -> std::ops::Range<usize> {
        let count = |t: &(Term, Vec<f64>)| t.0.coefficient_names(&t.1).len();
        let start: usize = self.terms[..at].iter().map(count).sum();
        start..start + self.terms.get(at).map_or(0, count)
    }

    /// Every coefficient's name, an effect's prefixed with the effect's (`position_ripple.sin_n`).
    pub fn qualified_names(&self) -> Vec<String> {
        self.terms
            .iter()
            .flat_map(|(term, shape)| {
                term.coefficient_names(shape)
                    .into_iter()
                    .map(move |n| match term {
                        Term::Declared(_) => n,
                        Term::Effect(e) => format!("{}.{n}", e.name()),
                        Term::Learned(l) => format!("learned {}.{n}", l.label()),
                    })
            })
            .collect()
    }

    /// Every library effect's shape parameter, prefixed with the effect's
    /// (`bouc_wen.beta_gamma_per_m`), with its value.
    pub fn qualified_shapes(&self) -> Vec<(String, f64)> {
        self.terms
            .iter()
            .filter_map(|(term, shape)| match term {
                Term::Effect(e) => Some(
                    e.shape()
                        .iter()
                        .zip(shape)
                        .map(|(n, v)| (format!("{}.{n}", e.name()), *v))
                        .collect::<Vec<_>>(),
                ),
                _ => None,
            })
            .flatten()
            .collect()
    }

    /// Shape parameters of all its terms.
    pub fn shape_count(&self) -> usize {
        self.terms.iter().map(|t| t.1.len()).sum()
    }
}

/// A term's columns on the samples: its regressors at the record's rate, decimated; `None`
/// when the record lacks what it needs (a load) or the shape does not fit the term.
pub fn term_columns(
    s: &Samples,
    term: Term,
    shape: &[f64],
) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    let names = term.coefficient_names(shape);
    let at = |k: usize| Point {
        q: s.full_q[k],
        qd: s.full_qd[k],
        qdd: s.full_qdd[k],
        load: s.full_load.as_ref().map_or(0.0, |l| l[k]),
        t: k as f64 * s.dt_s,
        input: s.full_input[k],
    };
    let columns = match term {
        Term::Declared(DeclaredTerm::Offset) => vec![vec![1.0; s.index.len()]],
        Term::Declared(d) => vec![s.column(|k| d.regressor(at(k)))],
        _ if term.needs_load() && !s.has_load => return None,
        Term::Learned(l) => {
            if shape.len() < 2 {
                return None;
            }
            l.full_columns(shape, at, s.full_q.len())
                .iter()
                .map(|c| s.column(|k| c[k]))
                .collect()
        }
        Term::Effect(kind) if kind.is_dynamic() => kind
            .dynamic_columns(shape, &s.full_q, &s.full_qd, &s.full_qdd, s.dt_s)?
            .iter()
            .map(|c| s.column(|k| c[k]))
            .collect(),
        Term::Effect(kind) => (0..names.len())
            .map(|i| s.column(|k| kind.regressor(shape, at(k), i)))
            .collect(),
    };
    Some((names, columns))
}

pub fn predicted(cols: &[Vec<f64>], theta: &[f64], i: usize) -> f64 {
    cols.iter().zip(theta).map(|(c, t)| c[i] * t).sum()
}

pub fn errors(cols: &[Vec<f64>], theta: &[f64], y: &[f64]) -> Errors {
    let mut rss = 0.0;
    let mut norm = 0.0;
    for (i, yi) in y.iter().enumerate() {
        rss += (yi - predicted(cols, theta, i)).powi(2);
        norm += yi * yi;
    }
    Errors {
        force_relerr_pct: 100.0 * (rss / norm.max(1e-300)).sqrt(),
        force_rms_n: (rss / y.len().max(1) as f64).sqrt(),
        samples: y.len(),
        ..Errors::default()
    }
}

/// Least squares of `model` on samples `s`: parameters by name and the errors.
pub fn fit(model: &Model, s: &Samples) -> IdentResult<(Vec<String>, Vec<f64>, Errors)> {
    let (names, cols) = model.columns(s)?;
    let all: Vec<usize> = (0..s.force.len()).collect();
    let f = lstsq(&cols, &s.force, &all)
        .ok_or_else(|| IdentError::Input("too few samples for the model".to_string()))?;
    let e = errors(&cols, &f.theta, &s.force);
    Ok((names, f.theta, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two effects may name a coefficient alike; each one's are found by position.
    #[test]
    fn each_terms_coefficients_are_found_by_position_and_named_with_their_effect() {
        let model = Model {
            terms: vec![
                (Term::Declared(DeclaredTerm::Inertia), Vec::new()),
                (Term::Effect(EffectKind::PositionRipple), vec![2.5e-3, 2.0]),
                (Term::Effect(EffectKind::PeriodicDisturbance), vec![5.3]),
            ],
        };
        assert_eq!(model.coefficients_of(0), 0..1);
        assert_eq!(model.coefficients_of(1), 1..5);
        assert_eq!(model.coefficients_of(2), 5..7);
        assert_eq!(
            model.qualified_names(),
            [
                "mass_kg",
                "position_ripple.sin_n",
                "position_ripple.cos_n",
                "position_ripple.sin_2_n",
                "position_ripple.cos_2_n",
                "periodic_disturbance.sin_n",
                "periodic_disturbance.cos_n",
            ]
        );
    }
}
