//! Free-form terms: the competitor every library effect must beat before it is named, and the
//! effect identification learns where none of the library explains the residual as well.
//!
//! A free-form term is a table in one variable (`hil_rig::learned`): values at knots placed at
//! quantiles of the variable over the kept samples, linear between. Its knot count is chosen by
//! held-out error. The table holds only what the declared model cannot: its values are
//! constrained (in knot space) to carry no constant (the offset, or for a table times the
//! direction the Coulomb level), a velocity table no step at standstill and no line (Coulomb,
//! viscous), an acceleration table no line (the mass), a load table no line (the load's gain
//! taken wrong, which the diagnostics tell with the factor it wants); an input table is zero
//! over the smaller half of the commands (the drive's gain at small commands is the declared
//! one, so what it learns is how the gain changes at large ones). Without these the
//! decomposition between the declared terms and the table would not be unique.
//!
//! The position's history is learned as elasto-slide elements (`hil_rig::learned`), their
//! elastic ranges at quantiles of the half travels between the record's reversals: an element
//! whose range no move exceeds would be a spring (the declared stiffness), one whose range
//! every move exceeds the Coulomb level; between, the elements carry what a force of the
//! position at one instant cannot, the branch the axis came by.

use std::collections::BTreeMap;

use hil_control::Mat;
use hil_rig::effects::EffectKind;
use hil_rig::learned::{Multiplier, Variable, weights};
use serde::Serialize;

use crate::signal::Samples;

/// A free-form term's kind: the variable of its table and what the table multiplies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Learned {
    pub variable: Variable,
    pub times: Multiplier,
}

const fn learned(variable: Variable, times: Multiplier) -> Learned {
    Learned { variable, times }
}

/// The free-form terms tried in every round.
pub const CANDIDATES: [Learned; 11] = [
    learned(Variable::Velocity, Multiplier::One),
    learned(Variable::Position, Multiplier::One),
    learned(Variable::Position, Multiplier::Direction),
    learned(Variable::Acceleration, Multiplier::One),
    learned(Variable::Input, Multiplier::One),
    learned(Variable::Time, Multiplier::One),
    learned(Variable::Time, Multiplier::Velocity),
    learned(Variable::Time, Multiplier::Acceleration),
    learned(Variable::Load, Multiplier::One),
    learned(Variable::Load, Multiplier::Direction),
    learned(Variable::PositionHistory, Multiplier::One),
];

/// Knot counts tried (for a velocity table, per side).
const KNOTS: [usize; 6] = [3, 5, 8, 12, 16, 24];
const VELOCITY_KNOTS: [usize; 7] = [2, 3, 4, 6, 8, 12, 16];
/// Elasto-slide elements tried: each is a column over the whole record (and a state the
/// simulation carries), so fewer than a table's knots.
const HISTORY_ELEMENTS: [usize; 5] = [2, 3, 4, 6, 8];

impl Learned {
    /// How the report names it: `velocity`, `position × direction`, `time × acceleration`.
    pub fn label(self) -> String {
        match self.times {
            Multiplier::One => self.variable.name().to_string(),
            t => format!("{} × {}", self.variable.name(), t.name()),
        }
    }

    pub fn needs_load(self) -> bool {
        self.variable == Variable::Load
    }

    /// The free-form term a library effect is judged against: the same variables.
    pub fn competitor_of(kind: EffectKind) -> Learned {
        use EffectKind as K;
        match kind {
            K::AsymmetricViscous | K::AsymmetricCoulomb | K::Stribeck | K::QuadraticDrag => {
                learned(Variable::Velocity, Multiplier::One)
            }
            K::Lugre => learned(Variable::Velocity, Multiplier::One),
            K::PositionRipple | K::PositionSpring => learned(Variable::Position, Multiplier::One),
            K::PositionCoulomb => learned(Variable::Position, Multiplier::Direction),
            K::LoadCoulomb => learned(Variable::Load, Multiplier::Direction),
            K::ViscousDrift => learned(Variable::Time, Multiplier::Velocity),
            K::PeriodicDisturbance => learned(Variable::Time, Multiplier::One),
            K::Compliance | K::Backlash => learned(Variable::Acceleration, Multiplier::One),
            K::BoucWen => learned(Variable::PositionHistory, Multiplier::One),
        }
    }

