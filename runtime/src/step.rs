//! The step of each owner of a tick, written once: what the controller does with sensor k and
//! reference k, and what the reference generator does to make reference k. `hil run` calls
//! them in one process, `hil-ctrl` and `hil-refgen` around their ports; bit identity between a
//! lockstep `hil up` and `hil run` rests on both calling these and nothing else.
//!
//! Each step applies the tick's parameter changes first (the schedule's, then requests in
//! arrival order, through [`Tuning`]), then makes the tick, and returns the changes so that the
//! caller publishes or records them before the tick's sample. A scheduled change the owner
//! refuses is reported on stderr, naming the program and the tick; a refused request is
//! answered to whoever asked.

use hil_contract::parameters::{ParameterChange, ParameterOwner, ParameterRequest};
use hil_contract::{MAX_SIGNALS, Role};
use hil_controllers::Controller;
use hil_plan::Plan;
use hil_scenarios::Scenario;
use hil_scenarios::shaping::{Shaping, Tracked};

use crate::tuning::{Asked, Tuning};

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StepError(pub String);

/// The controller's side of tick k: its parameter changes, then command k.
pub struct ControllerStep {
    controller: Box<dyn Controller>,
    tuning: Tuning,
    command_len: usize,
    program: &'static str,
}

impl ControllerStep {
    /// The plan's controller, designed for the plan's rig and rate; `program` names who reports
    /// a refused scheduled change.
    pub fn new(plan: &Plan, program: &'static str) -> Result<ControllerStep, StepError> {
        let controller = plan
            .config
            .controller
            .build(
                &plan.config.rig,
                &plan.layouts.sensor,
                &plan.layouts.reference,
                plan.settings().dt_s(),
            )
            .map_err(|e| StepError(e.to_string()))?;
        Ok(ControllerStep::with(plan, controller, program))
    }

    /// A controller built elsewhere, stepped as the plan's.
    pub fn with(
        plan: &Plan,
        controller: Box<dyn Controller>,
        program: &'static str,
    ) -> ControllerStep {
        ControllerStep {
            controller,
            tuning: Tuning::new(
                ParameterOwner::Controller,
                &plan.config.parameters(),
                &plan.config.schedule,
            ),
            command_len: plan.layouts.command.len(),
            program,
        }
    }

    /// Signals of every command.
    pub fn command_len(&self) -> usize {
        self.command_len
    }

    /// A `hil set` request that arrived before tick `next_tick`: the refusal to answer it
    /// with, if it is bad or names a tick already past; else it is kept for its tick.
    pub fn request(
        &mut self,
        request: ParameterRequest,
        next_tick: u64,
    ) -> Option<ParameterChange> {
        refusal(self.tuning.request(request, next_tick))
    }

    /// Tick k: the changes due at k, then command k from sensor k and reference k into
    /// `command` (its first [`Self::command_len`] values). Returns the changes made or
    /// refused, which the caller publishes before command k.
    pub fn step(
        &mut self,
        tick: u64,
        sensor: &[f64],
        reference: &[f64],
        command: &mut [f64; MAX_SIGNALS],
    ) -> Vec<ParameterChange> {
        let controller = &mut self.controller;
        let changes = self
            .tuning
            .apply(tick, &mut |i, v| controller.set_parameter(i, v));
        report_schedule_refusals(self.program, &changes);
        self.controller.update(tick, sensor, reference, command);
        changes
    }
}

/// The parameters a program of the user's declares (a controller's or a reference
/// generator's), as the node library keeps them for it: the loop's schedule and `hil set`
/// change them at tick boundaries through the same [`Tuning`] as a built-in process's, and the
/// program reads the values.
pub struct ProcessParameters {
    tuning: Tuning,
    specs: Vec<hil_contract::tunable::ParameterSpec>,
    values: Vec<f64>,
    program: &'static str,
}

