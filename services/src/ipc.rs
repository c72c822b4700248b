//! iceoryx2 ports for the streams of a loop, configured so that nothing is lost silently.
//!
//! - Logged streams disable safe overflow: a publisher whose subscriber's buffer is full retries
//!   (yielding, then sleeping) instead of overwriting; a subscriber stalled longer than
//!   [`STALL_TIMEOUT`] is reported as an error, not skipped.
//! - Only the status stream is lossy (latest value wins): it feeds displays.
//! - Wake-ups: the sensor and command streams have an event service of the same name; their
//!   publishers notify after every send so that a blocked peer wakes at once. The other streams
//!   are drained by polling (the reference runs ahead, the logger drains in batches).
//!
//! Processes create their subscribers before their publishers, so that a peer that sees a
//! publisher knows that process is fully attached (the start barrier relies on it).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;

use crate::clock::now_ns;
use crate::sample::{CONTRACT_VERSION, Frame, FrameError, Role, Sample, Stream};
use crate::stop::StopFlag;

/// Buffer of a subscriber that must see every sample of a stream while draining in batches.
pub const DRAIN_BUFFER: usize = 8192;
/// Samples each publisher of a logged stream keeps after sending them, for a logger started in
/// a dead one's place (see [`Joining::Resume`]). It must cover what the dead logger held in its
/// buffers (a full drain buffer: publishers wait on it until its node is cleaned up), what it
/// had taken but not flushed (one chunk, about 1400 ticks), the reference's lookahead (at most
/// `DRAIN_BUFFER / 2`) and the new logger's own start; twice the drain buffer does.
pub const RETAINED: usize = 2 * DRAIN_BUFFER;
/// Of the retained samples, what a resumed logger asks for: its buffer keeps room for the
/// samples sent while it starts its first drain, so that no publisher waits on it.
const RESUMED_HISTORY: usize = RETAINED - DRAIN_BUFFER / 4;

/// Whether a loop's publishers retain what they sent, for a logger in a dead one's place
/// (`[loop] logger_restart`). Every process of a loop must agree: the first to open a stream's
/// service sizes it, and a later one asking for more is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Retention {
    /// [`RETAINED`] samples per publisher: a loop's shared memory is about 119 MB.
    #[default]
    ForLoggerRestart,
    /// None, and subscriber buffers of [`DRAIN_BUFFER`]: about 52 MB; a logger that dies ends
    /// the loop.
    Off,
}

impl Retention {
    fn buffer(self) -> usize {
        match self {
            Retention::ForLoggerRestart => RETAINED,
            Retention::Off => DRAIN_BUFFER,
        }
    }

    fn history(self) -> usize {
        match self {
            Retention::ForLoggerRestart => RETAINED,
            Retention::Off => 0,
        }
    }
}
/// How long a publisher waits for a full subscriber before calling it stalled.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(5);
const MAX_SUBSCRIBERS: usize = 6;
const MAX_NODES: usize = 16;

#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("cannot create iceoryx2 node `{role}`: {detail}")]
    Node { role: String, detail: String },
    #[error(
        "service {service} was created by a peer built from another sample contract \
         (this build speaks v{CONTRACT_VERSION}); rebuild every process of the loop from one version"
    )]
    IncompatibleContract { service: String },
    #[error("service {service}: {detail}")]
    Service { service: String, detail: String },
    #[error("{stream} port: {detail}")]
    Port { stream: Stream, detail: String },
    #[error("event listener: {0}")]
    Listener(String),
    #[error("waveform stream: {0}")]
    Waveform(String),
    #[error(transparent)]
    Frame(#[from] FrameError),
    #[error(
        "no {stream} sample for tick {tick} within {waited_s:.1} s; is the {producer} running?"
    )]
    PeerSilent {
        stream: Stream,
        tick: u64,
        waited_s: f64,
        producer: &'static str,
    },
    #[error(
        "the {peer} process (pid {pid}) of loop `{loop_name}` died while this one waited for \
         {stream} tick {tick}"
    )]
    PeerDied {
        loop_name: String,
        peer: String,
        pid: i64,
        stream: Stream,
        tick: u64,
    },
    #[error(
        "the {producer} left loop `{loop_name}` without ending the {stream} stream while this \
         process waited for tick {tick}"
    )]
    PeerLeft {
        loop_name: String,
        producer: &'static str,
        stream: Stream,
        tick: u64,
    },
    #[error("stopped by signal")]
    Stopped,
    #[error("the {role} process may not subscribe to the {stream} stream")]
    NotSubscriber { role: &'static str, stream: Stream },
}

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

