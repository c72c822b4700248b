//! `hil-node`: a program of the user's in a place of a hil loop — the controller under test
//! ([`ControllerNode`]), the reference generator ([`ReferenceNode`]) or the plant
//! ([`PlantNode`], clock master of the loop) — and the built-in controller process alike
//! (`hil-ctrl` is this library around the built-in controllers). It opens the loop's
//! services and keeps the built-in processes' contract: lockstep and real time, the plant's
//! deadline, a dead peer ending a wait with an error naming it (never a hang), a program that
//! dies or ends early ending the loop with a line naming it.
//!
//! ```no_run
//! let mut ctrl = hil_node::ControllerNode::from_env()?;
//! let position = ctrl.info().sensor_index("position_m").expect("the rig has it");
//! while let Some(tick) = ctrl.next()? {
//!     let u = [0.5 * tick.sensor()[position]];
//!     ctrl.send(tick.k, &u)?;
//! }
//! # Ok::<(), hil_node::NodeError>(())
//! ```
//!
//! Zero copy where the language allows it: a controller's [`Tick`] reads sensor k and
//! reference k in place in shared memory (Rust, and C through pointers valid until the next
//! call), and what a program publishes is written straight into a loaned sample. Python gets
//! tuples of floats (one copy of at most [`MAX_SIGNALS`] values); a reference generator's
//! latest sensor sample is kept as a copy, since it outlives the samples that follow it.

mod controller;
mod info;
mod own_stream;
mod plant;
mod reference;

use std::path::{Path, PathBuf};

pub use controller::{ControllerNode, Options, Tick};
pub use hil_contract::MAX_SIGNALS;
use hil_contract::{Role, Stream};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
pub use hil_runtime::cli::ClockMasterArgs;
pub use hil_runtime::master::SideError as ModelError;
pub use hil_runtime::model::PlantModel;
use hil_runtime::report::{Details, ProcessReport};
use hil_transport::IpcError;
pub use info::{LoopInfo, Signal};
pub use plant::PlantNode;
pub use reference::{ReferenceNode, ReferenceTick};

/// The environment `hil up` gives a process of the user's.
pub mod env {
    use hil_contract::Role;

    /// The loop's resolved configuration file.
    pub const LOOP_CONFIG: &str = "HIL_LOOP_CONFIG";
    /// The place the process stands in: `controller`, `reference` or `plant`.
    pub const ROLE: &str = "HIL_ROLE";
    /// Where the process writes its counts when it ends, for the loop's summary.
    pub const REPORT: &str = "HIL_REPORT";
    /// The SCHEDULED_FIFO priority to ask for in real time; 0: none.
    pub const FIFO_PRIORITY: &str = "HIL_FIFO_PRIORITY";
    /// A plant's: the clock master's flags (`--logger true --extra-subscribers 1 …`), as
    /// `hil-plant` takes them.
    pub const CLOCK_MASTER_ARGS: &str = "HIL_CLOCK_MASTER_ARGS";

    /// How [`ROLE`] names `role`'s place.
    pub fn place(role: Role) -> &'static str {
        match role {
            Role::Controller => "controller",
            Role::ReferenceGenerator => "reference",
            _ => "plant",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(
        "{} is not set: a process of the user's is started by `hil up` (kind = \"process\"), or opened with a loop file",
        env::LOOP_CONFIG
    )]
    NotInALoop,
    #[error("{var} = `{value}`: {why}")]
    Environment {
        var: &'static str,
        value: String,
        why: String,
    },
    /// The loop's file or plan is wrong.
    #[error("{0}")]
    Plan(String),
    /// The loop's services: a dead or silent peer, a stop, a sample that broke the contract.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{what} for tick {tick} has {got} signals; the loop's has {expected}")]
    Length {
        what: &'static str,
        tick: u64,
        got: usize,
        expected: usize,
    },
    /// The loop ended in the plant's place with this fault (a model step that failed, a peer
    /// that broke the contract).
    #[error("{0}")]
    Loop(String),
    #[error("installing the stop signals' handlers: {0}")]
    Signals(std::io::Error),
    #[error("writing the report {path}: {source}")]
    Report {
        path: String,
        source: std::io::Error,
    },
}

/// What `hil up` told a process of the user's it started, read from [`env`].
struct Started {
    config: PathBuf,
    fifo_priority: i32,
    report: Option<PathBuf>,
}

impl Started {
    /// The environment of a program in `role`'s place; one started for another place is
    /// refused, so that a controller's program run as the plant says so.
    fn read(role: Role) -> Result<Started, NodeError> {
        let config = std::env::var_os(env::LOOP_CONFIG).ok_or(NodeError::NotInALoop)?;
        if let Ok(place) = std::env::var(env::ROLE)
            && place != env::place(role)
        {
            return Err(NodeError::Environment {
                var: env::ROLE,
                value: place,
                why: format!(
                    "this program opens the {}'s place, and was started in another",
                    env::place(role)
                ),
            });
        }
        let fifo_priority = match std::env::var(env::FIFO_PRIORITY) {
            Ok(v) => v.parse().map_err(|_| NodeError::Environment {
                var: env::FIFO_PRIORITY,
                value: v.clone(),
                why: "not a priority (an integer)".into(),
            })?,
            Err(_) => 0,
        };
        Ok(Started {
            config: PathBuf::from(config),
            fifo_priority,
            report: std::env::var_os(env::REPORT).map(PathBuf::from),
        })
    }
}

/// The plan of the loop in `loop_file`, as every process of it resolves it.
fn load_plan(loop_file: &Path) -> Result<Plan, NodeError> {
    let args = LoopArgs {
        config: Some(loop_file.to_path_buf()),
        ..LoopArgs::default()
    };
    Plan::load(&args).map_err(|e| NodeError::Plan(e.to_string()))
}

/// A program's counts for the loop's summary, written once, to where `hil up` asked.
struct Counts {
    path: Option<PathBuf>,
    written: bool,
}

impl Counts {
    fn to(path: Option<PathBuf>) -> Counts {
        Counts {
            path,
            written: false,
        }
    }

    /// What the program in `role`'s place published and received; the first call writes.
    fn write(
        &mut self,
        role: Role,
        published: (Stream, u64),
        received: &[(Stream, u64)],
        backpressure_events: u64,
    ) -> Result<(), NodeError> {
        if std::mem::replace(&mut self.written, true) {
            return Ok(());
        }
        let Some(path) = &self.path else {
            return Ok(());
        };
        let mut report = ProcessReport::new(role, Details::Counts);
        report.published.insert(published.0, published.1);
        report.received.extend(received.iter().copied());
        report.backpressure_events = backpressure_events;
        report.write(path).map_err(|source| NodeError::Report {
            path: path.display().to_string(),
            source,
        })
    }
}