impl ProcessParameters {
    /// The declared parameters of the program of the user's that owns `owner`'s parameters,
    /// at their starting values (none when no program of the user's stands there).
    pub fn new(plan: &Plan, owner: ParameterOwner, program: &'static str) -> ProcessParameters {
        let role = match owner {
            ParameterOwner::Controller => Role::Controller,
            ParameterOwner::ReferenceGenerator => Role::ReferenceGenerator,
        };
        let declared = plan
            .config
            .user_process(role)
            .map_or(&[][..], |p| &p.parameters[..]);
        ProcessParameters {
            tuning: Tuning::new(owner, &plan.config.parameters(), &plan.config.schedule),
            specs: declared.iter().map(|p| p.spec()).collect(),
            values: declared.iter().map(|p| p.value).collect(),
            program,
        }
    }

    /// A `hil set` request that arrived before tick `next_tick`: its refusal, if it is one.
    pub fn request(
        &mut self,
        request: ParameterRequest,
        next_tick: u64,
    ) -> Option<ParameterChange> {
        refusal(self.tuning.request(request, next_tick))
    }

    /// The changes due at tick k, made; returned to be published before command k.
    pub fn apply(&mut self, tick: u64) -> Vec<ParameterChange> {
        let (specs, values) = (&self.specs, &mut self.values);
        let changes = self.tuning.apply(tick, &mut |i, v| {
            specs[i].check(v, None)?;
            Ok(std::mem::replace(&mut values[i], v))
        });
        report_schedule_refusals(self.program, &changes);
        changes
    }

    /// The values, in the order the loop file declares them.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The index of parameter `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.specs.iter().position(|s| s.name == name)
    }
}

/// The reference generator's side of tick k: its parameter changes, then reference k, shaped.
pub struct ReferenceStep {
    scenario: Scenario,
    tuning: Tuning,
    tracked: Tracked,
    shaping: Shaping,
    len: usize,
    program: &'static str,
}

impl ReferenceStep {
    /// The plan's scenario at the plan's rate; `program` names who reports a refused
    /// scheduled change.
    pub fn new(plan: &Plan, program: &'static str) -> Result<ReferenceStep, StepError> {
        let settings = plan.settings();
        let scenario = Scenario::new(&plan.config.scenario, settings.rate_hz)
            .map_err(|e| StepError(e.to_string()))?;
        let parameters = plan.config.parameters();
        Ok(ReferenceStep {
            len: scenario.layout().len(),
            scenario,
            tuning: Tuning::new(
                ParameterOwner::ReferenceGenerator,
                &parameters,
                &plan.config.schedule,
            ),
            tracked: parameters.tracked(),
            shaping: Shaping::IDENTITY,
            program,
        })
    }

    /// Signals of every reference sample.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// A `hil set` request that arrived before tick `next_tick` was made: the refusal to
    /// answer it with, if any (see [`ControllerStep::request`]).
    pub fn request(
        &mut self,
        request: ParameterRequest,
        next_tick: u64,
    ) -> Option<ParameterChange> {
        refusal(self.tuning.request(request, next_tick))
    }

    /// Tick k: the changes due at k, then reference k into `values` (its first
    /// [`Self::len`] values), shaped by the generator's parameters. Returns the changes made
    /// or refused, which the caller publishes before reference k.
    pub fn step(&mut self, tick: u64, values: &mut [f64; MAX_SIGNALS]) -> Vec<ParameterChange> {
        let (tracked, shaping) = (self.tracked, &mut self.shaping);
        let changes = self
            .tuning
            .apply(tick, &mut |i, v| tracked.set(shaping, i, v));
        report_schedule_refusals(self.program, &changes);
        self.scenario.sample(tick, values);
        self.shaping.apply(&mut values[..self.len]);
        changes
    }
}

fn refusal(asked: Asked) -> Option<ParameterChange> {
    match asked {
        Asked::Refused(change) => Some(*change),
        Asked::Pending | Asked::NotOurs => None,
    }
}

