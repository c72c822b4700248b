//! The steady-state tick path does not allocate: every rig's models stepped as `hil run` and the
//! processes step them (reference, sensor, command, plant), and a sample sent and received
//! through the loop's iceoryx2 ports. A heap allocation there is a latency a real-time loop
//! pays at an unknown tick.
//!
//! Allocations are counted per thread by a wrapper around the system allocator, so that the
//! test harness's other threads do not count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hil_contract::{Frame, MAX_SIGNALS, Role, SensorSample};
use hil_loop::LoopModels;
use hil_plan::{LoopArgs, Plan};
use hil_transport::LoopNode;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call goes to the system allocator unchanged; the counters are thread-local
// cells with constant initialisers, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|n| n.set(n.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|n| n.set(n.get() + 1));
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations this thread made while running `f`.
fn allocations(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

fn plan(args: LoopArgs) -> Plan {
    Plan::load(&args).unwrap()
}

/// One tick as `hil run` makes it, with the same steps the processes call.
fn tick(models: &mut LoopModels, k: u64, buffers: &mut [[f64; MAX_SIGNALS]; 4]) {
    let [y, u, r, truth] = buffers;
    let n = (
        models.plan.layouts.sensor.len(),
        models.plan.layouts.reference.len(),
        models.plan.layouts.truth.len(),
    );
    let changes = models.reference.step(k, r);
    assert!(changes.is_empty());
    models.plant.measure(k, y);
    models.plant.truth(&mut truth[..n.2]);
    let changes = models.controller.step(k, &y[..n.0], &r[..n.1], u);
    assert!(changes.is_empty());
    models.plant.advance(&u[..models.plan.inputs], r);
}

#[test]
fn every_rig_s_tick_runs_without_allocating() {
    let lab_axis = format!("{}/../docs/rigs/lab-axis.toml", env!("CARGO_MANIFEST_DIR"));
    let loops = [
        ("emps", None, None),
        ("emps-lqg", None, None),
        ("emps-lqg", Some("nonlinear_observer"), None),
        ("ells", None, None),
        ("ells", Some("nfc"), None),
        ("described", None, Some(lab_axis)),
    ];
    for (rig, controller, config) in loops {
        let args = LoopArgs {
            rig: config.is_none().then(|| rig.to_string()),
            controller: controller.map(str::to_string),
            config: config.map(Into::into),
            ..LoopArgs::default()
        };
        let mut models = LoopModels::build(plan(args)).unwrap();
        let mut buffers = [[0.0; MAX_SIGNALS]; 4];
        // The first ticks may size what the models keep (a delay line, a filter's history).
        for k in 0..100 {
            tick(&mut models, k, &mut buffers);
        }
        let n = allocations(|| {
            for k in 100..2100 {
                tick(&mut models, k, &mut buffers);
            }
        });
        assert_eq!(n, 0, "{rig} {controller:?}: {n} allocations in 2000 ticks");
    }
}

/// Receiving allocates nothing. Sending allocates once per sample, inside iceoryx2 0.10: its
/// `loan_uninit` wraps every loaned chunk in a reference-counted shared state of 48 bytes
/// (`ChunkMutSharedState::new`), whichever way a sample is sent. Our side of the send adds
/// nothing to it; a change that does fails here.
#[test]
fn a_sample_through_the_loop_s_ports_allocates_only_iceoryx2_s_loan() {
    let name = format!("noalloc{}", std::process::id());
    let plant = LoopNode::join(&name, Role::Plant).unwrap();
    let ctrl = LoopNode::join(&name, Role::Controller).unwrap();
    let mut inbox = ctrl.inbox::<SensorSample>(Some(3), 64, true).unwrap();
    let mut outbox = plant.outbox::<SensorSample>(true).unwrap();
    let (mut sends, mut receives) = (0, 0);
    for k in 0..10_100u64 {
        let frame = Frame::new(k, k * 1_000_000, &[1.0, 2.0, 3.0]);
        let sent = allocations(|| outbox.send(frame).unwrap());
        let mut got = None;
        let received = allocations(|| got = inbox.try_next().unwrap());
        assert_eq!(got.map(|f| f.tick), Some(k));
        // The first samples may size what the ports keep.
        if k >= 100 {
            (sends, receives) = (sends + sent, receives + received);
        }
    }
    assert_eq!(
        receives, 0,
        "{receives} allocations receiving 10000 samples"
    );
    assert_eq!(sends, 10_000, "{sends} allocations sending 10000 samples");
}
