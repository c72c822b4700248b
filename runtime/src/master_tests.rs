//! The clock master's tick against real iceoryx2 peers in threads of this process: a scripted
//! side in the plant's place, a controller and a reference generator that answer as a test
//! tells them. Each test runs a loop of its own name.

use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::Duration;

use hil_contract::sizing::{DRAIN_BUFFER, Retention};
use hil_contract::{CommandSample, EndFault, Frame, ReferenceSample, Role, SensorSample, Stream};
use hil_transport::{LoopNode, StopFlag, WaitPolicy};

use super::*;
use crate::report::{Details, ProcessReport};

/// Sensor k is `k`; every command's first value is recorded, `None` for a miss.
struct Scripted {
    /// Command k must come within this after sensor k; `None`: lockstep.
    budget: Option<Duration>,
    /// A stop arrives as sensor k is taken (a Ctrl-C, without a signal to the test process).
    stop_at: Option<u64>,
    applied: Vec<Option<f64>>,
    misses: u64,
}

impl PlantSide for Scripted {
    fn noun(&self) -> &'static str {
        "the plant"
    }

    fn sense(
        &mut self,
        tick: u64,
        values: &mut [f64],
        _ports: &mut SidePorts,
        stop: &StopFlag,
    ) -> Result<Option<Sensed>, SideError> {
        if self.stop_at == Some(tick) {
            stop.set();
        }
        values[0] = tick as f64;
        Ok(Some(Sensed {
            deadline_ns: self.budget.map(|b| now_ns() + b.as_nanos() as u64),
            answer: true,
            ..Sensed::default()
        }))
    }

    fn actuate(&mut self, command: Command<'_>, _ports: &mut SidePorts) -> Result<(), SideError> {
        self.applied.push(command.inputs.map(|u| u[0]));
        if command.inputs.is_none() {
            self.misses += 1;
        }
        Ok(())
    }

    fn misses(&self) -> u64 {
        self.misses
    }

    fn report(&self) -> SideReport {
        SideReport {
            deadline_misses: self.misses,
            ..SideReport::default()
        }
    }

    fn summary_line(&self, _: &str, _: u64, _: u64, _: f64) -> String {
        String::new()
    }
}

fn setup(name: &str, ticks: u64, realtime: bool) -> MasterSetup {
    MasterSetup {
        role: Role::Plant,
        loop_name: format!("mt{}-{name}", std::process::id()),
        retention: Retention::Off,
        realtime,
        rate_hz: 1000.0,
        dt_ns: 1_000_000,
        deadline_fraction: 0.8,
        ticks,
        sensor_len: 1,
        reference_len: 1,
        inputs: 1,
        timing: false,
        truth_len: 0,
        // The controller and the reference generator subscribe to the sensor stream and
        // publish their own before the first tick.
        attendance: vec![
            (Stream::Sensor, 0, 2),
            (Stream::Command, 1, 0),
            (Stream::Reference, 1, 0),
        ],
        attach_timeout_s: 10.0,
        references: ReferenceSource::Generator,
        parameter_changes: false,
    }
}

fn args(report: &std::path::Path) -> ClockMasterArgs {
    ClockMasterArgs {
        logger: false,
        extra_subscribers: 0,
        attach_timeout: 10.0,
        spin_us: 20,
        hot_spin_us: 0,
        fifo_priority: 0,
        report: Some(report.to_path_buf()),
    }
}

fn report_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("hil-master-{}-{name}.json", std::process::id()))
}

/// Every reference up front, once the clock master subscribes (nothing is retained).
fn reference_generator(setup: &MasterSetup) -> JoinHandle<()> {
    let (name, ticks) = (setup.loop_name.clone(), setup.ticks);
    std::thread::spawn(move || {
        let node = LoopNode::join(&name, Role::ReferenceGenerator)
            .unwrap()
            .retaining(Retention::Off);
        let mut sensors = node
            .inbox::<SensorSample>(None, DRAIN_BUFFER, false)
            .unwrap();
        let mut references = node.outbox::<ReferenceSample>(false).unwrap();
        while references.subscribers() == 0 {
            std::thread::yield_now();
        }
        for k in 0..ticks {
            references
                .send(Frame::new(k, k * 1_000_000, &[0.5]))
                .unwrap();
        }
        // Held open until the loop ends, as the process would be.
        let policy = WaitPolicy::default();
        while let Ok(Some(frame)) = sensors.wait_next(&policy, None, &StopFlag::never(), "plant") {
            if frame.is_end() {
                break;
            }
        }
    })
}

/// What the controller thread saw: the end marker of the sensor stream.
type Seen = Option<Frame>;

/// A controller that answers sensor k with `answer(k, y)`, or not at all when it is `None`;
/// it returns the end marker of the sensor stream (after a NaN the clock master ends the loop).
fn controller(
    setup: &MasterSetup,
    answer: impl Fn(u64, f64) -> Option<f64> + Send + 'static,
) -> JoinHandle<Seen> {
    let name = setup.loop_name.clone();
    std::thread::spawn(move || {
        let node = LoopNode::join(&name, Role::Controller)
            .unwrap()
            .retaining(Retention::Off);
        let mut sensors = node
            .inbox::<SensorSample>(Some(1), DRAIN_BUFFER, true)
            .unwrap();
        let mut commands = node.outbox::<CommandSample>(true).unwrap();
        let policy = WaitPolicy::default();
        loop {
            let sensor = sensors
                .wait_next(&policy, None, &StopFlag::never(), "plant")
                .unwrap()
                .unwrap();
            if sensor.is_end() {
                let _ = commands.send(Frame::end(sensor.tick, sensor.time_ns));
                return Some(sensor);
            }
            let Some(u) = answer(sensor.tick, sensor.values()[0]) else {
                continue;
            };
            // A rejected command ends the loop on the clock master's side; the end of the
            // sensor stream still comes.
            let _ = commands.send(Frame::new(sensor.tick, sensor.time_ns, &[u]));
        }
    })
}

