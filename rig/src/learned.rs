//! A learned effect: a force that is a free-form function of one variable of the axis — its
//! position, velocity, acceleration, the drive's force, the time, the measured load —
//! optionally times the direction of motion, the velocity or the acceleration. What
//! identification fits where no effect of the library explains the residual as well (an
//! amplifier whose gain sags, friction with a bump at one speed, a payload added mid-run), and
//! what `[[rig.effects]]` simulates as `effect = "learned"`.
//!
//! The function is a table: values at knots, linear between them and held beyond the ends (a
//! B-spline of degree one). A velocity table has its own knots on each side of standstill, so
//! that it can step at zero as Coulomb friction does. One definition, [`weights`], gives both
//! the table's value (simulation) and its regressors (identification).
//!
//! The position's history is the one variable with memory: a rate-independent hysteresis (a
//! Bouc–Wen element, a rolling guide's pre-sliding, a magnetic core) as a set of elasto-slide
//! elements in parallel (the generalised Maxwell-slip model, Lampaert, Al-Bender and Swevers
//! 2003; a Prandtl–Ishlinskii operator of stops). Its "table" is one element per knot: the knot
//! is the element's elastic range rᵢ [m], the value the force fᵢ at which it slips [N]. Each
//! element's normalised deflection sᵢ follows the position, `sᵢ ← clamp(sᵢ + Δq/rᵢ, −1, 1)`
//! from 0 (relaxed), and the force is `Σ fᵢ·sᵢ`. Its branches follow Masing's rules; a
//! table free in sign (fᵢ < 0) also gives branches that stiffen away from a reversal. One
//! definition, [`advance_history`], gives both the simulated force and the regressors.

use serde::{Deserialize, Serialize};

use crate::effects::{Point, sign0};

/// What a learned table is a function of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variable {
    /// The measured position [m].
    Position,
    /// The velocity [m/s]; knots on each side of zero.
    Velocity,
    /// The acceleration [m/s²].
    Acceleration,
    /// The force the drive is commanded to make (the input times its gain) [N].
    Input,
    /// Time since the start [s].
    Time,
    /// The measured external load [N].
    Load,
    /// The position's history [m]: elasto-slide elements, knots their elastic ranges and
    /// values the forces at which they slip (see the module's documentation).
    PositionHistory,
}

/// The most elasto-slide elements one axis simulates (its state is a fixed array).
pub const MAX_HISTORY_ELEMENTS: usize = 32;

/// What a learned table's value multiplies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Multiplier {
    /// The value is the force [N].
    #[default]
    One,
    /// The force is the value times the direction of motion, sign(q̇) [N]: friction that
    /// depends on where the axis is.
    Direction,
    /// The force is the value times the velocity [N·s/m]: a viscous coefficient that changes.
    Velocity,
    /// The force is the value times the acceleration [kg]: a mass that changes.
    Acceleration,
}

impl Variable {
    pub const ALL: [Variable; 7] = [
        Variable::Position,
        Variable::Velocity,
        Variable::Acceleration,
        Variable::Input,
        Variable::Time,
        Variable::Load,
        Variable::PositionHistory,
    ];

    /// Whether its force comes from a state of its own ([`advance_history`]), not from the
    /// variable's value at one instant.
    pub fn has_memory(self) -> bool {
        self == Variable::PositionHistory
    }

    pub fn name(self) -> &'static str {
        match self {
            Variable::Position => "position",
            Variable::Velocity => "velocity",
            Variable::Acceleration => "acceleration",
            Variable::Input => "input",
            Variable::Time => "time",
            Variable::Load => "load",
            Variable::PositionHistory => "position_history",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Variable::Position | Variable::PositionHistory => "m",
            Variable::Velocity => "m/s",
            Variable::Acceleration => "m/s²",
            Variable::Input | Variable::Load => "N",
            Variable::Time => "s",
        }
    }

    /// Its value at `x` (for the position's history, the position it has reached).
    pub fn at(self, x: Point) -> f64 {
        match self {
            Variable::Position | Variable::PositionHistory => x.q,
            Variable::Velocity => x.qd,
            Variable::Acceleration => x.qdd,
            Variable::Input => x.input,
            Variable::Time => x.t,
            Variable::Load => x.load,
        }
    }
}

impl Multiplier {
    pub fn name(self) -> &'static str {
        match self {
            Multiplier::One => "one",
            Multiplier::Direction => "direction",
            Multiplier::Velocity => "velocity",
            Multiplier::Acceleration => "acceleration",
        }
    }

    /// The unit of a table's values with this multiplier.
    pub fn value_unit(self) -> &'static str {
        match self {
            Multiplier::One | Multiplier::Direction => "N",
            Multiplier::Velocity => "N·s/m",
            Multiplier::Acceleration => "kg",
        }
    }

    pub fn at(self, x: Point) -> f64 {
        match self {
            Multiplier::One => 1.0,
            Multiplier::Direction => sign0(x.qd),
            Multiplier::Velocity => x.qd,
            Multiplier::Acceleration => x.qdd,
        }
    }
}

