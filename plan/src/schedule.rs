//! Parameter names of a loop (`ctrl.<parameter>`, `ref.<parameter>`) and the loop's
//! `[[schedule]]`: parameter changes at given ticks, applied by their owners at those tick
//! boundaries in every kind of run, so that a scheduled lockstep loop records the same bytes in
//! `hil up` and `hil run`.
//!
//! ```toml
//! [[schedule]]
//! tick = 2000
//! "ctrl.kp_1_s" = 200.0
//! "ref.offset_m" = 0.01
//! ```

use hil_contract::parameters::ParameterOwner;
use hil_controllers::{ControllerConfig, ParameterSpec};
use hil_scenarios::ScenarioConfig;
use hil_scenarios::shaping::Tracked;
use serde::ser::{SerializeMap, SerializeSeq};

use crate::PlanError;

/// Every parameter of a loop: its controller's and its reference generator's.
#[derive(Debug, Clone)]
pub struct LoopParameters {
    controller: ControllerConfig,
    scenario: ScenarioConfig,
}

/// A parameter of the loop, found by its full name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameter {
    pub owner: ParameterOwner,
    /// In its owner's table.
    pub index: usize,
    pub spec: ParameterSpec,
}

impl LoopParameters {
    pub fn new(controller: &ControllerConfig, scenario: &ScenarioConfig) -> LoopParameters {
        LoopParameters {
            controller: controller.clone(),
            scenario: scenario.clone(),
        }
    }

    /// The parameter `full_name`, or why there is none.
    pub fn find(&self, full_name: &str) -> Result<Parameter, String> {
        let Some((owner, name)) = ParameterOwner::of(full_name) else {
            return Err(format!(
                "`{full_name}`: parameters are named ctrl.<name> (the controller's) or \
                 ref.<name> (the reference generator's)"
            ));
        };
        let found = match owner {
            ParameterOwner::Controller => self.controller.parameter(name),
            ParameterOwner::ReferenceGenerator => self.scenario.parameter(name),
        };
        let (index, spec) = found.map_err(|e| e.to_string())?;
        Ok(Parameter { owner, index, spec })
    }

    /// The quantity the reference generator's offset is in.
    pub fn tracked(&self) -> Tracked {
        self.scenario.tracked()
    }
}

/// One change of the schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduledChange {
    pub tick: u64,
    /// `ctrl.<parameter>` or `ref.<parameter>`
    pub parameter: String,
    pub owner: ParameterOwner,
    /// In its owner's table.
    pub index: usize,
    pub value: f64,
}

/// The schedule, in tick order (changes of one tick in the order written).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Schedule(pub Vec<ScheduledChange>);

impl Schedule {
    /// Reads `[[schedule]]` tables against the loop's parameters.
    pub fn of_tables(
        tables: &[toml::Table],
        parameters: &LoopParameters,
    ) -> Result<Schedule, PlanError> {
        let mut changes = Vec::new();
        for (n, table) in tables.iter().enumerate() {
            let at =
                |message: String| PlanError(format!("[[schedule]] entry {}: {message}", n + 1));
            let tick = match table.get("tick") {
                Some(toml::Value::Integer(t)) if *t >= 0 => *t as u64,
                Some(other) => return Err(at(format!("tick = {other}: must be a tick number"))),
                None => return Err(at("no `tick`".into())),
            };
            if table.len() == 1 {
                return Err(at(format!("tick {tick} changes nothing")));
            }
            for (name, value) in table.iter().filter(|(k, _)| *k != "tick") {
                let value = match value {
                    toml::Value::Float(v) => *v,
                    toml::Value::Integer(v) => *v as f64,
                    other => return Err(at(format!("{name} = {other}: must be a number"))),
                };
                let found = parameters.find(name).map_err(at)?;
                found
                    .spec
                    .check(value, None)
                    .map_err(|e| at(e.to_string()))?;
                changes.push(ScheduledChange {
                    tick,
                    parameter: name.clone(),
                    owner: found.owner,
                    index: found.index,
                    value,
                });
            }
        }
        changes.sort_by_key(|c| c.tick);
        Ok(Schedule(changes))
    }