fn clock_master_report(path: &std::path::Path) -> ClockMasterReport {
    match ProcessReport::read(path).unwrap().details {
        Details::ClockMaster(m) => *m,
        other => panic!("not a clock master's report: {other:?}"),
    }
}

#[test]
fn a_lockstep_tick_applies_command_k_and_every_stream_ends_with_its_count() {
    let setup = setup("lockstep", 50, false);
    let path = report_path("lockstep");
    let refgen = reference_generator(&setup);
    let ctrl = controller(&setup, |_, y| Some(2.0 * y));
    let mut side = Scripted {
        budget: None,
        stop_at: None,
        applied: Vec::new(),
        misses: 0,
    };
    run(&setup, &args(&path), &mut side).unwrap();
    let end = ctrl.join().unwrap().unwrap();
    refgen.join().unwrap();
    let expected: Vec<Option<f64>> = (0..50).map(|k| Some(2.0 * k as f64)).collect();
    assert_eq!(side.applied, expected);
    assert_eq!(end.tick, 50, "the end marker carries the samples sent");
    assert_eq!(end.end_fault(), None);
    assert_eq!(end.flags & Frame::STOPPED, 0);
    let report = clock_master_report(&path);
    assert_eq!((report.ticks, report.late_commands), (50, 0));
    assert_eq!(report.error, None);
    assert_eq!(report.side.deadline_misses, 0);
}

#[test]
fn a_command_past_its_deadline_is_a_miss_and_dropped_when_it_comes() {
    let setup = setup("miss", 12, true);
    let path = report_path("miss");
    let refgen = reference_generator(&setup);
    // Tick 5's answer comes 0.8 s after its sensor sample, well past the 0.4 s budget; it
    // arrives while tick 6 waits, which drops it as late and applies command 6.
    let ctrl = controller(&setup, |k, y| {
        if k == 5 {
            std::thread::sleep(Duration::from_millis(800));
        }
        Some(y + 1.0)
    });
    let mut side = Scripted {
        budget: Some(Duration::from_millis(400)),
        stop_at: None,
        applied: Vec::new(),
        misses: 0,
    };
    run(&setup, &args(&path), &mut side).unwrap();
    ctrl.join().unwrap();
    refgen.join().unwrap();
    let expected: Vec<Option<f64>> = (0..12)
        .map(|k| (k != 5).then_some(k as f64 + 1.0))
        .collect();
    assert_eq!(
        side.applied, expected,
        "command 5 missed, never applied to tick 6"
    );
    let report = clock_master_report(&path);
    assert_eq!(report.late_commands, 1);
    assert_eq!(report.side.deadline_misses, 1);
    assert_eq!(report.ticks, 12);
}

#[test]
fn a_rejected_command_ends_the_loop_with_the_fault_in_the_end_markers() {
    let setup = setup("fault", 20, false);
    let path = report_path("fault");
    let refgen = reference_generator(&setup);
    let ctrl = controller(&setup, |k, y| Some(if k == 3 { f64::NAN } else { y }));
    let mut side = Scripted {
        budget: None,
        stop_at: None,
        applied: Vec::new(),
        misses: 0,
    };
    let outcome = run(&setup, &args(&path), &mut side);
    let end = ctrl.join().unwrap().unwrap();
    refgen.join().unwrap();
    assert!(outcome.is_err(), "a NaN command ends the loop");
    assert_eq!(
        side.applied,
        [Some(0.0), Some(1.0), Some(2.0)],
        "tick 3 never applied"
    );
    match end.end_fault() {
        Some(EndFault::Rejected { role, .. }) => assert_eq!(role, Role::Plant),
        other => panic!("sensor end marker: {other:?}"),
    }
    assert_eq!(end.tick, 4, "sensors 0..=3 were sent");
    let report = clock_master_report(&path);
    assert_eq!(report.ticks, 3);
    assert!(report.error.is_some_and(|e| e.contains("tick 3")));
}

#[test]
fn a_stop_while_the_controller_keeps_a_tick_leaves_that_tick_abandoned() {
    let setup = setup("abandoned", 40, false);
    let path = report_path("abandoned");
    let refgen = reference_generator(&setup);
    // The controller answers ticks 0..=4 and keeps tick 5; the stop comes as sensor 5 is taken.
    let ctrl = controller(&setup, |k, y| (k != 5).then_some(y));
    let mut side = Scripted {
        budget: None,
        stop_at: Some(5),
        applied: Vec::new(),
        misses: 0,
    };
    run(&setup, &args(&path), &mut side).unwrap();
    let end = ctrl.join().unwrap().unwrap();
    refgen.join().unwrap();
    assert_eq!(
        side.applied,
        (0..5).map(|k| Some(k as f64)).collect::<Vec<_>>(),
        "tick 5 is not applied, not even as a miss"
    );
    assert_eq!(end.tick, 6, "sensor 5 was published before the stop");
    assert_ne!(
        end.flags & Frame::STOPPED,
        0,
        "the end marker says the loop was stopped"
    );
    assert_eq!(end.end_fault(), None);
    let report = clock_master_report(&path);
    assert_eq!(report.ticks, 5);
    assert_eq!(report.abandoned_tick, Some(5));
    assert!(report.stopped_by_signal);
    assert_eq!(
        report.side.deadline_misses, 0,
        "an abandoned tick is no miss"
    );
}