    /// The knot counts to try.
    pub fn knot_counts(self) -> &'static [usize] {
        match self.variable {
            Variable::Velocity => &VELOCITY_KNOTS,
            Variable::PositionHistory => &HISTORY_ELEMENTS,
            _ => &KNOTS,
        }
    }

    /// `count` knots at quantiles of the variable over the kept samples (for velocity, `count`
    /// on each side that moves); `None` when the samples cannot place two distinct knots.
    pub fn knots(self, s: &Samples, count: usize) -> Option<Vec<f64>> {
        if self.variable.has_memory() {
            return element_ranges(s, count);
        }
        let values = self.at_kept(s)?;
        let mut knots = if self.variable == Variable::Velocity {
            let negative: Vec<f64> = values.iter().copied().filter(|v| *v < 0.0).collect();
            let positive: Vec<f64> = values.iter().copied().filter(|v| *v > 0.0).collect();
            // A side with few samples has no table: its knots would fit single moves.
            let mut k = Vec::new();
            for side in [negative, positive] {
                if side.len() >= 20 * count {
                    k.extend(quantiles(side, count));
                }
            }
            k
        } else {
            quantiles(values, count)
        };
        knots.dedup();
        (knots.len() >= 2).then_some(knots)
    }

    /// The variable at the kept samples.
    fn at_kept(self, s: &Samples) -> Option<Vec<f64>> {
        let full: &[f64] = match self.variable {
            Variable::Position | Variable::PositionHistory => return Some(s.q.clone()),
            Variable::Velocity => return Some(s.qd.clone()),
            Variable::Time => return Some(s.t.clone()),
            Variable::Acceleration => &s.full_qdd,
            Variable::Input => &s.full_input,
            Variable::Load => s.full_load.as_deref()?,
        };
        Some(s.index.iter().map(|&k| full[k]).collect())
    }

    /// The constraints on the table's values (columns of a knots × r matrix, in knot space)
    /// that keep out what the declared model spans.
    fn constraints(self, knots: &[f64]) -> Vec<Vec<f64>> {
        let ones = vec![1.0; knots.len()];
        match (self.variable, self.times) {
            (Variable::Velocity, Multiplier::One) => {
                vec![
                    ones,
                    knots.iter().map(|k| k.signum()).collect(),
                    knots.to_vec(),
                ]
            }
            // A line in the load is its gain taken wrong, which the diagnostics tell with the
            // factor it wants (`unexplained` against load); the table learns the rest.
            (Variable::Acceleration | Variable::Load, Multiplier::One) => {
                vec![ones, knots.to_vec()]
            }
            (Variable::Input, Multiplier::One) => {
                // Zero over the smaller half of the commands (and at the two knots around zero
                // command): the force is the input times its gain, so a table free over all
                // commands would learn the force itself (the identity) and leave the declared
                // terms nothing. Pinned there, the declared terms are fitted on the small
                // commands and the table learns how the gain differs at the large ones.
                let mut magnitudes: Vec<f64> = knots.iter().map(|k| k.abs()).collect();
                magnitudes.sort_by(f64::total_cmp);
                let median = magnitudes[magnitudes.len() / 2];
                let above = knots.partition_point(|k| *k <= 0.0);
                let around = above.clamp(1, knots.len() - 1);
                let unit = |j: usize| {
                    (0..knots.len())
                        .map(|m| f64::from(u8::from(m == j)))
                        .collect()
                };
                (0..knots.len())
                    .filter(|&j| knots[j].abs() <= median || j == around - 1 || j == around)
                    .map(unit)
                    .collect()
            }
            // Each element is bounded and none spans a line: free (the ranges keep them apart
            // from the spring and the Coulomb level, [`element_ranges`]).
            (Variable::PositionHistory, _) => Vec::new(),
            _ => vec![ones],
        }
    }

    /// An orthonormal basis (knots × free dimensions) of the table values the constraints
    /// allow; empty when none are free.
    pub fn basis(self, knots: &[f64]) -> Vec<Vec<f64>> {
        let k = knots.len();
        let c = self.constraints(knots);
        if c.is_empty() {
            let unit = |j: usize| (0..k).map(|i| f64::from(u8::from(i == j))).collect();
            return (0..k).map(unit).collect();
        }
        let cm = Mat::from_fn(k, c.len(), |i, j| c[j][i]);
        // The projector onto the constraints' complement, and its range by SVD.
        let svd = cm.clone().svd(true, false);
        let u = svd.u.unwrap_or_else(|| Mat::zeros(k, 0));
        let top = svd.singular_values.max();
        let rank = svd
            .singular_values
            .iter()
            .filter(|s| **s > 1e-10 * top)
            .count();
        let used = Mat::from_fn(k, rank, |i, j| u[(i, j)]);
        let complement = Mat::identity(k, k) - &used * used.transpose();
        let svd = complement.svd(true, false);
        let u = svd.u.unwrap_or_else(|| Mat::zeros(k, 0));
        (0..svd.singular_values.len())
            .filter(|&j| svd.singular_values[j] > 0.5)
            .map(|j| (0..k).map(|i| u[(i, j)]).collect())
            .collect()
    }

    /// The table's values at its knots for coefficients `c` of its basis.
    pub fn values(self, knots: &[f64], c: &[f64]) -> Vec<f64> {
        let basis = self.basis(knots);
        (0..knots.len())
            .map(|i| basis.iter().zip(c).map(|(b, c)| b[i] * c).sum())
            .collect()
    }

    /// Its regressor columns at the record's rate (before decimation): the table's basis at
    /// each sample's variable, times the multiplier.
    pub fn full_columns(
        self,
        knots: &[f64],
        at: impl Fn(usize) -> hil_rig::effects::Point,
        n: usize,
    ) -> Vec<Vec<f64>> {
        let basis = self.basis(knots);
        if self.variable.has_memory() {
            let q: Vec<f64> = (0..n).map(|k| at(k).q).collect();
            return hil_rig::learned::history_columns(knots, &q);
        }
        let mut columns = vec![vec![0.0; n]; basis.len()];
        for k in 0..n {
            let x = at(k);
            let Some(w) = weights(self.variable, knots, self.variable.at(x)) else {
                continue;
            };
            let m = self.times.at(x);
            for (column, b) in columns.iter_mut().zip(&basis) {
                column[k] = m * (w[0].1 * b[w[0].0] + w[1].1 * b[w[1].0]);
            }
        }
        columns
    }
}