    /// Every change within a loop of `ticks` ticks.
    pub fn check_ticks(&self, ticks: u64) -> Result<(), PlanError> {
        match self.0.iter().find(|c| c.tick >= ticks) {
            Some(c) => Err(PlanError(format!(
                "[[schedule]] tick {} ({}): the loop runs ticks 0..{ticks}",
                c.tick, c.parameter
            ))),
            None => Ok(()),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The changes of `tick`, given a cursor that has passed every earlier one.
    pub fn due<'a>(&'a self, cursor: &mut usize, tick: u64) -> &'a [ScheduledChange] {
        let start = *cursor;
        while *cursor < self.0.len() && self.0[*cursor].tick <= tick {
            *cursor += 1;
        }
        &self.0[start..*cursor]
    }
}

/// As it was read: one table per tick, `tick` first.
impl serde::Serialize for Schedule {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let by_tick: Vec<&[ScheduledChange]> = self.0.chunk_by(|a, b| a.tick == b.tick).collect();
        let mut seq = serializer.serialize_seq(Some(by_tick.len()))?;
        for changes in by_tick {
            seq.serialize_element(&Entry(changes))?;
        }
        seq.end()
    }
}

struct Entry<'a>(&'a [ScheduledChange]);

impl serde::Serialize for Entry<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len() + 1))?;
        map.serialize_entry("tick", &self.0[0].tick)?;
        for c in self.0 {
            map.serialize_entry(&c.parameter, &c.value)?;
        }
        map.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn a_schedule_is_read_in_tick_order_and_written_back_the_same() {
        let text = "[[schedule]]\ntick = 300\n\"ctrl.kp_1_s\" = 150.0\n\n\
                    [[schedule]]\ntick = 100\n\"ctrl.kv_v_s_m\" = 200\n\"ctrl.saturation_v\" = 5.0\n";
        let s = Schedule::of_tables(&tables(text), &cascade()).unwrap();
        let ticks: Vec<_> = s.0.iter().map(|c| (c.tick, c.index, c.value)).collect();
        assert_eq!(ticks, [(100, 1, 200.0), (100, 2, 5.0), (300, 0, 150.0)]);
        #[derive(serde::Serialize)]
        struct F<'a> {
            schedule: &'a Schedule,
        }
        let back = toml::to_string(&F { schedule: &s }).unwrap();
        assert_eq!(Schedule::of_tables(&tables(&back), &cascade()).unwrap(), s);
        let mut cursor = 0;
        assert!(s.due(&mut cursor, 99).is_empty());
        assert_eq!(s.due(&mut cursor, 100).len(), 2);
        assert!(s.due(&mut cursor, 299).is_empty());
        assert_eq!(s.due(&mut cursor, 300)[0].parameter, "ctrl.kp_1_s");
    }

    #[test]
    fn a_bad_entry_is_refused_with_its_number_and_reason() {
        for (text, expected) in [
            (
                "[[schedule]]\n\"ctrl.kp_1_s\" = 1.0\n",
                "entry 1: no `tick`",
            ),
            (
                "[[schedule]]\ntick = 5\n\"ctrl.kp_1_s\" = 5000.0\n",
                "kp_1_s = 5000: outside 0 < kp_1_s ≤ 1000 1/s",
            ),
            (
                "[[schedule]]\ntick = 5\n\"ctrl.kq\" = 5.0\n",
                "has no parameter `kq` (it has: kp_1_s, kv_v_s_m, saturation_v)",
            ),
            (
                "[[schedule]]\ntick = 5\n\"kp_1_s\" = 5.0\n",
                "parameters are named ctrl.<name> (the controller's) or ref.<name>",
            ),
            (
                "[[schedule]]\ntick = 5\n\"ctrl.kp_1_s\" = \"fast\"\n",
                "must be a number",
            ),
            ("[[schedule]]\ntick = 5\n", "changes nothing"),
            (
                "[[schedule]]\ntick = 5\n\"ref.scale\" = 3.0\n",
                "entry 1: scale = 3: outside 0 ≤ scale ≤ 2",
            ),
            (
                "[[schedule]]\ntick = 5\n\"ref.offset_n\" = 3.0\n",
                "the reference generator has no parameter `offset_n`",
            ),
        ] {
            let err = Schedule::of_tables(&tables(text), &cascade()).unwrap_err();
            assert!(err.0.contains(expected), "{text}: {err}");
        }
        let late = tables("[[schedule]]\ntick = 5000\n\"ctrl.kp_1_s\" = 1.0\n");
        let err = Schedule::of_tables(&late, &cascade())
            .unwrap()
            .check_ticks(1000)
            .unwrap_err();
        assert_eq!(
            err.0,
            "[[schedule]] tick 5000 (ctrl.kp_1_s): the loop runs ticks 0..1000"
        );
    }
}