/// The two knots a table's value at `x` interpolates between, with their weights (the
/// piecewise-linear B-spline basis at `x`): held at the end knots beyond them. A velocity
/// table interpolates among the knots on the side of `x` (positive knots for a positive speed),
/// held at the slowest knot down to standstill, and is zero at standstill itself. `None` when
/// no knot applies.
pub fn weights(variable: Variable, knots: &[f64], x: f64) -> Option<[(usize, f64); 2]> {
    let range = if variable == Variable::Velocity {
        let first_positive = knots.partition_point(|k| *k <= 0.0);
        if x > 0.0 {
            first_positive..knots.len()
        } else if x < 0.0 {
            0..knots.partition_point(|k| *k < 0.0)
        } else {
            return None;
        }
    } else {
        0..knots.len()
    };
    let side = knots.get(range.clone())?;
    let (first, last) = (side.first()?, side.last()?);
    let at = range.start;
    if x <= *first {
        return Some([(at, 1.0), (at, 0.0)]);
    }
    if x >= *last {
        return Some([(range.end - 1, 1.0), (range.end - 1, 0.0)]);
    }
    // The segment [knots[i], knots[i+1]] that holds x.
    let i = side.partition_point(|k| *k <= x).saturating_sub(1);
    let (a, b) = (side[i], side[i + 1]);
    let w = (x - a) / (b - a);
    Some([(at + i, 1.0 - w), (at + i + 1, w)])
}

/// The table's value at `x`.
pub fn value(variable: Variable, knots: &[f64], values: &[f64], x: f64) -> f64 {
    weights(variable, knots, x).map_or(0.0, |w| {
        w.iter()
            .map(|(i, w)| w * values.get(*i).copied().unwrap_or(0.0))
            .sum()
    })
}

/// The force of a learned table at `x`; 0 for the position's history, whose force is its
/// elements' ([`history_force`]).
pub fn force(
    variable: Variable,
    times: Multiplier,
    knots: &[f64],
    values: &[f64],
    x: Point,
) -> f64 {
    if variable.has_memory() {
        return 0.0;
    }
    times.at(x) * value(variable, knots, values, variable.at(x))
}

/// The elasto-slide elements' deflections after the position moved by `dq`: each follows it
/// elastically within its range and slips at the range's end (exact for any `dq`, as the
/// stop operator is piecewise linear in the position).
pub fn advance_history(ranges_m: &[f64], deflections: &mut [f64], dq: f64) {
    for (s, r) in deflections.iter_mut().zip(ranges_m) {
        *s = (*s + dq / r).clamp(-1.0, 1.0);
    }
}

/// The elements' force at their deflections: `Σ fᵢ·sᵢ`.
pub fn history_force(slip_forces_n: &[f64], deflections: &[f64]) -> f64 {
    slip_forces_n
        .iter()
        .zip(deflections)
        .map(|(f, s)| f * s)
        .sum()
}

/// The elements' normalised deflections along a position record, from relaxed at its first
/// sample: one column per element, the regressors of the slip forces.
pub fn history_columns(ranges_m: &[f64], q: &[f64]) -> Vec<Vec<f64>> {
    let mut columns = vec![Vec::with_capacity(q.len()); ranges_m.len()];
    let mut deflections = vec![0.0; ranges_m.len()];
    let mut last = q.first().copied().unwrap_or(0.0);
    for &x in q {
        advance_history(ranges_m, &mut deflections, x - last);
        last = x;
        for (column, s) in columns.iter_mut().zip(&deflections) {
            column.push(*s);
        }
    }
    columns
}