/// The loop of a node named `<loop>/<node>`; a node of no loop is its own.
fn loop_of(node_name: &str) -> &str {
    node_name.rsplit_once('/').map_or(node_name, |(l, _)| l)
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

pub fn service_name(loop_name: &str, stream: Stream) -> String {
    format!("hil/{loop_name}/{stream}")
}

/// The one iceoryx2 configuration of the product. Each user's loops live apart: files under
/// `$TMPDIR/hil-<uid>/iceoryx2/`, a directory only that uid can enter (checked by
/// [`private_root`] before a node is created), and shared memory `/dev/shm/hil<uid>_*`, which
/// iceoryx2 creates readable and writable by its owner only. Another local user can neither
/// read a loop's samples nor inject into it, and cannot plant files in its way.
pub fn iceoryx_config() -> Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG
        .get_or_init(|| {
            let mut config = Config::default();
            // A killed peer's node must stay visible as dead until every surviving process of
            // its loop has seen it (and said so), and a dead logger's ports until the one that
            // takes its place has its own: iceoryx2 cleans every dead node of the machine when
            // any node is created or any service opened, so that is off, and
            // `LoopNode::cleanup_dead_nodes` cleans what may go.
            config.global.node.cleanup_dead_nodes_on_destruction = false;
            config.global.node.cleanup_dead_nodes_on_creation = false;
            config.global.service.cleanup_dead_nodes_on_open = false;
            if let Ok(prefix) = FileName::new(shm_prefix().as_bytes()) {
                config.global.prefix = prefix;
            }
            let root = format!("{}/iceoryx2/", private_dir().display());
            if let Ok(path) = Path::new(root.as_bytes()) {
                config.global.set_root_path(&path);
            }
            config
        })
        .clone()
}

fn uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

fn shm_prefix() -> String {
    format!("hil{}_", uid())
}

fn private_dir() -> std::path::PathBuf {
    std::env::temp_dir().join(format!("hil-{}", uid()))
}

