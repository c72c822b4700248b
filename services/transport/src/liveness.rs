//! Which processes of a loop are alive: iceoryx2's node list, where a killed process leaves its
//! node behind, marked dead.

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use hil_contract::{Role, Stream};

use crate::clock::now_ns;
use crate::node::iceoryx_config;

/// How often a process that waits without a deadline looks for dead peers. A peer that is
/// killed leaves its node behind, marked dead by the kernel's release of its lock; finding it
/// takes one node listing.
pub const LIVENESS_CHECK: Duration = Duration::from_millis(100);

/// A dead process of a loop: its role and pid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadPeer {
    pub role: String,
    pub pid: i64,
}

/// A peer a loop lost: killed or crashed (its node is left behind, dead), or gone without
/// ending a stream it published (a process that failed and exited without its end marker).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LostPeer {
    Died(DeadPeer),
    Left { stream: Stream },
}

impl std::fmt::Display for LostPeer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LostPeer::Died(dead) => write!(f, "the {} process (pid {}) died", dead.role, dead.pid),
            LostPeer::Left { stream } => {
                write!(
                    f,
                    "the producer of the {stream} stream left without ending it"
                )
            }
        }
    }
}

impl LostPeer {
    /// The loss, naming the loop: what a recorder's last line says.
    pub fn in_loop(&self, loop_name: &str) -> String {
        match self {
            LostPeer::Died(dead) => format!(
                "the {} process (pid {}) of loop `{loop_name}` died",
                dead.role, dead.pid
            ),
            LostPeer::Left { stream } => format!(
                "the producer of the {stream} stream left loop `{loop_name}` without ending it"
            ),
        }
    }
}

/// Looks for dead peers at most every [`LIVENESS_CHECK`], for loops that poll.
#[derive(Debug)]
pub struct LivenessWatch {
    loop_name: String,
    next_check_ns: u64,
}

impl LivenessWatch {
    pub fn new(loop_name: &str) -> Self {
        LivenessWatch {
            loop_name: loop_name.to_string(),
            next_check_ns: now_ns() + LIVENESS_CHECK.as_nanos() as u64,
        }
    }

    /// A dead peer, if it is time to look and there is one.
    pub fn dead_peer(&mut self) -> Option<DeadPeer> {
        self.lost_peer(|| None).and_then(|lost| match lost {
            LostPeer::Died(dead) => Some(dead),
            LostPeer::Left { .. } => None,
        })
    }

    /// A dead peer or, failing that, a stream whose producer left (`left` names it), if it is
    /// time to look.
    pub fn lost_peer(&mut self, left: impl FnOnce() -> Option<Stream>) -> Option<LostPeer> {
        let now = now_ns();
        if now < self.next_check_ns {
            return None;
        }
        self.next_check_ns = now + LIVENESS_CHECK.as_nanos() as u64;
        if let Some(dead) = dead_peers(&self.loop_name).into_iter().next() {
            return Some(LostPeer::Died(dead));
        }
        left().map(|stream| LostPeer::Left { stream })
    }
}

/// A process of a running loop, as iceoryx2's node list shows it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Member {
    pub loop_name: String,
    /// The node's name in its loop (`plant`, `ctrl`, … `up` for a supervisor).
    pub node: String,
    pub pid: i64,
    /// False: killed or crashed, its node left behind.
    pub alive: bool,
}

/// The processes of every loop of this user, alive or dead, by loop (node names
/// `<loop>/<node>`); nodes without a loop's name (tools, tests) are left out.
pub fn loop_members() -> std::collections::BTreeMap<String, Vec<Member>> {
    let mut loops: std::collections::BTreeMap<String, Vec<Member>> = Default::default();
    let _ = Node::<ipc::Service>::list(&iceoryx_config(), |state| {
        let (details, alive) = match &state {
            NodeState::Alive(view) => (view.details(), true),
            NodeState::Dead(view) => (view.details(), false),
            _ => return CallbackProgression::Continue,
        };
        if let Some(details) = details
            && let Some((loop_name, node)) = details.name().as_str().rsplit_once('/')
        {
            loops
                .entry(loop_name.to_string())
                .or_default()
                .push(Member {
                    loop_name: loop_name.to_string(),
                    node: node.to_string(),
                    pid: i64::from(details.process_id().value()),
                    alive,
                });
        }
        CallbackProgression::Continue
    });
    for members in loops.values_mut() {
        members.sort();
    }
    loops
}

/// The dead nodes of loop `loop_name` (those that did not leave: killed, crashed) that the loop
/// cannot run without. A dead logger is not one: nothing waits for it, and its supervisor
/// starts another in its place (publishers wait on its full buffers until then).
pub fn dead_peers(loop_name: &str) -> Vec<DeadPeer> {
    let prefix = format!("{loop_name}/");
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(&iceoryx_config(), |state| {
        if let NodeState::Dead(view) = state
            && let Some(details) = view.details()
            && let Some(role) = details.name().as_str().strip_prefix(&prefix)
            && role != Role::Logger.node_name()
        {
            dead.push(DeadPeer {
                role: role.to_string(),
                pid: i64::from(details.process_id().value()),
            });
        }
        CallbackProgression::Continue
    });
    dead
}