/// `count` elastic ranges for the position's history at quantiles 0.1 … 0.9 of the half
/// travels between the record's reversals (of the filtered velocity): a range below every
/// half travel slips on every move (the Coulomb level's regressor), one above every half
/// travel never slips (the spring's). Travels under a thousandth of the record's span (the
/// noise of a standstill) are not moves. `None` with fewer than ten moves per element.
fn element_ranges(s: &Samples, count: usize) -> Option<Vec<f64>> {
    let (q, qd) = (&s.full_q, &s.full_qd);
    let span = q.iter().fold(f64::NEG_INFINITY, |m, x| m.max(*x))
        - q.iter().fold(f64::INFINITY, |m, x| m.min(*x));
    let mut halves = Vec::new();
    let (mut from, mut direction) = (q.first().copied()?, 0.0);
    for (x, v) in q.iter().zip(qd) {
        let d = v.signum();
        if *v != 0.0 && d != direction {
            let half = 0.5 * (x - from).abs();
            if direction != 0.0 && half > 1e-3 * span {
                halves.push(half);
            }
            (from, direction) = (*x, d);
        }
    }
    if halves.len() < 10 * count {
        return None;
    }
    halves.sort_by(f64::total_cmp);
    let last = (halves.len() - 1) as f64;
    let mut ranges: Vec<f64> = (0..count)
        .map(|i| {
            let p = 0.1 + 0.8 * i as f64 / (count - 1).max(1) as f64;
            halves[(p * last).round() as usize]
        })
        .collect();
    ranges.dedup();
    (ranges.len() >= 2 && ranges[0] > 0.0).then_some(ranges)
}

/// `count` values at evenly spaced quantiles of `values`, from the smallest to the largest.
fn quantiles(mut values: Vec<f64>, count: usize) -> Vec<f64> {
    values.sort_by(f64::total_cmp);
    if values.is_empty() || count < 2 {
        return Vec::new();
    }
    let last = values.len() - 1;
    (0..count)
        .map(|i| values[(i * last + (count - 1) / 2) / (count - 1)])
        .collect()
}

/// A learned effect as the report gives it: its table and what its shape says.
#[derive(Debug, Clone, Serialize)]
pub struct LearnedTable {
    pub variable: String,
    pub times: String,
    /// In the variable's unit.
    pub knots: Vec<f64>,
    /// In `unit`.
    pub values: Vec<f64>,
    pub unit: String,
    /// Its shape in words: odd or even, monotone, a bump at X, a step at time T of size S,
    /// a gain that sags or rises.
    pub shape: String,
    /// Numbers of the shape (`bump_at`, `bump_size`, `slope` of a monotone table, `step_at_s`,
    /// `step_size`, `gain_ratio`, `odd_share`; a velocity table's per side, `_positive` and
    /// `_negative`), in the variable's and the values' units.
    pub shape_params: BTreeMap<String, f64>,
}