/// Creates this user's private directory (mode 0700) or checks that the existing one is a real
/// directory, owned by this user and closed to everyone else.
pub fn private_root() -> Result<std::path::PathBuf, String> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let dir = private_dir();
    match std::fs::symlink_metadata(&dir) {
        Ok(meta) => {
            if !meta.file_type().is_dir() || meta.uid() != uid() || meta.mode() & 0o077 != 0 {
                return Err(format!(
                    "{} must be a directory of uid {} that only it can enter (found owner {}, \
                     mode {:o}{}); remove it",
                    dir.display(),
                    uid(),
                    meta.uid(),
                    meta.mode() & 0o7777,
                    if meta.file_type().is_symlink() {
                        ", a symlink"
                    } else {
                        ""
                    }
                ));
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::DirBuilder::new()
                .mode(0o700)
                .create(&dir)
                .or_else(|e| {
                    // Another process of this user may have created it just now.
                    if e.kind() == std::io::ErrorKind::AlreadyExists {
                        Ok(())
                    } else {
                        Err(e)
                    }
                })
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        Err(e) => return Err(format!("{}: {e}", dir.display())),
    }
    Ok(dir)
}

/// iceoryx2 makes one segment world-writable (its node id counter); closed to this user, the
/// others cannot even create a node among this user's files.
fn close_global_segment() {
    use std::os::unix::fs::PermissionsExt;
    let prefix = shm_prefix();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&prefix) && name.ends_with("global_mgmt") {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Silences iceoryx2's own logging unless the user asks for it with `IOX2_LOG_LEVEL`.
pub fn quiet_iceoryx_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// One process's membership in a loop.
pub struct LoopNode {
    node: Node<ipc::Service>,
    loop_name: String,
    role: Role,
    retention: Retention,
}

/// How a recorder joins a loop: before it starts, or in the place of one that died while it ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Joining {
    /// Before the start barrier: every stream is received from tick 0, with this buffer.
    Start { buffer: usize },
    /// A running loop whose logger died: each subscriber asks its publisher for the samples it
    /// retained ([`RETAINED`]) and the recording goes on from the first tick every stream still
    /// holds. The dead logger's node is left in place until these subscribers exist, because
    /// its full buffers are what keeps a lockstep loop from running on unrecorded.
    Resume,
}

impl LoopNode {
    pub fn join(loop_name: &str, role: Role) -> Result<Self, IpcError> {
        let node = Self::join_beside_dead(loop_name, role)?;
        // Dead peers of earlier runs would count as attached and hold shared memory. Who only
        // looks at a running loop (`hil status`, `hil set`) leaves its dead for its processes
        // to report.
        if !matches!(role, Role::Supervisor | Role::Operator) {
            node.cleanup_dead_nodes();
        }
        Ok(node)
    }

    /// Joins without cleaning up dead nodes (see [`Joining::Resume`]); the caller does it with
    /// [`LoopNode::cleanup_dead_nodes`] once its ports exist.
    pub fn join_beside_dead(loop_name: &str, role: Role) -> Result<Self, IpcError> {
        quiet_iceoryx_logs();
        let name = role.node_name();
        let err = |detail: String| IpcError::Node {
            role: name.to_string(),
            detail,
        };
        let node_name =
            NodeName::new(&format!("{loop_name}/{name}")).map_err(|e| err(e.to_string()))?;
        private_root().map_err(err)?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&iceoryx_config())
            // Signals are ours (see `stop`): a stop must end on a tick boundary.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("{e:?}")))?;
        close_global_segment();
        Ok(LoopNode {
            node,
            loop_name: loop_name.to_string(),
            role,
            retention: Retention::default(),
        })
    }

    /// The loop's retention (its `[loop] logger_restart`), before any stream is opened.
    pub fn retaining(mut self, retention: Retention) -> Self {
        self.retention = retention;
        self
    }

    /// Removes the resources of this loop's dead nodes (their ports: publishers stop waiting
    /// on a dead subscriber's full buffer), and of every loop (or tool) none of whose nodes is
    /// alive; never a dead node of another running loop, whose processes may not have seen it
    /// yet.
    pub fn cleanup_dead_nodes(&self) {
        let mut dead = Vec::new();
        let mut running = std::collections::BTreeSet::new();
        let _ = Node::<ipc::Service>::list(&iceoryx_config(), |state| {
            match state {
                NodeState::Alive(view) => {
                    if let Some(details) = view.details() {
                        running.insert(loop_of(details.name().as_str()).to_string());
                    }
                }
                NodeState::Dead(view) => dead.push(view),
                _ => {}
            }
            CallbackProgression::Continue
        });
        for view in dead {
            let owner = view
                .details()
                .as_ref()
                .map(|d| loop_of(d.name().as_str()).to_string());
            let ours = owner.as_deref() == Some(self.loop_name.as_str());
            let abandoned = owner.is_none_or(|l| !running.contains(&l));
            if ours || abandoned {
                // Another process cleaning it at the same time is as good.
                let _ = view.blocking_remove_stale_resources(Duration::ZERO);
            }
        }
    }

    pub fn loop_name(&self) -> &str {
        &self.loop_name
    }

    pub(crate) fn iceoryx_node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    pub fn service<S: Sample>(&self) -> Result<PubSubService<ipc::Service, S, ()>, IpcError> {
        let service = service_name(&self.loop_name, S::STREAM);
        let name: ServiceName = service.as_str().try_into().map_err(|e| IpcError::Service {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        let builder = self
            .node
            .service_builder(&name)
            .publish_subscribe::<S>()
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES);
        let builder = if S::STREAM == Stream::Status {
            builder
                .enable_safe_overflow(true)
                // Every publisher of the loop reports about ten times a second.
                .subscriber_max_buffer_size(16)
                .history_size(1)
                .max_publishers(8)
        } else {
            builder
                .enable_safe_overflow(false)
                .subscriber_max_buffer_size(self.retention.buffer())
                .history_size(self.retention.history())
                .max_publishers(2)
        };
        builder.open_or_create().map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ) => IpcError::IncompatibleContract { service },
            other => IpcError::Service {
                service,
                detail: format!("{other:?}"),
            },
        })
    }

    /// Publishers and subscribers of each of the loop's streams that exists now; opens only
    /// services that exist, so that looking creates nothing.
    pub fn port_counts(&self) -> Vec<(Stream, usize, usize)> {
        let mut existing = Vec::new();
        let _ = ipc::Service::list(&iceoryx_config(), |service| {
            existing.push(service.static_details.name().as_str().to_string());
            CallbackProgression::Continue
        });
        let mut counts = Vec::new();
        for stream in [
            Stream::Sensor,
            Stream::Command,
            Stream::Reference,
            Stream::Timing,
            Stream::Truth,
            Stream::Status,
        ] {
            if !existing.contains(&service_name(&self.loop_name, stream)) {
                continue;
            }
            let ports = match stream {
                Stream::Sensor => self.ports::<crate::SensorSample>(),
                Stream::Command => self.ports::<crate::CommandSample>(),
                Stream::Reference => self.ports::<crate::ReferenceSample>(),
                Stream::Timing => self.ports::<crate::TimingSample>(),
                Stream::Truth => self.ports::<crate::TruthSample>(),
                Stream::Status => self.ports::<crate::StatusSample>(),
            };
            if let Some((publishers, subscribers)) = ports {
                counts.push((stream, publishers, subscribers));
            }
        }
        counts
    }

    fn ports<S: Sample>(&self) -> Option<(usize, usize)> {
        // Opened as it is, whatever the loop's retention: asking for none of its attributes.
        let name: ServiceName = service_name(&self.loop_name, S::STREAM)
            .as_str()
            .try_into()
            .ok()?;
        let service = self
            .node
            .service_builder(&name)
            .publish_subscribe::<S>()
            .open()
            .ok()?;
        let d = service.dynamic_config();
        Some((d.number_of_publishers(), d.number_of_subscribers()))
    }

    fn event_service(
        &self,
        stream: Stream,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let service = service_name(&self.loop_name, stream);
        let name: ServiceName = service.as_str().try_into().map_err(|e| IpcError::Service {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        self.node
            .service_builder(&name)
            .event()
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| IpcError::Service {
                service,
                detail: format!("{e:?}"),
            })
    }

    /// A publisher; with `wake` it also notifies listeners after every send.
    pub fn outbox<S: Sample>(&self, wake: bool) -> Result<Outbox<S>, IpcError> {
        let port_err = |detail: String| IpcError::Port {
            stream: S::STREAM,
            detail,
        };
        let service = self.service::<S>()?;
        let stalls = Arc::new(AtomicU64::new(0));
        let counter = Arc::clone(&stalls);
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if info.retries == 0 {
                    counter.fetch_add(1, Ordering::Relaxed);
                }
                if info.elapsed_time > STALL_TIMEOUT {
                    BackpressureAction::DiscardDataAndFail
                } else {
                    // Give the slow subscriber the core: on two cores spinning here starves it.
                    if info.retries < 16 {
                        std::thread::yield_now();
                    } else {
                        std::thread::sleep(Duration::from_micros(50));
                    }
                    BackpressureAction::Retry
                }
            })
            .create()
            .map_err(|e| port_err(format!("{e:?}")))?;
        let notifier = if wake {
            Some(
                self.event_service(S::STREAM)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| port_err(format!("{e:?}")))?,
            )
        } else {
            None
        };
        Ok(Outbox {
            publisher,
            notifier,
            service,
            sent: 0,
            stalls,
        })
    }

    /// A subscriber that checks every frame against the contract; with `wake` it can block on
    /// the stream's event service instead of polling.
    pub fn inbox<S: Sample>(
        &self,
        signals: Option<usize>,
        buffer: usize,
        wake: bool,
    ) -> Result<Inbox<S>, IpcError> {
        self.subscribe(signals, buffer.min(DRAIN_BUFFER), 0, wake)
    }

    /// A subscriber that receives what the publishers retained (see [`Joining::Resume`]) and
    /// takes the first frame's tick as its start.
    pub fn resumed_inbox<S: Sample>(&self, signals: Option<usize>) -> Result<Inbox<S>, IpcError> {
        if self.retention == Retention::Off {
            return Err(IpcError::Service {
                service: service_name(&self.loop_name, S::STREAM),
                detail: "its publishers retain nothing ([loop] logger_restart = false)".into(),
            });
        }
        let mut inbox = self.subscribe(signals, RETAINED, RESUMED_HISTORY, false)?;
        inbox.resumed = true;
        Ok(inbox)
    }

    fn subscribe<S: Sample>(
        &self,
        signals: Option<usize>,
        buffer: usize,
        history: usize,
        wake: bool,
    ) -> Result<Inbox<S>, IpcError> {
        if !self.role.subscribes(S::STREAM) {
            return Err(IpcError::NotSubscriber {
                role: self.role.process(),
                stream: S::STREAM,
            });
        }
        let port_err = |detail: String| IpcError::Port {
            stream: S::STREAM,
            detail,
        };
        let service = self.service::<S>()?;
        // The status stream retains one sample, the others none unless asked for.
        let history = if S::STREAM == Stream::Status {
            1
        } else {
            history
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .history_request(history)
            .create()
            .map_err(|e| port_err(format!("{e:?}")))?;
        let listener = if wake {
            Some(
                self.event_service(S::STREAM)?
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err(format!("{e:?}")))?,
            )
        } else {
            None
        };
        Ok(Inbox {
            subscriber,
            service,
            listener,
            loop_name: self.loop_name.clone(),
            next_tick: 0,
            signals,
            received: 0,
            ended: false,
            accept_late: false,
            late: 0,
            resumed: false,
        })
    }
}

