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

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;

use hil_contract::sizing::Retention;
use hil_contract::{Role, Sample, Stream};

use crate::error::IpcError;

const MAX_SUBSCRIBERS: usize = 6;
const MAX_NODES: usize = 16;

/// The loop of a node named `<loop>/<node>`; a node of no loop is its own.
fn loop_of(node_name: &str) -> &str {
    node_name.rsplit_once('/').map_or(node_name, |(l, _)| l)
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
    pub(crate) loop_name: String,
    pub(crate) role: Role,
    pub(crate) retention: Retention,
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
                Stream::Sensor => self.ports::<hil_contract::SensorSample>(),
                Stream::Command => self.ports::<hil_contract::CommandSample>(),
                Stream::Reference => self.ports::<hil_contract::ReferenceSample>(),
                Stream::Timing => self.ports::<hil_contract::TimingSample>(),
                Stream::Truth => self.ports::<hil_contract::TruthSample>(),
                Stream::Status => self.ports::<hil_contract::StatusSample>(),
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

    pub(crate) fn event_service(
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
}
