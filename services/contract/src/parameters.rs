//! Parameter changes of a running loop, beside the per-tick streams: `hil set` asks on
//! `hil/<loop>/parameter_requests`, the parameter's owner (the controller, or the reference
//! generator) answers on `hil/<loop>/parameters` with every change it made (asked for or
//! scheduled) or refused, naming the tick it took effect. The logger records the changes; any
//! `hil set` sees its answer.
//!
//! These samples are events, not ticks: a stream of them is sparse and carries names, so they are
//! their own types rather than [`crate::Frame`]s.

use iceoryx2::prelude::ZeroCopySend;

/// `at_tick` of a request that takes effect at the next tick boundary.
pub const NEXT_TICK: u64 = u64::MAX;

/// Fixed-size UTF-8 text, NUL padded, for names and reasons in shared memory.
#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(C)]
pub struct Text<const N: usize>([u8; N]);

// SAFETY: plain bytes: no pointers, no heap, the same layout in every process.
unsafe impl<const N: usize> ZeroCopySend for Text<N> {}

impl<const N: usize> Text<N> {
    /// `s`, cut at a character boundary if it does not fit.
    pub fn new(s: &str) -> Self {
        let mut bytes = [0u8; N];
        let mut end = s.len().min(N);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Text(bytes)
    }

    pub fn as_str(&self) -> &str {
        let end = self.0.iter().position(|b| *b == 0).unwrap_or(N);
        std::str::from_utf8(&self.0[..end]).unwrap_or("")
    }
}

impl<const N: usize> Default for Text<N> {
    fn default() -> Self {
        Text([0; N])
    }
}

impl<const N: usize> std::fmt::Debug for Text<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// Who makes a parameter's changes, as the prefix of its name says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ParameterOwner {
    /// `ref.<name>`: the reference generator's shaping of its scenario, changed at the first
    /// tick it has not published yet. First in order: a tick's reference is made before the
    /// controller's update of that tick reads it.
    ReferenceGenerator,
    /// `ctrl.<name>`: the controller, changed before the update of the tick named.
    Controller,
}

impl ParameterOwner {
    pub const ALL: [ParameterOwner; 2] = [
        ParameterOwner::ReferenceGenerator,
        ParameterOwner::Controller,
    ];

    /// What its parameters' names start with.
    pub fn prefix(self) -> &'static str {
        match self {
            ParameterOwner::ReferenceGenerator => "ref.",
            ParameterOwner::Controller => "ctrl.",
        }
    }

    pub fn noun(self) -> &'static str {
        match self {
            ParameterOwner::ReferenceGenerator => "reference generator",
            ParameterOwner::Controller => "controller",
        }
    }

    /// The owner of `full_name` and the name in its table; `None`: no owner's prefix.
    pub fn of(full_name: &str) -> Option<(ParameterOwner, &str)> {
        ParameterOwner::ALL
            .into_iter()
            .find_map(|owner| Some((owner, full_name.strip_prefix(owner.prefix())?)))
    }

    /// Whether this owner answers a request for `full_name`: its own names, and the controller
    /// also those nobody owns (so that a misspelt prefix gets one refusal, not silence).
    pub fn answers(self, full_name: &str) -> bool {
        match ParameterOwner::of(full_name) {
            Some((owner, _)) => owner == self,
            None => self == ParameterOwner::Controller,
        }
    }

    /// Where a recording puts the changes of one tick: the reference generator's first.
    pub fn order_of(change: &ParameterChange) -> (u64, ParameterOwner) {
        let owner = ParameterOwner::of(change.name.as_str())
            .map_or(ParameterOwner::Controller, |(owner, _)| owner);
        (change.tick, owner)
    }
}