pub struct Outbox<S: Sample> {
    publisher: Publisher<ipc::Service, S, ()>,
    notifier: Option<Notifier<ipc::Service>>,
    service: PubSubService<ipc::Service, S, ()>,
    sent: u64,
    stalls: Arc<AtomicU64>,
}

impl<S: Sample> Outbox<S> {
    /// Loans a slot in shared memory, writes the frame into it and sends it: zero-copy for every
    /// subscriber. Stamps the send time for latency figures.
    pub fn send(&mut self, mut frame: Frame) -> Result<(), IpcError> {
        let port_err = |detail: String| IpcError::Port {
            stream: S::STREAM,
            detail,
        };
        frame.stamp_ns = now_ns();
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|e| port_err(format!("{e:?}")))?;
        slot.write_payload(S::from_frame(frame))
            .send()
            .map_err(|e| port_err(format!("cannot deliver: {e:?}; a subscriber stalled")))?;
        if !frame.is_end() {
            self.sent += 1;
        }
        if let Some(notifier) = &self.notifier {
            notifier.notify().map_err(|e| port_err(format!("{e:?}")))?;
        }
        Ok(())
    }

    /// Samples sent, not counting the end marker.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// How often a send found a subscriber's buffer full and had to wait.
    pub fn backpressure_events(&self) -> u64 {
        self.stalls.load(Ordering::Relaxed)
    }

    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// How a consumer waits for its next frame (see [`wait_for`]).