impl LearnedTable {
    /// `spring_n_m`: the model's linear spring beside the table (a declared stiffness, a
    /// `position_spring`), which a position table's restoring force is described with.
    pub fn new(l: Learned, knots: &[f64], values: &[f64], spring_n_m: f64) -> LearnedTable {
        let (mut shape, mut shape_params) = if l.variable.has_memory() {
            hysteresis_shape(knots, values, spring_n_m)
        } else {
            describe(l, knots, values)
        };
        if l.variable == Variable::Position && l.times == Multiplier::One {
            let total: Vec<f64> = knots
                .iter()
                .zip(values)
                .map(|(k, v)| v + spring_n_m * k)
                .collect();
            if let Some((words, params)) = spring_shape(knots, &total, spring_n_m) {
                shape = format!("{shape}; {words}");
                shape_params.extend(params);
            }
        }
        LearnedTable {
            variable: l.variable.name().to_string(),
            times: l.times.name().to_string(),
            knots: knots.to_vec(),
            values: values.to_vec(),
            unit: l.times.value_unit().to_string(),
            shape,
            shape_params,
        }
    }
}

/// The table's shape in words and numbers. Every statement is about the table's deviation
/// from the line through its ends (per side for velocity), which is what the declared terms
/// cannot carry: a bump or dip where one knot stands out, a step where one split between knots
/// explains most of the variation (time), a monotone rise or fall otherwise; an input table's
/// effect on the drive's gain at large commands against small; a velocity table's odd share.
pub fn describe(l: Learned, knots: &[f64], values: &[f64]) -> (String, BTreeMap<String, f64>) {
    let mut params = BTreeMap::new();
    let unit = l.times.value_unit();
    let mut words = Vec::new();
    let sides: Vec<(usize, usize)> = if l.variable == Variable::Velocity {
        let split = knots.partition_point(|k| *k < 0.0);
        [(0, split), (split, knots.len())]
            .into_iter()
            .filter(|(a, b)| b - a >= 2)
            .collect()
    } else {
        vec![(0, knots.len())]
    };
    if l.variable == Variable::Time
        && let Some((at, size, explained)) = best_step(knots, values)
        && explained >= 0.8
    {
        params.insert("step_at_s".into(), at);
        params.insert("step_size".into(), size);
        let what = match l.times {
            Multiplier::Acceleration => "the mass changes",
            Multiplier::Velocity => "the viscous coefficient changes",
            Multiplier::Direction => "the Coulomb level changes",
            Multiplier::One => "a force changes",
        };
        words.push(format!(
            "{what} by {size:+.4} {unit} at t ≈ {at:.2} s (a step)"
        ));
        return (words.join("; "), params);
    }
    for &(a, b) in &sides {
        let suffix = if sides.len() > 1 {
            ["_negative", "_positive"][usize::from(knots[a] > 0.0)]
        } else {
            ""
        };
        if let Some(w) = side_shape(l, &knots[a..b], &values[a..b], suffix, &mut params) {
            words.push(w);
        }
    }
    if l.variable == Variable::Input
        && let Some(ratio) = gain_ratio(knots, values)
    {
        params.insert("gain_ratio".into(), ratio);
        words.push(if ratio < 1.0 {
            format!(
                "the drive's gain at its largest commands is {ratio:.3} of its gain at small \
                 ones (it sags or saturates)"
            )
        } else {
            format!(
                "the drive's gain at its largest commands is {ratio:.3} of its gain at small \
                 ones (a dead band, or a gain that rises)"
            )
        });
    }
    if l.variable == Variable::Velocity
        && let Some(odd) = odd_share(Variable::Velocity, knots, values)
    {
        params.insert("odd_share".into(), odd);
        words.push(format!(
            "{} ({:.0} % of it odd in velocity)",
            if odd >= 0.8 {
                "odd: the same in both directions, as friction"
            } else if odd <= 0.2 {
                "even: one sign in both directions"
            } else {
                "differs by direction"
            },
            odd * 100.0
        ));
    }
    if words.is_empty() {
        words.push(format!("a free-form function of {}", l.variable.name()));
    }
    (words.join("; "), params)
}