/// Why a table cannot be simulated: knots not strictly increasing, values not one per knot,
/// numbers not finite, a velocity knot at standstill.
pub fn check(variable: Variable, knots: &[f64], values: &[f64]) -> Result<(), String> {
    if knots.len() < 2 || knots.len() != values.len() {
        return Err(format!(
            "{} knots and {} values: need one value per knot, at least two",
            knots.len(),
            values.len()
        ));
    }
    if knots.iter().chain(values).any(|v| !v.is_finite()) {
        return Err("every knot and value must be finite".into());
    }
    if knots.windows(2).any(|w| w[0] >= w[1]) {
        return Err("knots must be strictly increasing".into());
    }
    if variable == Variable::Velocity && knots.contains(&0.0) {
        return Err("a velocity table has no knot at standstill (its sides are apart)".into());
    }
    if variable.has_memory() {
        if knots[0] <= 0.0 {
            return Err("the position's history has elastic ranges (knots) above zero".into());
        }
        if knots.len() > MAX_HISTORY_ELEMENTS {
            return Err(format!(
                "{} elasto-slide elements: at most {MAX_HISTORY_ELEMENTS}",
                knots.len()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `numpy.interp` of the same table (which holds the end values beyond the knots).
    #[test]
    fn a_table_interpolates_as_numpy_interp() {
        let knots = [0.0, 0.1, 0.25, 0.4];
        let values = [1.0, -2.0, 0.5, 3.0];
        for (x, want) in [
            (-1.0, 1.0),
            (0.05, -0.5),
            (0.1, -2.0),
            (0.2, -0.33333333333333337),
            (0.3, 1.3333333333333335),
            (0.4, 3.0),
            (9.0, 3.0),
        ] {
            let got = value(Variable::Position, &knots, &values, x);
            assert!((got - want).abs() < 1e-12, "{x}: {got}");
        }
    }

    /// A velocity table keeps its sides apart: a step at standstill, as Coulomb friction has.
    #[test]
    fn a_velocity_table_steps_at_standstill() {
        let knots = [-0.2, -0.01, 0.01, 0.2];
        let values = [-5.0, -1.0, 1.0, 4.0];
        let v = |x| value(Variable::Velocity, &knots, &values, x);
        assert_eq!(v(1e-9), 1.0);
        assert_eq!(v(-1e-9), -1.0);
        assert_eq!(v(0.0), 0.0);
        assert!((v(0.105) - 2.5).abs() < 1e-12);
        assert!((v(-0.105) + 3.0).abs() < 1e-12);
        let x = Point {
            qd: -0.3,
            q: 0.1,
            ..Point::default()
        };
        assert_eq!(
            force(
                Variable::Position,
                Multiplier::Direction,
                &[0.0, 0.2],
                &[2.0, 4.0],
                x
            ),
            -3.0
        );
        assert!(check(Variable::Velocity, &[-0.1, 0.0, 0.1], &[1.0, 2.0, 3.0]).is_err());
        assert!(check(Variable::Time, &[0.0, 0.0], &[1.0, 2.0]).is_err());
        assert!(check(Variable::Time, &[0.0, 1.0], &[1.0]).is_err());
        assert!(check(Variable::Time, &[0.0, 1.0], &[1.0, 2.0]).is_ok());
    }

    /// One elasto-slide element of range r and slip force f, driven 0 → A → −A → A with
    /// A > r: the loop of an elastic–perfectly-plastic element, elastic with stiffness f/r for
    /// 2r after each reversal, ±f while slipping, its area (the work it takes per cycle)
    /// 4·f·(A − r).
    #[test]
    fn an_elasto_slide_element_draws_the_elastoplastic_loop() {
        let (r, f, a) = (0.002, 30.0, 0.005);
        let n = 4000;
        // Up to A, down to −A, up to A: a triangle wave in equal steps.
        let q: Vec<f64> = (0..=n)
            .map(|i| {
                let u = i as f64 / n as f64 * 5.0;
                if u <= 1.0 {
                    a * u
                } else if u <= 3.0 {
                    a * (2.0 - u)
                } else {
                    a * (u - 4.0)
                }
            })
            .collect();
        let s = &history_columns(&[r], &q)[0];
        let force: Vec<f64> = s.iter().map(|s| f * s).collect();
        // Elastic at first, slipping beyond r.
        assert!((force[n / 20] - f * 0.25 * a / r).abs() < 1e-9);
        assert_eq!(force[n / 5], f);
        // Back by less than 2r from the top: elastic, the slope k = f/r.
        let back = (n / 5) + n / 100;
        let dq = q[n / 5] - q[back];
        assert!((force[back] - (f - f / r * dq)).abs() < 1e-9);
        // The loop's area between the first reversal and the return to A.
        let area: f64 = (n / 5..n)
            .map(|i| 0.5 * (force[i] + force[i + 1]) * (q[i + 1] - q[i]))
            .sum();
        assert!((area - 4.0 * f * (a - r)).abs() < 1e-6 * f * a, "{area}");
        assert_eq!(history_force(&[f], &[s[n / 5]]), f);
        assert_eq!(
            force_of_history_is_not_pointwise(),
            0.0,
            "the pointwise force of a history table"
        );
        assert!(check(Variable::PositionHistory, &[0.0, 0.1], &[1.0, 2.0]).is_err());
        assert!(check(Variable::PositionHistory, &[0.01, 0.1], &[1.0, 2.0]).is_ok());
    }

    fn force_of_history_is_not_pointwise() -> f64 {
        let x = Point {
            q: 0.3,
            ..Point::default()
        };
        force(
            Variable::PositionHistory,
            Multiplier::One,
            &[0.1, 0.2],
            &[1.0, 1.0],
            x,
        )
    }
}