#[derive(Debug, Clone, Copy)]
pub struct WaitPolicy {
    /// Pure spinning first: a peer that answers within this time is seen at once.
    pub hot_spin: Duration,
    /// Then spinning with yields until this much time has passed since the wait began.
    pub spin: Duration,
    /// Longest single block, so that stop requests and deadlines are seen promptly.
    pub slice: Duration,
    /// With no deadline: how long silence lasts before the peer is reported.
    pub peer_timeout: Duration,
}

impl Default for WaitPolicy {
    fn default() -> Self {
        WaitPolicy {
            hot_spin: Duration::ZERO,
            spin: Duration::from_micros(20),
            slice: Duration::from_millis(10),
            peer_timeout: Duration::from_secs(10),
        }
    }
}

/// How a wait ended.
#[derive(Debug)]
pub enum Waited<T> {
    Got(T),
    /// The deadline passed first.
    Deadline,
    /// No deadline was given and nothing came within the peer timeout (seconds waited).
    Silent(f64),
}

/// The product's wait strategy, for anything that can be polled: poll, spin for
/// `policy.hot_spin`, spin with yields until `policy.spin`, then block on the listener (or sleep briefly without one) in slices, until
/// `poll` yields, the deadline passes, or the stop flag is set. Spinning first keeps the
/// critical path short when the peer answers within microseconds; blocking after that gives
/// the core back, which matters with more processes than cores. Notifications queue in the
/// listener, so a send between the last poll and the block is never missed.
pub fn wait_for<T>(
    policy: &WaitPolicy,
    deadline_ns: Option<u64>,
    stop: &StopFlag,
    listener: Option<&Listener<ipc::Service>>,
    mut poll: impl FnMut() -> Result<Option<T>, IpcError>,
) -> Result<Waited<T>, IpcError> {
    let start = now_ns();
    let spin_ns = policy.spin.as_nanos() as u64;
    let hot_ns = policy.hot_spin.as_nanos() as u64;
    loop {
        if let Some(got) = poll()? {
            return Ok(Waited::Got(got));
        }
        let now = now_ns();
        let elapsed = now - start;
        if let Some(deadline) = deadline_ns {
            if now >= deadline {
                return Ok(Waited::Deadline);
            }
        } else if elapsed > policy.peer_timeout.as_nanos() as u64 {
            return Ok(Waited::Silent(elapsed as f64 * 1e-9));
        }
        if stop.is_set() {
            return Err(IpcError::Stopped);
        }
        if elapsed < hot_ns {
            std::hint::spin_loop();
            continue;
        }
        if elapsed < spin_ns {
            // Yield while spinning: a batch consumer that wakes on this core runs now instead of
            // preempting the peer, and the spin resumes the moment it sleeps again.
            std::thread::yield_now();
            continue;
        }
        let mut slice = policy.slice;
        if let Some(deadline) = deadline_ns {
            slice = slice.min(Duration::from_nanos(deadline - now));
        }
        match listener {
            Some(listener) => {
                if let Err(e) = listener.timed_wait(|_| {}, slice) {
                    // A signal interrupts the wait; the stop flag above decides what it means.
                    if !matches!(e, ListenerWaitError::InterruptSignal) {
                        return Err(IpcError::Listener(format!("{e:?}")));
                    }
                }
            }
            None => std::thread::sleep(slice.min(Duration::from_micros(200))),
        }
    }
}

pub struct Inbox<S: Sample> {
    subscriber: Subscriber<ipc::Service, S, ()>,
    service: PubSubService<ipc::Service, S, ()>,
    listener: Option<Listener<ipc::Service>>,
    loop_name: String,
    next_tick: u64,
    /// Signals every frame must carry; `None` when this consumer does not know the layout.
    signals: Option<usize>,
    received: u64,
    ended: bool,
    accept_late: bool,
    late: u64,
    /// Joined a running loop: the first frame's tick is where this subscriber starts.
    resumed: bool,
}

