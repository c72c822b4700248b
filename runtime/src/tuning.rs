//! One owner's side of parameter changes (the controller's, the reference generator's): the
//! `[[schedule]]`'s changes at their ticks and `hil set` requests at the tick they name or the
//! next one, applied at a tick boundary before the owner makes that tick. One place for every
//! kind of run, so that `hil run`, `hil up` and a replay agree on every change.

use hil_contract::parameters::{
    NEXT_TICK, ParameterChange, ParameterOwner, ParameterRequest, Text,
};
use hil_contract::tunable::ParameterError;
use hil_plan::schedule::{LoopParameters, Schedule};

/// What became of a request.
#[derive(Debug, Clone, PartialEq)]
pub enum Asked {
    /// Kept for its tick.
    Pending,
    /// Bad, or for a tick past: the answer, nothing changed.
    Refused(Box<ParameterChange>),
    /// Another owner's: it answers.
    NotOurs,
}

/// One owner's side of parameter changes: the schedule's at their ticks, requests at the tick
/// they name or the next one. One place for every kind of run, so that they agree.
pub struct Tuning {
    owner: ParameterOwner,
    parameters: LoopParameters,
    /// The owner's part of the loop's schedule.
    schedule: Schedule,
    cursor: usize,
    /// Requests for a later tick, in arrival order.
    pending: Vec<ParameterRequest>,
}

/// Makes a change: parameter `index` of the owner's table to `value`; the value it replaces.
pub type SetParameter<'a> = dyn FnMut(usize, f64) -> Result<f64, ParameterError> + 'a;

impl Tuning {
    pub fn new(owner: ParameterOwner, parameters: &LoopParameters, schedule: &Schedule) -> Tuning {
        let own = schedule.0.iter().filter(|c| c.owner == owner).cloned();
        Tuning {
            owner,
            parameters: parameters.clone(),
            schedule: Schedule(own.collect()),
            cursor: 0,
            pending: Vec::new(),
        }
    }

    /// A request that arrived before tick `next_tick` was made (the controller's update, the
    /// reference generator's sample): refused at once when it is bad or names a tick already
    /// past, else kept for its tick.
    pub fn request(&mut self, request: ParameterRequest, next_tick: u64) -> Asked {
        if !self.owner.answers(request.name.as_str()) {
            return Asked::NotOurs;
        }
        let refuse = |reason: String| {
            let mut change = answer(&request, next_tick);
            change.refusal = Text::new(&reason);
            Asked::Refused(Box::new(change))
        };
        let found = match self.parameters.find(request.name.as_str()) {
            Ok(found) => found,
            Err(reason) => return refuse(reason),
        };
        let unit = request.unit.as_str();
        if let Err(e) = found
            .spec
            .check(request.value, (!unit.is_empty()).then_some(unit))
        {
            return refuse(e.to_string());
        }
        if request.at_tick != NEXT_TICK && request.at_tick < next_tick {
            return refuse(match self.owner {
                ParameterOwner::Controller => format!(
                    "tick {} has passed (the controller is at tick {next_tick})",
                    request.at_tick
                ),
                ParameterOwner::ReferenceGenerator => format!(
                    "tick {} is published already (the reference generator, ahead of the loop \
                     by its lookahead, is at tick {next_tick})",
                    request.at_tick
                ),
            });
        }
        self.pending.push(request);
        Asked::Pending
    }

    /// Applies what is due at `tick`, before it is made: the schedule's changes, then the
    /// requests in arrival order. Returns every change made or refused, for the record.
    pub fn apply(&mut self, tick: u64, set: &mut SetParameter<'_>) -> Vec<ParameterChange> {
        let mut changes = Vec::new();
        for c in self.schedule.due(&mut self.cursor, tick) {
            let unit = self
                .parameters
                .find(&c.parameter)
                .map_or("", |found| found.spec.unit);
            let mut change = ParameterChange {
                tick,
                new: c.value,
                name: Text::new(&c.parameter),
                unit: Text::new(unit),
                ..ParameterChange::default()
            };
            make(set, c.index, &mut change);
            changes.push(change);
        }
        let (due, later): (Vec<_>, Vec<_>) = self
            .pending
            .drain(..)
            .partition(|r| r.at_tick == NEXT_TICK || r.at_tick <= tick);
        self.pending = later;
        for request in due {
            let mut change = answer(&request, tick);
            if let Ok(found) = self.parameters.find(request.name.as_str()) {
                change.unit = Text::new(found.spec.unit);
                make(set, found.index, &mut change);
            }
            changes.push(change);
        }
        changes
    }
}

fn answer(request: &ParameterRequest, tick: u64) -> ParameterChange {
    ParameterChange {
        request: request.id,
        tick,
        new: request.value,
        name: request.name,
        unit: request.unit,
        ..ParameterChange::default()
    }
}

