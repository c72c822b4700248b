//! Parameters a running loop can change: each is a field of a controller's configuration (or
//! of the reference generator's shaping) with a declared unit and range. A change takes effect
//! at a tick boundary and keeps the controller's state (integrators, observers, adaptation);
//! what the field feeds (a discretised filter, an LQG design) is derived again from the
//! changed configuration.

/// A parameter's name, unit and accepted values `min (<|≤) value ≤ max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParameterSpec {
    /// The configuration key, as in the loop's `[controller]` table.
    pub name: &'static str,
    pub unit: &'static str,
    pub min: f64,
    /// Whether `min` itself is refused (a gain that must stay positive).
    pub min_exclusive: bool,
    pub max: f64,
}

/// Why a change was refused; nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParameterError {
    /// `owner`: "controller `cascade`", "the reference generator".
    #[error("{owner} has no parameter `{name}` (it has: {known})")]
    Unknown {
        owner: String,
        name: String,
        known: String,
    },
    #[error("{name} is in {declared}, not {given}")]
    Unit {
        name: &'static str,
        declared: &'static str,
        given: String,
    },
    #[error("{name} = {value}: outside {range}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        range: String,
    },
    #[error("{name} = {value}: {reason}")]
    Refused {
        name: &'static str,
        value: f64,
        reason: String,
    },
}

impl ParameterSpec {
    /// `0 < kp_1_s ≤ 1000 1/s`
    pub fn range(&self) -> String {
        let below = if self.min_exclusive { "<" } else { "≤" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{} {below} {} ≤ {}{unit}", self.min, self.name, self.max)
    }

    /// Checks a value, and its unit when one is given (it must be the declared one).
    pub fn check(&self, value: f64, unit: Option<&str>) -> Result<(), ParameterError> {
        if let Some(given) = unit
            && given != self.unit
        {
            return Err(ParameterError::Unit {
                name: self.name,
                declared: if self.unit.is_empty() {
                    "no unit"
                } else {
                    self.unit
                },
                given: given.to_string(),
            });
        }
        let above_min = if self.min_exclusive {
            value > self.min
        } else {
            value >= self.min
        };
        if !(value.is_finite() && above_min && value <= self.max) {
            return Err(ParameterError::OutOfRange {
                name: self.name,
                value,
                range: self.range(),
            });
        }
        Ok(())
    }
}

/// A parameter of configuration type `C`: its spec and the field it is.
pub struct Tunable<C> {
    pub spec: ParameterSpec,
    pub field: fn(&mut C) -> &mut f64,
}

/// A positive parameter up to `max`.
pub const fn positive<C>(
    name: &'static str,
    unit: &'static str,
    max: f64,
    field: fn(&mut C) -> &mut f64,
) -> Tunable<C> {
    Tunable {
        spec: ParameterSpec {
            name,
            unit,
            min: 0.0,
            min_exclusive: true,
            max,
        },
        field,
    }
}

/// A parameter in `[min, max]`.
pub const fn within<C>(
    name: &'static str,
    unit: &'static str,
    min: f64,
    max: f64,
    field: fn(&mut C) -> &mut f64,
) -> Tunable<C> {
    Tunable {
        spec: ParameterSpec {
            name,
            unit,
            min,
            min_exclusive: false,
            max,
        },
        field,
    }
}

/// The changed configuration, or why not: `rebuild` derives what the configuration feeds and
/// may refuse it too.
pub fn changed<C: Clone>(
    table: &[Tunable<C>],
    config: &C,
    index: usize,
    value: f64,
) -> Result<(C, f64), ParameterError> {
    let tunable = &table[index];
    tunable.spec.check(value, None)?;
    let mut next = config.clone();
    let slot = (tunable.field)(&mut next);
    let old = *slot;
    *slot = value;
    Ok((next, old))
}

/// The current value of parameter `index`.
pub fn value_of<C: Clone>(table: &[Tunable<C>], config: &C, index: usize) -> f64 {
    let mut copy = config.clone();
    *(table[index].field)(&mut copy)
}

pub fn specs<C>(table: &[Tunable<C>]) -> Vec<ParameterSpec> {
    table.iter().map(|t| t.spec).collect()
}

/// A name read from a loop file, made as lasting as the built-in tables' names: a parameter a
/// program of the user's declares. Each distinct name is kept once for the process's life.
pub fn lasting(name: &str) -> &'static str {
    use std::collections::BTreeSet;
    use std::sync::{Mutex, OnceLock};
    static NAMES: OnceLock<Mutex<BTreeSet<&'static str>>> = OnceLock::new();
    let mut names = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(kept) = names.get(name) {
        return kept;
    }
    let kept: &'static str = Box::leak(name.to_string().into_boxed_str());
    names.insert(kept);
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Debug, PartialEq)]
    struct Gains {
        kp: f64,
        leak: f64,
    }

    const TABLE: [Tunable<Gains>; 2] = [
        positive("kp", "1/s", 1000.0, |g| &mut g.kp),
        within("leak", "", 0.0, 1.0, |g| &mut g.leak),
    ];

    #[test]
    fn ranges_read_as_inequalities_with_the_unit() {
        assert_eq!(TABLE[0].spec.range(), "0 < kp ≤ 1000 1/s");
        assert_eq!(TABLE[1].spec.range(), "0 ≤ leak ≤ 1");
    }

    #[test]
    fn a_value_at_or_beyond_a_bound_or_not_finite_is_refused() {
        let kp = TABLE[0].spec;
        assert!(kp.check(1000.0, None).is_ok());
        assert!(kp.check(1e-9, Some("1/s")).is_ok());
        for bad in [0.0, -1.0, 1000.000001, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(kp.check(bad, None), Err(ParameterError::OutOfRange { .. })),
                "{bad}"
            );
        }
        assert!(TABLE[1].spec.check(0.0, None).is_ok());
    }

    #[test]
    fn a_unit_other_than_the_declared_one_is_refused_by_name() {
        let err = TABLE[0].spec.check(150.0, Some("rad/s")).unwrap_err();
        assert_eq!(err.to_string(), "kp is in 1/s, not rad/s");
        let err = TABLE[1].spec.check(0.5, Some("s")).unwrap_err();
        assert_eq!(err.to_string(), "leak is in no unit, not s");
    }

    #[test]
    fn a_change_gives_the_new_configuration_and_the_old_value_and_leaves_the_rest() {
        let g = Gains {
            kp: 100.0,
            leak: 0.5,
        };
        let (next, old) = changed(&TABLE, &g, 0, 150.0).unwrap();
        assert_eq!(old, 100.0);
        assert_eq!(
            next,
            Gains {
                kp: 150.0,
                leak: 0.5
            }
        );
        assert_eq!(value_of(&TABLE, &next, 0), 150.0);
        assert!(changed(&TABLE, &g, 1, 2.0).is_err());
    }
}