impl<S: Sample> Inbox<S> {
    /// The next frame if one is there. Frames that break the contract are errors.
    pub fn try_next(&mut self) -> Result<Option<Frame>, IpcError> {
        let sample = self.subscriber.receive().map_err(|e| IpcError::Port {
            stream: S::STREAM,
            detail: format!("{e:?}"),
        })?;
        let Some(sample) = sample else {
            return Ok(None);
        };
        let frame = *sample.payload().frame();
        drop(sample);
        if S::STREAM == Stream::Status {
            // Lossy by design, from several publishers: only the content is checked.
            frame.check(S::STREAM, frame.tick, None)?;
            return Ok(Some(frame));
        }
        if self.resumed && self.received == 0 && !self.ended {
            self.next_tick = frame.tick;
        }
        if frame.tick < self.next_tick && self.accept_late && !frame.is_end() {
            self.late += 1;
            return self.try_next();
        }
        frame.check(S::STREAM, self.next_tick, self.signals)?;
        if frame.is_end() {
            self.ended = true;
        } else {
            self.next_tick += 1;
            self.received += 1;
        }
        Ok(Some(frame))
    }

    /// Waits for the next frame until `deadline_ns` (monotonic), returning `None` when it
    /// passes. Without a deadline, silence longer than the policy's peer timeout is an error.
    pub fn wait_next(
        &mut self,
        policy: &WaitPolicy,
        deadline_ns: Option<u64>,
        stop: &StopFlag,
        producer: &'static str,
    ) -> Result<Option<Frame>, IpcError> {
        let listener = self.listener.take();
        // Without a deadline the wait can be long: a dead producer ends it within
        // LIVENESS_CHECK instead of after the peer timeout.
        let mut watch = LivenessWatch::new(&self.loop_name);
        let outcome = wait_for(policy, deadline_ns, stop, listener.as_ref(), || {
            let got = self.try_next()?;
            if got.is_some() || deadline_ns.is_some() {
                return Ok(got);
            }
            match watch.lost_peer(|| self.producer_left().then_some(S::STREAM)) {
                Some(LostPeer::Died(dead)) => Err(IpcError::PeerDied {
                    loop_name: self.loop_name.clone(),
                    peer: dead.role,
                    pid: dead.pid,
                    stream: S::STREAM,
                    tick: self.next_tick,
                }),
                Some(LostPeer::Left { .. }) => Err(IpcError::PeerLeft {
                    loop_name: self.loop_name.clone(),
                    producer,
                    stream: S::STREAM,
                    tick: self.next_tick,
                }),
                None => Ok(None),
            }
        });
        self.listener = listener;
        match outcome? {
            Waited::Got(frame) => Ok(Some(frame)),
            Waited::Deadline => Ok(None),
            Waited::Silent(waited_s) => Err(IpcError::PeerSilent {
                stream: S::STREAM,
                tick: self.next_tick,
                waited_s,
                producer,
            }),
        }
    }

    /// A wait inside a clock master's tick. A stop request ends the loop at the next tick
    /// boundary: a live peer is given a grace of 100 ms to answer so that the tick completes;
    /// a dead or stuck one makes the wait end (`None` with the stop flag set) and the loop end
    /// inside the tick, at once instead of after the peer timeout.
    pub fn wait_in_tick(
        &mut self,
        policy: &WaitPolicy,
        deadline_ns: Option<u64>,
        stop: &StopFlag,
        producer: &'static str,
    ) -> Result<Option<Frame>, IpcError> {
        match self.wait_next(policy, deadline_ns, stop, producer) {
            Err(IpcError::Stopped) => {
                let grace = crate::clock::now_ns() + 100_000_000;
                let until = deadline_ns.map_or(grace, |d| d.min(grace));
                self.wait_next(policy, Some(until), &StopFlag::never(), producer)
            }
            other => other,
        }
    }

    /// The stream's producer has gone without its end marker: frames came, the stream has not
    /// ended, and no publisher is left. Only meaningful once the subscriber is drained.
    /// Publishers of the stream attached now (a producer attaches its publisher last, once
    /// its own subscribers are in place).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    pub fn producer_left(&self) -> bool {
        self.received > 0
            && !self.ended
            && self.service.dynamic_config().number_of_publishers() == 0
    }

    /// From now on frames older than `tick` are late arrivals: they are dropped and counted in
    /// `late` instead of being errors. Real-time consumers call this before each wait.
    pub fn expect_at_least(&mut self, tick: u64) {
        self.accept_late = true;
        self.next_tick = self.next_tick.max(tick);
    }

    /// The subscriber's buffer: samples it holds before its publishers wait (or, lossy, drop).
    pub fn capacity(&self) -> usize {
        self.subscriber.buffer_size()
    }

    /// Frames dropped because they arrived after their tick had passed.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// The tick the next frame must carry.
    pub fn next_tick(&self) -> u64 {
        self.next_tick
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    pub fn ended(&self) -> bool {
        self.ended
    }
}

/// What the clock master waits for before tick 0: enough ports on every stream that no sample
/// can be published before its consumers have attached.
#[derive(Debug, Clone, Default)]
pub struct Attendance {
    /// (stream, publishers at least, subscribers at least)
    pub needs: Vec<(Stream, usize, usize)>,
}