/// The position's history in words: a hysteresis, its stiffness just after a reversal (the
/// elements all elastic) beside the model's linear spring, and its loop over the record's
/// large moves, ±A with A the largest element's range: the work one cycle takes (positive:
/// it dissipates, as friction does) and how far apart its two branches pass the middle. The
/// loop is run through the elements themselves, so that signed slip forces are told right.
fn hysteresis_shape(
    ranges: &[f64],
    slip_forces: &[f64],
    spring_n_m: f64,
) -> (String, BTreeMap<String, f64>) {
    let reversal: f64 = ranges.iter().zip(slip_forces).map(|(r, f)| f / r).sum();
    let amplitude = ranges.last().copied().unwrap_or(0.0);
    let (energy, width) = loop_of(ranges, slip_forces, amplitude);
    let params = BTreeMap::from([
        ("elements".to_string(), ranges.len() as f64),
        ("reversal_stiffness_n_m".to_string(), reversal),
        ("loop_amplitude_m".to_string(), amplitude),
        ("loop_energy_j".to_string(), energy),
        ("loop_width_n".to_string(), width),
    ]);
    let spring = if spring_n_m == 0.0 {
        String::new()
    } else {
        format!(" (beside the model's linear spring, {spring_n_m:.4} N/m)")
    };
    let dissipates = if energy > 0.0 {
        "it dissipates, as friction does"
    } else {
        "it gives work back: not a loop that dissipates"
    };
    let words = format!(
        "a hysteresis: a force of the position's history ({} elasto-slide elements, ranges          {:.4e}…{amplitude:.4e} m); just after a reversal its stiffness is {reversal:.4}          N/m{spring}; a cycle of ±{amplitude:.4e} m takes {energy:.4e} J ({dissipates}), its          branches {width:.4} N apart at the middle",
        ranges.len(),
        ranges.first().copied().unwrap_or(0.0),
    );
    (words, params)
}

/// The work a cycle of ±`amplitude` takes through the elements, from relaxed and after one
/// cycle to settle, and how far apart its rising and falling branches pass the middle.
fn loop_of(ranges: &[f64], slip_forces: &[f64], amplitude: f64) -> (f64, f64) {
    const QUARTER: usize = 100;
    // 0 → A, then the measured cycle A → −A → A in equal steps.
    let mut path: Vec<f64> = (0..QUARTER)
        .map(|i| amplitude * i as f64 / QUARTER as f64)
        .collect();
    let start = path.len();
    for i in 0..=4 * QUARTER {
        let u = i as f64 / (4 * QUARTER) as f64;
        path.push(if u <= 0.5 {
            amplitude * (1.0 - 4.0 * u)
        } else {
            amplitude * (4.0 * u - 3.0)
        });
    }
    let columns = hil_rig::learned::history_columns(ranges, &path);
    let force = |k: usize| -> f64 { columns.iter().zip(slip_forces).map(|(c, f)| c[k] * f).sum() };
    let energy = (start..path.len() - 1)
        .map(|k| 0.5 * (force(k) + force(k + 1)) * (path[k + 1] - path[k]))
        .sum();
    // The middle of the falling branch (u = ¼) and of the rising one (u = ¾).
    let width = force(start + 3 * QUARTER) - force(start + QUARTER);
    (energy, width)
}