fn make(set: &mut SetParameter<'_>, index: usize, change: &mut ParameterChange) {
    match set(index, change.new) {
        Ok(old) => {
            change.old = old;
            change.applied = 1;
        }
        Err(e) => change.refusal = Text::new(&e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_controllers::ControllerConfig;
    use hil_scenarios::ScenarioConfig;

    fn tables(text: &str) -> Vec<toml::Table> {
        #[derive(serde::Deserialize)]
        struct F {
            schedule: Vec<toml::Table>,
        }
        toml::from_str::<F>(text).unwrap().schedule
    }

    fn cascade() -> LoopParameters {
        LoopParameters::new(
            &ControllerConfig::Cascade(Default::default()),
            &ScenarioConfig::EmpsTrain,
        )
    }

    fn request(id: u64, name: &str, value: f64, at_tick: u64) -> ParameterRequest {
        ParameterRequest::new(id, name, value, "", at_tick)
    }

    #[test]
    fn tuning_applies_the_schedule_then_requests_at_their_ticks_and_refuses_bad_ones() {
        let config = ControllerConfig::Cascade(Default::default());
        let layout = hil_contract::Layout::new(["position_m"]);
        let mut controller = config
            .build(
                &hil_rig::RigConfig::Emps(Default::default()),
                &layout,
                &layout,
                1e-3,
            )
            .unwrap();
        let mut set = |i, v| controller.set_parameter(i, v);
        let text = "[[schedule]]\ntick = 3\n\"ctrl.kp_1_s\" = 150.0\n\"ref.offset_m\" = 0.1\n";
        let schedule = Schedule::of_tables(&tables(text), &cascade()).unwrap();
        let mut tuning = Tuning::new(ParameterOwner::Controller, &cascade(), &schedule);
        assert_eq!(
            tuning.request(request(1, "ctrl.kp_1_s", 170.0, 5), 0),
            Asked::Pending
        );
        assert_eq!(
            tuning.request(request(2, "ctrl.kv_v_s_m", 250.0, NEXT_TICK), 0),
            Asked::Pending
        );
        assert_eq!(
            tuning.request(request(9, "ref.scale", 1.5, NEXT_TICK), 0),
            Asked::NotOurs,
            "the reference generator's"
        );
        let Asked::Refused(refused) = tuning.request(request(3, "ctrl.kp_1_s", -1.0, NEXT_TICK), 0)
        else {
            panic!("a gain out of range is refused");
        };
        assert!(!refused.applied());
        assert!(
            refused.refusal.as_str().contains("outside 0 < kp_1_s"),
            "{refused:?}"
        );
        let mut late = request(4, "ctrl.kp_1_s", 1.0, 0);
        late.unit = Text::new("1/s");
        let Asked::Refused(refused) = tuning.request(late, 2) else {
            panic!("a tick past is refused");
        };
        assert!(
            refused.refusal.as_str().contains("tick 0 has passed"),
            "{refused:?}"
        );
        let Asked::Refused(unowned) = tuning.request(request(5, "kp_1_s", 1.0, NEXT_TICK), 2)
        else {
            panic!("the controller answers for a name without an owner");
        };
        assert!(unowned.refusal.as_str().contains("parameters are named"));

        let applied = tuning.apply(0, &mut set);
        assert_eq!(applied.len(), 1);
        assert_eq!(
            (applied[0].request, applied[0].old, applied[0].new),
            (2, 243.45, 250.0)
        );
        assert!(tuning.apply(1, &mut set).is_empty());
        let at3 = tuning.apply(3, &mut set);
        assert_eq!(
            at3.len(),
            1,
            "the schedule's ref. change is not the controller's"
        );
        assert_eq!((at3[0].request, at3[0].old, at3[0].new), (0, 160.18, 150.0));
        assert_eq!(at3[0].unit.as_str(), "1/s");
        let at5 = tuning.apply(5, &mut set);
        assert_eq!((at5[0].request, at5[0].tick, at5[0].old), (1, 5, 150.0));
        assert!(at5[0].applied());
    }

    #[test]
    fn the_reference_generator_makes_its_changes_at_ticks_it_has_not_published() {
        use hil_scenarios::shaping::Shaping;
        let text = "[[schedule]]\ntick = 3\n\"ctrl.kp_1_s\" = 150.0\n\"ref.offset_m\" = 0.1\n";
        let schedule = Schedule::of_tables(&tables(text), &cascade()).unwrap();
        let mut tuning = Tuning::new(ParameterOwner::ReferenceGenerator, &cascade(), &schedule);
        let mut shaping = Shaping::IDENTITY;
        let tracked = cascade().tracked();
        let mut set = |i, v| tracked.set(&mut shaping, i, v);
        assert_eq!(
            tuning.request(request(1, "ctrl.kp_1_s", 170.0, NEXT_TICK), 0),
            Asked::NotOurs
        );
        assert_eq!(
            tuning.request(request(2, "kp_1_s", 170.0, NEXT_TICK), 0),
            Asked::NotOurs,
            "the controller refuses a name without an owner"
        );
        let Asked::Refused(published) = tuning.request(request(3, "ref.scale", 0.5, 1000), 1024)
        else {
            panic!("a tick published already is refused");
        };
        assert!(
            published
                .refusal
                .as_str()
                .contains("tick 1000 is published already"),
            "{published:?}"
        );
        let Asked::Refused(wrong) = tuning.request(request(4, "ref.offset_n", 5.0, NEXT_TICK), 0)
        else {
            panic!("a force offset on a position reference is refused");
        };
        assert!(
            wrong
                .refusal
                .as_str()
                .contains("has no parameter `offset_n`")
        );
        assert_eq!(
            tuning.request(request(5, "ref.scale", 0.5, NEXT_TICK), 0),
            Asked::Pending
        );
        let at0 = tuning.apply(0, &mut set);
        assert_eq!(
            (at0[0].name.as_str(), at0[0].old, at0[0].new),
            ("ref.scale", 1.0, 0.5)
        );
        let at3 = tuning.apply(3, &mut set);
        assert_eq!(at3.len(), 1);
        assert_eq!(
            (
                at3[0].name.as_str(),
                at3[0].unit.as_str(),
                at3[0].old,
                at3[0].new
            ),
            ("ref.offset_m", "m", 0.0, 0.1)
        );
        assert_eq!(
            shaping,
            Shaping {
                scale: 0.5,
                offset: 0.1,
                disturbance_scale: 1.0
            }
        );
    }
}