impl LoopNode {
    fn counts<S: Sample>(&self) -> Result<(usize, usize), IpcError> {
        let service = self.service::<S>()?;
        let dynamic = service.dynamic_config();
        Ok((
            dynamic.number_of_publishers(),
            dynamic.number_of_subscribers(),
        ))
    }

    fn stream_counts(&self, stream: Stream) -> Result<(usize, usize), IpcError> {
        use crate::sample::*;
        match stream {
            Stream::Sensor => self.counts::<SensorSample>(),
            Stream::Command => self.counts::<CommandSample>(),
            Stream::Reference => self.counts::<ReferenceSample>(),
            Stream::Timing => self.counts::<TimingSample>(),
            Stream::Status => self.counts::<StatusSample>(),
            Stream::Truth => self.counts::<TruthSample>(),
        }
    }

    /// The start barrier: blocks until every need is met, the timeout passes, or a stop.
    pub fn await_attendance(
        &self,
        attendance: &Attendance,
        timeout: Duration,
        stop: &StopFlag,
    ) -> Result<(), String> {
        let start = std::time::Instant::now();
        loop {
            let mut missing = Vec::new();
            for &(stream, publishers, subscribers) in &attendance.needs {
                let (p, s) = self.stream_counts(stream).map_err(|e| e.to_string())?;
                if p < publishers || s < subscribers {
                    missing.push(format!(
                        "{stream}: {p}/{publishers} publishers, {s}/{subscribers} subscribers"
                    ));
                }
            }
            if missing.is_empty() {
                return Ok(());
            }
            if stop.is_set() {
                return Err("stopped by signal while waiting for peers".to_string());
            }
            if start.elapsed() > timeout {
                return Err(format!(
                    "peers of loop `{}` did not attach within {:.0} s ({})",
                    self.loop_name,
                    timeout.as_secs_f64(),
                    missing.join("; ")
                ));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

/// Subscribes to each of `streams` with a drain buffer, in order, for a consumer that records
/// or displays every sample (logger, viewer bridge). `signals` gives each stream's length.
pub fn subscribe_all(
    node: &LoopNode,
    signals: &dyn Fn(Stream) -> usize,
    streams: &[Stream],
    joining: Joining,
) -> Result<Vec<crate::assembly::Lane>, IpcError> {
    use crate::assembly::Lane;
    use crate::sample::*;
    fn lane<S: Sample>(
        node: &LoopNode,
        signals: Option<usize>,
        joining: Joining,
    ) -> Result<Lane, IpcError> {
        Ok(Lane::new(match joining {
            Joining::Start { buffer } => node.inbox::<S>(signals, buffer, false)?,
            Joining::Resume => node.resumed_inbox::<S>(signals)?,
        }))
    }
    streams
        .iter()
        .map(|&stream| {
            let n = Some(signals(stream));
            match stream {
                Stream::Reference => lane::<ReferenceSample>(node, n, joining),
                Stream::Sensor => lane::<SensorSample>(node, n, joining),
                Stream::Command => lane::<CommandSample>(node, n, joining),
                Stream::Timing => lane::<TimingSample>(node, n, joining),
                Stream::Status => Ok(Lane::new(node.inbox::<StatusSample>(n, 16, false)?)),
                Stream::Truth => lane::<TruthSample>(node, n, joining),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{SensorSample, Stream, TruthSample};
    use iceoryx2::prelude::ZeroCopySend;

    /// What a build of another contract version would publish on the same service.
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[repr(C)]
    #[type_name("hil.contract.v0.SensorSample")]
    struct OtherContractSensor {
        frame: Frame,
    }

    impl Sample for OtherContractSensor {
        const STREAM: Stream = Stream::Sensor;
        fn from_frame(frame: Frame) -> Self {
            Self { frame }
        }
        fn frame(&self) -> &Frame {
            &self.frame
        }
    }

    #[test]
    fn a_peer_of_another_contract_version_is_refused_by_name() {
        let name = format!("tcontract{}", std::process::id());
        let ours = LoopNode::join(&name, Role::Plant).unwrap();
        let _service = ours.service::<SensorSample>().unwrap();
        let theirs = LoopNode::join(&name, Role::Controller).unwrap();
        let Err(err) = theirs.service::<OtherContractSensor>() else {
            panic!("a peer of another contract version opened the service");
        };
        let message = err.to_string();
        assert!(
            matches!(err, IpcError::IncompatibleContract { .. }),
            "{message}"
        );
        assert!(message.contains(&format!("hil/{name}/sensor")), "{message}");
        assert!(message.contains("another sample contract"), "{message}");
    }

    #[test]
    fn no_controller_can_subscribe_to_the_truth() {
        let name = format!("ttruth{}", std::process::id());
        let ctrl = LoopNode::join(&name, Role::Controller).unwrap();
        let Err(err) = ctrl.inbox::<TruthSample>(Some(2), 16, false) else {
            panic!("a controller subscribed to the simulation's truth");
        };
        assert!(
            matches!(
                err,
                IpcError::NotSubscriber {
                    stream: Stream::Truth,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "the hil-ctrl process may not subscribe to the truth stream"
        );
        // The recorders may; the rule is the contract's, whatever the process.
        let logger = LoopNode::join(&name, Role::Logger).unwrap();
        assert!(logger.inbox::<TruthSample>(Some(2), 16, false).is_ok());
        for role in [
            Role::Controller,
            Role::ReferenceGenerator,
            Role::Plant,
            Role::DriveBridge,
        ] {
            assert!(!role.subscribes(Stream::Truth), "{role:?}");
        }
    }

    /// What a logger started in a dead one's place relies on: the publishers retained their
    /// last samples, a resumed subscriber receives them from its first frame's tick on, in order,
    /// and a subscriber of the loop's own processes that joins late receives none of them.
    #[test]
    fn a_resumed_subscriber_receives_what_the_publisher_retained() {
        let name = format!("tresume{}", std::process::id());
        let plant = LoopNode::join(&name, Role::Plant).unwrap();
        let mut outbox = plant.outbox::<SensorSample>(false).unwrap();
        let sent = RETAINED as u64 + 5000;
        for tick in 0..sent {
            outbox
                .send(Frame::new(tick, tick * 1000, &[tick as f64]))
                .unwrap();
        }
        let logger = LoopNode::join_beside_dead(&name, Role::Logger).unwrap();
        let mut resumed = logger.resumed_inbox::<SensorSample>(Some(1)).unwrap();
        let ctrl = LoopNode::join(&name, Role::Controller).unwrap();
        let mut late = ctrl.inbox::<SensorSample>(Some(1), 16, false).unwrap();
        // A subscriber is connected, and handed the history, on the publisher's next send.
        outbox
            .send(Frame::new(sent, sent * 1000, &[sent as f64]))
            .unwrap();
        let mut ticks = Vec::new();
        while let Some(frame) = resumed.try_next().unwrap() {
            assert_eq!(frame.values[0], frame.tick as f64);
            ticks.push(frame.tick);
        }
        // The history as it was before that send, then the sample sent.
        let first = sent - RESUMED_HISTORY as u64;
        assert_eq!(ticks, (first..=sent).collect::<Vec<_>>());
        late.expect_at_least(sent);
        let frame = late
            .try_next()
            .unwrap()
            .expect("the sample sent after it joined");
        assert_eq!(frame.tick, sent);
        assert_eq!(late.late(), 0, "no history for the loop's own subscribers");
    }

    #[test]
    fn a_silent_peer_is_reported_after_the_timeout() {
        let name = format!("tsilent{}", std::process::id());
        let node = LoopNode::join(&name, Role::Controller).unwrap();
        let mut inbox = node.inbox::<SensorSample>(Some(1), 16, true).unwrap();
        let policy = WaitPolicy {
            peer_timeout: Duration::from_millis(50),
            ..WaitPolicy::default()
        };
        let err = inbox
            .wait_next(&policy, None, &StopFlag::never(), "plant")
            .unwrap_err()
            .to_string();
        assert!(err.contains("is the plant running?"), "{err}");
    }

    /// A producer that goes without its end marker (a process that failed on its way out):
    /// the wait ends naming the stream, instead of waiting for an end that cannot come.
    #[test]
    fn a_producer_that_left_without_ending_its_stream_ends_the_wait() {
        let name = format!("tleft{}", std::process::id());
        let ctrl = LoopNode::join(&name, Role::Controller).unwrap();
        let mut inbox = ctrl.inbox::<SensorSample>(Some(1), 16, false).unwrap();
        let plant = LoopNode::join(&name, Role::Plant).unwrap();
        let mut outbox = plant.outbox::<SensorSample>(false).unwrap();
        outbox.send(Frame::new(0, 0, &[1.0])).unwrap();
        outbox.send(Frame::new(1, 1000, &[2.0])).unwrap();
        assert!(!inbox.producer_left(), "nothing received yet");
        let policy = WaitPolicy::default();
        let never = StopFlag::never();
        for tick in [0, 1] {
            let frame = inbox.wait_next(&policy, None, &never, "plant").unwrap();
            assert_eq!(frame.map(|f| f.tick), Some(tick));
        }
        assert!(!inbox.producer_left(), "the producer is still there");
        drop(outbox);
        assert!(inbox.producer_left());
        let err = inbox.wait_next(&policy, None, &never, "plant").unwrap_err();
        assert!(matches!(err, IpcError::PeerLeft { tick: 2, .. }), "{err}");
        assert_eq!(
            err.to_string(),
            format!(
                "the plant left loop `{name}` without ending the sensor stream while this \
                 process waited for tick 2"
            )
        );
    }
}
