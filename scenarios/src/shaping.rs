//! The reference generator's parameters (`ref.<name>` in `hil set` and `[[schedule]]`): a
//! shaping of whatever its scenario makes, the same for every kind, so that an operator can
//! move or scale the reference of a running loop without a scenario of their own.
//!
//! The tracked quantity `q` and its two derivatives become `scale·q + offset`, `scale·q̇`,
//! `scale·q̈`, and every disturbance `disturbance_scale·d`. An offset steps the tracked quantity
//! and leaves its derivatives (the feed-forward) alone, as a set-point step does.

use hil_contract::tunable::{self, ParameterError, ParameterSpec, Tunable, within};

use crate::REFERENCE_SIGNALS;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaping {
    pub scale: f64,
    /// In the tracked quantity's unit (m, or N for the load simulator's force).
    pub offset: f64,
    pub disturbance_scale: f64,
}

impl Shaping {
    /// The scenario as it is.
    pub const IDENTITY: Shaping = Shaping {
        scale: 1.0,
        offset: 0.0,
        disturbance_scale: 1.0,
    };

    /// Shapes one tick's reference: the tracked quantity and its derivatives first, then the
    /// disturbances. The identity leaves every bit as it was (`-0.0 + 0.0` would not).
    pub fn apply(&self, reference: &mut [f64]) {
        if *self == Shaping::IDENTITY {
            return;
        }
        let profile = REFERENCE_SIGNALS.len().min(reference.len());
        let (tracked, disturbances) = reference.split_at_mut(profile);
        for (i, value) in tracked.iter_mut().enumerate() {
            *value *= self.scale;
            if i == 0 {
                *value += self.offset;
            }
        }
        for d in disturbances {
            *d *= self.disturbance_scale;
        }
    }
}

/// Which quantity a scenario tracks: it names the offset and gives its unit and range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tracked {
    Position,
    Force,
}

/// A position scenario's shaping: the offset in metres, within the travel of a bench axis.
const POSITION: [Tunable<Shaping>; 3] = [
    within("scale", "", 0.0, 2.0, |s| &mut s.scale),
    within("offset_m", "m", -1.0, 1.0, |s| &mut s.offset),
    within("disturbance_scale", "", 0.0, 10.0, |s| {
        &mut s.disturbance_scale
    }),
];

/// The load simulator's: the offset in newtons, within the force range of its rig.
const FORCE: [Tunable<Shaping>; 3] = [
    within("scale", "", 0.0, 2.0, |s| &mut s.scale),
    within("offset_n", "N", -5000.0, 5000.0, |s| &mut s.offset),
    within("disturbance_scale", "", 0.0, 10.0, |s| {
        &mut s.disturbance_scale
    }),
];

impl Tracked {
    fn table(self) -> &'static [Tunable<Shaping>; 3] {
        match self {
            Tracked::Position => &POSITION,
            Tracked::Force => &FORCE,
        }
    }

    /// The reference generator's parameters, in table order.
    pub fn parameters(self) -> Vec<ParameterSpec> {
        tunable::specs(self.table())
    }

    /// The index of the parameter `name`, or why there is none.
    pub fn parameter(self, name: &str) -> Result<(usize, ParameterSpec), ParameterError> {
        let all = self.parameters();
        all.iter()
            .position(|p| p.name == name)
            .map(|i| (i, all[i]))
            .ok_or_else(|| ParameterError::Unknown {
                owner: "the reference generator".into(),
                name: name.to_string(),
                known: all.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            })
    }

    /// Sets parameter `index` of `shaping`; returns the value it replaces.
    pub fn set(
        self,
        shaping: &mut Shaping,
        index: usize,
        value: f64,
    ) -> Result<f64, ParameterError> {
        let (next, old) = tunable::changed(self.table(), shaping, index, value)?;
        *shaping = next;
        Ok(old)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_identity_keeps_every_bit_and_a_shaping_moves_only_what_it_names() {
        let recorded = [-0.0, 0.25, -3.0, 150.0];
        let mut same = recorded;
        Shaping::IDENTITY.apply(&mut same);
        assert_eq!(same.map(f64::to_bits), recorded.map(f64::to_bits));

        let mut shaped = [0.1, 0.25, -3.0, 150.0];
        Shaping {
            scale: 0.5,
            offset: 0.02,
            disturbance_scale: 2.0,
        }
        .apply(&mut shaped);
        assert_eq!(shaped, [0.5 * 0.1 + 0.02, 0.125, -1.5, 300.0]);
        // A reference of the tracked quantity alone has no disturbances to scale.
        let mut short = [1.0];
        Shaping {
            offset: -1.0,
            ..Shaping::IDENTITY
        }
        .apply(&mut short);
        assert_eq!(short, [0.0]);
    }

    #[test]
    fn the_offset_is_named_by_the_tracked_quantity_and_checked_against_its_range() {
        assert_eq!(Tracked::Position.parameter("offset_m").unwrap().0, 1);
        let (index, spec) = Tracked::Force.parameter("offset_n").unwrap();
        assert_eq!((index, spec.unit), (1, "N"));
        let err = Tracked::Force.parameter("offset_m").unwrap_err();
        assert_eq!(
            err.to_string(),
            "the reference generator has no parameter `offset_m` (it has: scale, offset_n, \
             disturbance_scale)"
        );
        let mut shaping = Shaping::IDENTITY;
        assert_eq!(Tracked::Position.set(&mut shaping, 1, 0.05), Ok(0.0));
        assert_eq!(Tracked::Position.set(&mut shaping, 0, 1.5), Ok(1.0));
        assert_eq!(shaping.offset, 0.05);
        let refused = Tracked::Position.set(&mut shaping, 0, 2.5).unwrap_err();
        assert_eq!(refused.to_string(), "scale = 2.5: outside 0 ≤ scale ≤ 2");
        assert_eq!(shaping.scale, 1.5, "a refused change changes nothing");
    }
}