/// A scheduled change has no one to answer: its refusal goes to stderr.
fn report_schedule_refusals(program: &str, changes: &[ParameterChange]) {
    for change in changes {
        if !change.applied() && change.request == 0 {
            eprintln!(
                "{program}: [[schedule]] tick {}: {}",
                change.tick,
                change.refusal.as_str()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_contract::parameters::NEXT_TICK;

    fn plan(toml: &str) -> Plan {
        Plan::of_file(&hil_plan::settings::parse_toml(toml, "test.toml").unwrap()).unwrap()
    }

    fn request(id: u64, name: &str, value: f64, at_tick: u64) -> ParameterRequest {
        ParameterRequest::new(id, name, value, "", at_tick)
    }

    /// The EMPS cascade's `nu = kv·(kp·e − v̂)`, with the sensor at rest (v̂ = 0): a change of
    /// kp at tick 1 shows in that tick's `nu_v`, computed as the cascade computes it.
    #[test]
    fn a_controller_step_applies_the_tick_s_changes_before_its_update() {
        let plan = plan("[loop]\nticks = 10\n[[schedule]]\ntick = 1\n\"ctrl.kp_1_s\" = 200.0\n");
        let gains = hil_controllers::cascade::CascadeGains::default();
        let nu = plan.layouts.command.position("nu_v").unwrap();
        let q_ref = plan.layouts.reference.position("position_m").unwrap();
        let mut step = ControllerStep::new(&plan, "test").unwrap();
        let sensor = [0.0; MAX_SIGNALS];
        let mut reference = [0.0; MAX_SIGNALS];
        reference[q_ref] = 0.01;
        let (ns, nr) = (plan.layouts.sensor.len(), plan.layouts.reference.len());
        let mut u = [0.0; MAX_SIGNALS];
        assert!(
            step.step(0, &sensor[..ns], &reference[..nr], &mut u)
                .is_empty()
        );
        assert_eq!(u[nu], gains.kv_v_s_m * (gains.kp_1_s * 0.01 - 0.0));
        let changes = step.step(1, &sensor[..ns], &reference[..nr], &mut u);
        assert_eq!(changes.len(), 1);
        assert!(changes[0].applied());
        assert_eq!(
            (changes[0].tick, changes[0].old, changes[0].new),
            (1, gains.kp_1_s, 200.0)
        );
        assert_eq!(u[nu], gains.kv_v_s_m * (200.0 * 0.01 - 0.0));
    }

    #[test]
    fn a_bad_request_is_refused_at_once_and_a_good_one_waits_for_its_tick() {
        let plan = plan("[loop]\nticks = 10\n");
        let mut step = ControllerStep::new(&plan, "test").unwrap();
        let refused = step.request(request(1, "ctrl.kp_1_s", -5.0, NEXT_TICK), 3);
        assert!(refused.is_some_and(|c| !c.applied() && c.request == 1));
        assert!(
            step.request(request(2, "ctrl.kp_1_s", 150.0, 5), 3)
                .is_none()
        );
        assert!(
            step.request(request(3, "ref.scale", 0.5, 5), 3).is_none(),
            "not the controller's"
        );
        let sensor = [0.0; MAX_SIGNALS];
        let mut u = [0.0; MAX_SIGNALS];
        let (ns, nr) = (plan.layouts.sensor.len(), plan.layouts.reference.len());
        assert!(
            step.step(4, &sensor[..ns], &sensor[..nr], &mut u)
                .is_empty()
        );
        let at_five = step.step(5, &sensor[..ns], &sensor[..nr], &mut u);
        assert_eq!(at_five.len(), 1);
        assert!(at_five[0].applied() && at_five[0].request == 2 && at_five[0].tick == 5);
    }

    #[test]
    fn a_reference_step_shapes_the_scenario_from_the_tick_of_the_change() {
        let plan = plan("[loop]\nticks = 100\n[[schedule]]\ntick = 50\n\"ref.offset_m\" = 0.02\n");
        let mut step = ReferenceStep::new(&plan, "test").unwrap();
        let scenario = Scenario::new(&plan.config.scenario, plan.settings().rate_hz).unwrap();
        let (mut shaped, mut raw) = ([0.0; MAX_SIGNALS], [0.0; MAX_SIGNALS]);
        for tick in 0..100 {
            let changes = step.step(tick, &mut shaped);
            assert_eq!(changes.len(), usize::from(tick == 50));
            scenario.sample(tick, &mut raw);
            let offset = if tick < 50 { 0.0 } else { 0.02 };
            assert_eq!(shaped[0], raw[0] + offset, "position at tick {tick}");
            assert_eq!(shaped[1], raw[1], "velocity at tick {tick}");
        }
    }
}