/// `hil set ctrl.kp_1_s=150`: set `name` to `value` at `at_tick` ([`NEXT_TICK`]: the next one).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hil.contract.v1.ParameterRequest")]
pub struct ParameterRequest {
    /// Chosen by the requester, answered in [`ParameterChange::request`]; never 0.
    pub id: u64,
    pub at_tick: u64,
    pub value: f64,
    /// `ctrl.<parameter>` or `ref.<parameter>`
    pub name: Text<48>,
    /// The unit the value is given in; empty: the parameter's own.
    pub unit: Text<16>,
}

impl ParameterRequest {
    /// Request `id` to set `name` (`ctrl.…`, `ref.…`) to `value`, given in `unit` (empty: the
    /// parameter's own), at `at_tick` ([`NEXT_TICK`]: the next tick boundary).
    pub fn new(id: u64, name: &str, value: f64, unit: &str, at_tick: u64) -> ParameterRequest {
        ParameterRequest {
            id,
            at_tick,
            value,
            name: Text::new(name),
            unit: Text::new(unit),
        }
    }
}

/// Where a change came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeSource {
    /// The loop's `[[schedule]]`.
    Schedule,
    /// A request while the loop ran (`hil set`), with its id.
    Request(u64),
}

impl ChangeSource {
    /// The name a recording gives it.
    pub fn name(self) -> &'static str {
        match self {
            ChangeSource::Schedule => "schedule",
            ChangeSource::Request(_) => "hil set",
        }
    }
}

/// A change its owner made at `tick` (from the update, or the reference, of that tick on), or
/// refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hil.contract.v1.ParameterChange")]
pub struct ParameterChange {
    /// The request answered; 0: a change of the schedule.
    pub request: u64,
    pub tick: u64,
    pub old: f64,
    pub new: f64,
    /// 1: made; 0: refused for `refusal`, nothing changed.
    pub applied: u32,
    pub name: Text<48>,
    pub unit: Text<16>,
    pub refusal: Text<160>,
}

impl ParameterChange {
    pub fn source(&self) -> ChangeSource {
        match self.request {
            0 => ChangeSource::Schedule,
            id => ChangeSource::Request(id),
        }
    }

    pub fn applied(&self) -> bool {
        self.applied == 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_keeps_what_fits_and_cuts_at_a_character_boundary() {
        assert_eq!(Text::<16>::new("ctrl.kp_1_s").as_str(), "ctrl.kp_1_s");
        assert_eq!(Text::<4>::new("V·s/m").as_str(), "V·s");
        assert_eq!(Text::<3>::new("V·s/m").as_str(), "V·");
        assert_eq!(Text::<2>::new("V·s/m").as_str(), "V");
        assert_eq!(Text::<8>::default().as_str(), "");
    }

    #[test]
    fn a_name_belongs_to_the_owner_its_prefix_names_and_an_unowned_one_to_the_controller() {
        use ParameterOwner::*;
        assert_eq!(
            ParameterOwner::of("ctrl.kp_1_s"),
            Some((Controller, "kp_1_s"))
        );
        assert_eq!(
            ParameterOwner::of("ref.offset_m"),
            Some((ReferenceGenerator, "offset_m"))
        );
        assert_eq!(ParameterOwner::of("kp_1_s"), None);
        assert!(Controller.answers("ctrl.kp_1_s") && !Controller.answers("ref.scale"));
        assert!(ReferenceGenerator.answers("ref.scale"));
        assert!(Controller.answers("gain") && !ReferenceGenerator.answers("gain"));
        let at = |tick, name| ParameterChange {
            tick,
            name: Text::new(name),
            ..ParameterChange::default()
        };
        let mut changes = [
            at(5, "ctrl.kp_1_s"),
            at(5, "ref.scale"),
            at(3, "ctrl.kv_v_s_m"),
        ];
        changes.sort_by_key(ParameterOwner::order_of);
        let names: Vec<_> = changes.iter().map(|c| (c.tick, c.name.as_str())).collect();
        assert_eq!(
            names,
            [(3, "ctrl.kv_v_s_m"), (5, "ref.scale"), (5, "ctrl.kp_1_s")]
        );
    }
}