/// The shape of one side of a table (`k`, `v`): a bump or dip out of the line through its
/// ends, or a monotone rise or fall; its numbers into `params` with `suffix`.
fn side_shape(
    l: Learned,
    k: &[f64],
    v: &[f64],
    suffix: &str,
    params: &mut BTreeMap<String, f64>,
) -> Option<String> {
    let unit = l.times.value_unit();
    let var_unit = l.variable.unit();
    let chord = |i: usize| v[0] + (v[v.len() - 1] - v[0]) * (k[i] - k[0]) / (k[k.len() - 1] - k[0]);
    let deviation: Vec<f64> = (0..k.len()).map(|i| v[i] - chord(i)).collect();
    let (imax, dmax) = deviation
        .iter()
        .enumerate()
        .fold(
            (0, 0.0_f64),
            |m, (i, d)| if d.abs() > m.1.abs() { (i, *d) } else { m },
        );
    let opposite = deviation
        .iter()
        .filter(|d| d.signum() != dmax.signum())
        .fold(0.0_f64, |m, d| m.max(d.abs()));
    let rising = v.windows(2).all(|w| w[1] >= w[0]);
    let falling = v.windows(2).all(|w| w[1] <= w[0]);
    let spread = v.iter().fold(f64::NEG_INFINITY, |m, x| m.max(*x))
        - v.iter().fold(f64::INFINITY, |m, x| m.min(*x));
    // A bump stands out of the line through the ends by a good part of the table's whole
    // variation, on one side of it; a deviation within a line's rounding is none.
    if imax > 0
        && imax + 1 < k.len()
        && dmax.abs() > 2.0 * opposite
        && dmax.abs() >= 0.25 * spread
        && dmax != 0.0
    {
        let kind = if dmax > 0.0 { "a bump" } else { "a dip" };
        params.insert(format!("bump_at{suffix}"), k[imax]);
        params.insert(format!("bump_size{suffix}"), dmax);
        return Some(format!(
            "{kind} at {} = {:.4} {var_unit} of {dmax:+.4} {unit}",
            l.variable.name(),
            k[imax]
        ));
    } else if rising || falling {
        params.insert(
            format!("slope{suffix}"),
            (v[v.len() - 1] - v[0]) / (k[k.len() - 1] - k[0]),
        );
        return Some(format!(
            "{} over {} from {:.4} to {:.4} {var_unit}",
            if rising { "rising" } else { "falling" },
            l.variable.name(),
            k[0],
            k[k.len() - 1]
        ));
    }
    None
}

/// The split between knots that one step explains best: its position (midway between the two
/// knots), its size (mean after less mean before) and the share of the values' variance it
/// explains.
fn best_step(knots: &[f64], values: &[f64]) -> Option<(f64, f64, f64)> {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let total: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    if total <= 0.0 {
        return None;
    }
    (1..n)
        .map(|i| {
            let before = values[..i].iter().sum::<f64>() / i as f64;
            let after = values[i..].iter().sum::<f64>() / (n - i) as f64;
            let explained = (i * (n - i)) as f64 / n as f64 * (after - before).powi(2) / total;
            (0.5 * (knots[i - 1] + knots[i]), after - before, explained)
        })
        .max_by(|a, b| a.2.total_cmp(&b.2))
}

/// The drive's effective gain (1 − the table's slope) over the outer segments against the
/// segment around zero command, where the table is zero.
fn gain_ratio(knots: &[f64], values: &[f64]) -> Option<f64> {
    let n = knots.len();
    if n < 3 {
        return None;
    }
    let slope = |i: usize| (values[i + 1] - values[i]) / (knots[i + 1] - knots[i]);
    // The outermost segments on each side, weighted by their width.
    let (first, last) = (0, n - 2);
    let width = |i: usize| knots[i + 1] - knots[i];
    let outer = ((1.0 - slope(first)) * width(first) + (1.0 - slope(last)) * width(last))
        / (width(first) + width(last));
    outer.is_finite().then_some(outer)
}

/// A force of position that rises all along (with the model's spring, `total`) is a
/// restoring spring: hardening or softening by its stiffness at the ends of the travel
/// against that in the middle, and how odd it is about position zero (an oscillator's rest).
fn spring_shape(
    knots: &[f64],
    total: &[f64],
    spring_n_m: f64,
) -> Option<(String, BTreeMap<String, f64>)> {
    let ratio = stiffness_ratio(knots, total)?;
    let mut params = BTreeMap::from([("stiffness_ratio".to_string(), ratio)]);
    let odd = odd_share(Variable::Position, knots, total);
    if let Some(odd) = odd {
        params.insert("odd_share".into(), odd);
    }
    let symmetry = odd.map_or(String::new(), |odd| {
        format!(", {:.0} % of it odd about position zero", odd * 100.0)
    });
    let with = if spring_n_m == 0.0 {
        "as a spring".to_string()
    } else {
        format!("with the model's linear spring ({spring_n_m:.4} N/m)")
    };
    let kind = if ratio >= 1.1 {
        "hardening"
    } else if ratio <= 0.9 {
        "softening"
    } else {
        "linear"
    };
    Some((
        format!(
            "{with}: {kind}, its stiffness at the ends of the travel {ratio:.2}× that in the \
             middle{symmetry}"
        ),
        params,
    ))
}

/// A position table that rises (or falls) all along: the slope of its outermost segments
/// (weighted by their width) against the slope of the two segments around its middle knot —
/// a spring's stiffness at the ends of the travel against that in the middle.
fn stiffness_ratio(knots: &[f64], values: &[f64]) -> Option<f64> {
    let n = knots.len();
    if n < 4 {
        return None;
    }
    let rising = values.windows(2).all(|w| w[1] >= w[0]);
    let falling = values.windows(2).all(|w| w[1] <= w[0]);
    if !(rising || falling) {
        return None;
    }
    let secant = |a: usize, b: usize| (values[b] - values[a]) / (knots[b] - knots[a]);
    let outer = ((values[1] - values[0]) + (values[n - 1] - values[n - 2]))
        / ((knots[1] - knots[0]) + (knots[n - 1] - knots[n - 2]));
    let middle = n / 2;
    let inner = secant(middle - 1, middle + 1);
    let ratio = outer / inner;
    (ratio.is_finite() && inner != 0.0).then_some(ratio)
}

/// The share of a velocity (or position) table's variance over mirrored values that is odd:
/// f(−v) = −f(v), as friction is (as an oscillator's spring is about its rest).
fn odd_share(variable: Variable, knots: &[f64], values: &[f64]) -> Option<f64> {
    let split = knots.partition_point(|k| *k < 0.0);
    let (neg, pos) = (&knots[..split], &knots[split..]);
    if neg.len() < 2 || pos.len() < 2 {
        return None;
    }
    let lo = pos[0].max(-neg[neg.len() - 1]);
    let hi = pos[pos.len() - 1].min(-neg[0]);
    if hi <= lo {
        return None;
    }
    let (mut odd, mut even) = (0.0, 0.0);
    for i in 0..=40 {
        let v = lo + (hi - lo) * i as f64 / 40.0;
        let up = hil_rig::learned::value(variable, knots, values, v);
        let down = hil_rig::learned::value(variable, knots, values, -v);
        odd += (0.5 * (up - down)).powi(2);
        even += (0.5 * (up + down)).powi(2);
    }
    (odd + even > 0.0).then(|| odd / (odd + even))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The basis spans exactly the table values the constraints allow: orthonormal, and
    /// orthogonal to every constraint.
    #[test]
    fn the_basis_keeps_out_what_the_declared_model_spans() {
        let knots = [-0.2, -0.1, -0.01, 0.01, 0.1, 0.2];
        let l = learned(Variable::Velocity, Multiplier::One);
        let basis = l.basis(&knots);
        assert_eq!(basis.len(), 3);
        for c in l.constraints(&knots) {
            for b in &basis {
                let dot: f64 = b.iter().zip(&c).map(|(b, c)| b * c).sum();
                assert!(dot.abs() < 1e-12, "{dot}");
            }
        }
        for (i, a) in basis.iter().enumerate() {
            for (j, b) in basis.iter().enumerate() {
                let dot: f64 = a.iter().zip(b).map(|(a, b)| a * b).sum();
                assert!((dot - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
        // An input table is zero at the knots of small commands.
        let input = learned(Variable::Input, Multiplier::One);
        let knots = [-600.0, -300.0, -50.0, 40.0, 300.0, 600.0];
        // Pinned over the smaller half of the commands: free at ±600 N only.
        let values = input.values(&knots, &[1.0, -2.0]);
        for v in &values[1..5] {
            assert!(v.abs() < 1e-12, "{values:?}");
        }
        assert_eq!(input.basis(&knots).len(), 2);
    }

    /// The Silverbox's spring, k·q + k₃·q³ with k = 1, k₃ = 3.2 over ±0.2: a cubic table
    /// beside the declared line is hardening with the line (at the ends 1 + 3·3.2·q² against
    /// 1 in the middle, over the outer segments' width), odd; a spring that saturates is
    /// softening; a table that is not monotone is no spring.
    #[test]
    fn a_table_of_position_with_the_models_spring_is_told_as_a_spring() {
        let knots: Vec<f64> = (-4..=4).map(|i| f64::from(i) * 0.05).collect();
        let cubic: Vec<f64> = knots.iter().map(|q| 3.2 * q * q * q).collect();
        let table = LearnedTable::new(
            learned(Variable::Position, Multiplier::One),
            &knots,
            &cubic,
            1.0,
        );
        let ratio = table.shape_params["stiffness_ratio"];
        // Outer segments [0.15, 0.2]: secant 1 + 3.2·(0.15² + 0.15·0.2 + 0.2²); middle ±0.05: 1 + 3.2·0.05².
        let want = (1.0 + 3.2 * (0.0225 + 0.03 + 0.04)) / (1.0 + 3.2 * 0.0025);
        assert!((ratio - want).abs() < 1e-9, "{ratio} {want}");
        assert!(table.shape.contains("hardening"), "{}", table.shape);
        assert!((table.shape_params["odd_share"] - 1.0).abs() < 1e-12);
        let saturating: Vec<f64> = knots.iter().map(|q| (q / 0.1).tanh()).collect();
        let table = LearnedTable::new(
            learned(Variable::Position, Multiplier::One),
            &knots,
            &saturating,
            0.0,
        );
        assert!(table.shape.contains("softening"), "{}", table.shape);
        let bump: Vec<f64> = knots.iter().map(|q| (-q * q / 0.002).exp()).collect();
        let table = LearnedTable::new(
            learned(Variable::Position, Multiplier::One),
            &knots,
            &bump,
            0.0,
        );
        assert!(
            !table.shape_params.contains_key("stiffness_ratio"),
            "{}",
            table.shape
        );
    }

    /// Two elements, one slipping over the record's large moves and one (the largest range)
    /// elastic: the loop is the slipping one's elastoplastic loop, 4·f·(A − r) of work, its
    /// branches 2·f apart; the stiffness after a reversal is Σ f/r, signs included.
    #[test]
    fn a_hysteresis_is_told_by_its_reversal_stiffness_and_its_loop() {
        let table = LearnedTable::new(
            learned(Variable::PositionHistory, Multiplier::One),
            &[1e-3, 4e-3],
            &[30.0, -10.0],
            0.0,
        );
        let p = &table.shape_params;
        assert!((p["reversal_stiffness_n_m"] - 27_500.0).abs() < 1e-9);
        assert_eq!(p["loop_amplitude_m"], 4e-3);
        assert!(
            (p["loop_energy_j"] - 4.0 * 30.0 * 3e-3).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p["loop_width_n"] - 60.0).abs() < 1e-9, "{p:?}");
        assert!(table.shape.starts_with("a hysteresis"), "{}", table.shape);
        assert!(table.shape.contains("it dissipates"), "{}", table.shape);
        let giving = LearnedTable::new(
            learned(Variable::PositionHistory, Multiplier::One),
            &[1e-3, 4e-3],
            &[-30.0, 10.0],
            0.0,
        );
        assert!(giving.shape.contains("gives work back"), "{}", giving.shape);
        // Free: one basis vector per element.
        assert_eq!(
            learned(Variable::PositionHistory, Multiplier::One)
                .basis(&[1e-3, 2e-3, 4e-3])
                .len(),
            3
        );
    }

    #[test]
    fn shapes_are_told_in_words_and_numbers() {
        // A bump at 0.1 m/s of 5 N on both sides: odd, a bump each side.
        let knots = [-0.2, -0.1, -0.02, 0.02, 0.1, 0.2];
        let values = [0.0, -5.0, 0.0, 0.0, 5.0, 0.0];
        let (words, p) = describe(
            learned(Variable::Velocity, Multiplier::One),
            &knots,
            &values,
        );
        assert_eq!(p["bump_at_positive"], 0.1);
        assert_eq!(p["bump_size_positive"], 5.0);
        assert_eq!(p["bump_at_negative"], -0.1);
        assert_eq!(p["bump_size_negative"], -5.0);
        assert!((p["odd_share"] - 1.0).abs() < 1e-12, "{words}");
        // A payload: the mass steps by 12 kg between the knots at 9.5 and 10.5 s.
        let knots: Vec<f64> = (0..21).map(|i| i as f64).collect();
        let values: Vec<f64> = (0..21).map(|i| if i >= 10 { 6.0 } else { -6.0 }).collect();
        let (words, p) = describe(
            learned(Variable::Time, Multiplier::Acceleration),
            &knots,
            &values,
        );
        assert_eq!(p["step_at_s"], 9.5);
        assert_eq!(p["step_size"], 12.0);
        assert!(words.starts_with("the mass changes by +12"), "{words}");
        // A gain that falls by a fifth beyond ±400 N.
        let knots = [-800.0, -400.0, -10.0, 10.0, 400.0, 800.0];
        let values = [-80.0, 0.0, 0.0, 0.0, 0.0, 80.0];
        let (_, p) = describe(learned(Variable::Input, Multiplier::One), &knots, &values);
        assert!((p["gain_ratio"] - 0.8).abs() < 1e-12, "{p:?}");
        // Quantiles: the ends and evenly spaced ranks between.
        assert_eq!(
            quantiles((0..11).map(f64::from).collect(), 3),
            [0.0, 5.0, 10.0]
        );
    }
}
