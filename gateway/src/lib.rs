//! `hil-gateway`: what one host's processes publish on its iceoryx2 services appears on the same
//! services of the other hosts of the loop, over a Zenoh session, with the contract kept.
//!
//! - **Each tick once, in order, nothing lost.** One reliable link per pair of hosts (TCP or
//!   TLS), every stream on one priority so that it keeps its order, congestion control that
//!   blocks instead of dropping; the receiving gateway checks every sample's tick before it
//!   publishes it, and a gap ends the stream saying which ticks never came
//!   ([`EndFault::Missed`]), so that no reader is shown a silent one.
//! - **The start barrier spans hosts.** A host other than the hub publishes and subscribes at
//!   once, and holds a liveliness token (`ready`) once every process there has attached. The
//!   hub's gateway attaches its own ports only when every such host is ready; the clock
//!   master counts the gateway as one subscriber of each stream that leaves the hub, so tick 0
//!   waits for the whole loop.
//! - **A lost link ends the loop.** A host's token disappears when its gateway dies or the
//!   link is silent for the lease; the gateways that see it end the streams they import with
//!   [`EndFault::LinkLost`] (recordings end complete, saying why) and exit with one line. A
//!   producer that dies on one host ends its streams on the others ([`EndFault::ProducerLost`]).
//! - **Closing.** A gateway puts `done` once every stream it imports has ended, and exits once
//!   its exports have ended too and every peer has said `done`.

pub mod link;
pub mod wire;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crossbeam::channel::{self, Receiver, Sender};
use hil_contract::sizing::DRAIN_BUFFER;
use hil_contract::{
    CommandSample, EndFault, Frame, HostName, ReferenceSample, Role, SensorSample, Stream,
    TimingSample, TruthSample,
};
use hil_plan::Plan;
use hil_plan::hosts::{Host, HostLayout};
pub use hil_runtime::report::GatewayReport;
use hil_runtime::stats::Distribution;
use hil_transport::clock::now_ns;
use hil_transport::stop::StopFlag;
use hil_transport::{Inbox, IpcError, LivenessWatch, LoopNode, LostPeer, Outbox, WaitPolicy};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

use crate::link::Keys;

/// Samples in flight between the network and the host's shared memory: a subscriber's buffer.
const IN_FLIGHT: usize = DRAIN_BUFFER;
/// A put that waits longer than this for the link is counted as backpressure.
const BLOCKED_PUT_NS: u64 = 1_000_000;

#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// The layout or the command line is at fault.
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Link(#[from] link::LinkError),
    #[error("cannot open the link of host `{host}` ({endpoint}): {detail}")]
    Open {
        host: String,
        endpoint: String,
        detail: String,
    },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{0}")]
    Attach(String),
    #[error("lost the link to host `{host}` ({endpoint}) {when}")]
    LinkLost {
        host: String,
        endpoint: String,
        when: String,
    },
    #[error("the {stream} stream from host `{host}`: {fault}")]
    Import {
        stream: Stream,
        host: String,
        fault: EndFault,
    },
    #[error("stopped by signal")]
    Stopped,
}

fn zenoh_err(e: impl std::fmt::Display) -> GatewayError {
    GatewayError::Zenoh(e.to_string())
}

/// Who this gateway is.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    pub host: String,
    /// On the hub: whether the recorders the layout places nowhere take part (they run on the
    /// hub then, and what crosses does not change for them).
    pub logger: bool,
    pub viewer: bool,
}

/// The imports' counts, taken into the report when they end.
fn take_imports(report: &mut GatewayReport, counts: ImportCounts) {
    report.imported = counts.imported;
    report.backpressure_events = counts.backpressure_events;
}

/// A stream's iceoryx2 publisher, its sample type erased.
trait Port {
    fn send(&mut self, frame: Frame) -> Result<(), IpcError>;
    fn subscribers(&self) -> usize;
    fn backpressure_events(&self) -> u64;
}

impl<S: hil_contract::sample::Sample> Port for Outbox<S> {
    fn send(&mut self, frame: Frame) -> Result<(), IpcError> {
        Outbox::send(self, frame)
    }
    fn subscribers(&self) -> usize {
        Outbox::subscribers(self)
    }
    fn backpressure_events(&self) -> u64 {
        Outbox::backpressure_events(self)
    }
}

/// A stream's iceoryx2 subscriber, its sample type erased.
trait Source {
    fn try_next(&mut self) -> Result<Option<Frame>, IpcError>;
    fn wait_next(&mut self, until_ns: u64, stop: &StopFlag) -> Result<Option<Frame>, IpcError>;
    fn publishers(&self) -> usize;
    fn producer_left(&self) -> bool;
}

impl<S: hil_contract::sample::Sample> Source for Inbox<S> {
    fn try_next(&mut self) -> Result<Option<Frame>, IpcError> {
        Inbox::try_next(self)
    }
    fn wait_next(&mut self, until_ns: u64, stop: &StopFlag) -> Result<Option<Frame>, IpcError> {
        Inbox::wait_next(
            self,
            &WaitPolicy::default(),
            Some(until_ns),
            stop,
            "producer",
        )
    }
    fn publishers(&self) -> usize {
        Inbox::publishers(self)
    }
    fn producer_left(&self) -> bool {
        Inbox::producer_left(self)
    }
}

/// The streams that wake their consumer on every sample (the critical path's).
fn wakes(stream: Stream) -> bool {
    matches!(stream, Stream::Sensor | Stream::Command)
}

fn port(node: &LoopNode, stream: Stream) -> Result<Box<dyn Port>, IpcError> {
    let wake = wakes(stream);
    Ok(match stream {
        Stream::Sensor => Box::new(node.outbox::<SensorSample>(wake)?),
        Stream::Command => Box::new(node.outbox::<CommandSample>(wake)?),
        Stream::Reference => Box::new(node.outbox::<ReferenceSample>(wake)?),
        Stream::Timing => Box::new(node.outbox::<TimingSample>(wake)?),
        Stream::Truth => Box::new(node.outbox::<TruthSample>(wake)?),
        Stream::Status => unreachable!("the status stream stays on its host"),
    })
}

fn source(node: &LoopNode, stream: Stream, signals: usize) -> Result<Box<dyn Source>, IpcError> {
    let (n, wake) = (Some(signals), wakes(stream));
    Ok(match stream {
        Stream::Sensor => Box::new(node.inbox::<SensorSample>(n, DRAIN_BUFFER, wake)?),
        Stream::Command => Box::new(node.inbox::<CommandSample>(n, DRAIN_BUFFER, wake)?),
        Stream::Reference => Box::new(node.inbox::<ReferenceSample>(n, DRAIN_BUFFER, wake)?),
        Stream::Timing => Box::new(node.inbox::<TimingSample>(n, DRAIN_BUFFER, wake)?),
        Stream::Truth => Box::new(node.inbox::<TruthSample>(n, DRAIN_BUFFER, wake)?),
        Stream::Status => unreachable!("the status stream stays on its host"),
    })
}

/// What the network side hands the import thread.
enum Incoming {
    Frame(Stream, Frame),
    Garbled(Stream, wire::WireError),
}

/// What the Zenoh callbacks tell the main thread about the other gateways.
enum PeerEvent {
    /// A host's side is attached, with the fingerprint of the plan it resolved.
    Ready(String, String),
    Gone(String),
    Done(String),
}

/// What the import thread counted.
#[derive(Debug, Clone, Default)]
struct ImportCounts {
    imported: BTreeMap<Stream, u64>,
    backpressure_events: u64,
}

/// What the import thread tells the main thread.
enum ImportNews {
    Attached,
    Ended(ImportCounts),
    Failed(GatewayError, ImportCounts),
}

/// The other hosts this gateway exchanges streams with: every host with something crossing,
/// seen from the hub; the hub, seen from any other host.
fn peers<'a>(
    plan: &Plan,
    layout: &'a HostLayout,
    host: &Host,
    opts: &GatewayOptions,
) -> Vec<&'a Host> {
    if layout.is_hub(host) {
        layout
            .hosts()
            .iter()
            .filter(|h| h.name != host.name)
            .filter(|h| {
                let c = plan.crossings(h, opts.logger, opts.viewer);
                !c.exports.is_empty() || !c.imports.is_empty()
            })
            .collect()
    } else {
        vec![layout.hub()]
    }
}

/// Runs the gateway of `opts.host` until the loop has ended on every host, or fails.
pub fn run(
    plan: &Plan,
    opts: &GatewayOptions,
    stop: &StopFlag,
) -> Result<GatewayReport, GatewayError> {
    let layout = plan.config.hosts.as_ref().ok_or_else(|| {
        GatewayError::Setup(
            "the loop has no [hosts.<name>] layout: a loop on one host needs no gateway".into(),
        )
    })?;
    let host = layout
        .host(&opts.host)
        .map_err(|e| GatewayError::Setup(e.to_string()))?;
    let crossings = plan.crossings(host, opts.logger, opts.viewer);
    if crossings.exports.is_empty() && crossings.imports.is_empty() {
        return Err(GatewayError::Setup(format!(
            "no stream of loop `{}` crosses at host `{}`: it needs no gateway",
            plan.settings().name,
            host.name
        )));
    }
    let keys = Keys::new(&plan.settings().name);
    let link = Link::open(layout, host, &keys, &crossings)?;
    let mut peers = PeerState::new(&peers(plan, layout, host, opts), &plan.fingerprint());
    let attach_by = Instant::now() + Duration::from_secs_f64(layout.gateway.attach_timeout_s);
    let node = LoopNode::join(&plan.settings().name, Role::Gateway)?
        .retaining(plan.settings().retention());
    let (news_tx, news) = channel::unbounded::<ImportNews>();
    let (abort_tx, abort_rx) = channel::bounded::<EndFault>(1);
    let importer = Importer {
        plan: ImportPlan {
            loop_name: plan.settings().name.clone(),
            retention: plan.settings().retention(),
            streams: crossings
                .imports
                .iter()
                .map(|&(s, n)| {
                    let from = layout.host_of(s.producer()).name.clone();
                    (s, n, plan.layouts.of(s).len(), from)
                })
                .collect(),
            // The hub's processes wait at the clock master's barrier; elsewhere the gateway
            // waits for them before it says its host is ready.
            wait_for_consumers: !layout.is_hub(host),
            attach_by,
        },
        incoming: link.incoming.clone(),
        abort: abort_rx,
        news: news_tx,
    };
    let attached = attach(
        &Attaching {
            plan,
            exports: &crossings.exports,
            layout,
            host,
            node: &node,
            link: &link,
            keys: &keys,
            importer: &importer,
            news: &news,
            attach_by,
            stop,
        },
        &mut peers,
    )?;
    let mut sources = attached.sources;
    let mut report = GatewayReport {
        host: host.name.to_string(),
        endpoint: host.endpoint.to_string(),
        ..Default::default()
    };
    let outcome = forward(
        &mut Forwarding {
            sources: &mut sources,
            publishers: &link.publishers,
            session: &link.session,
            keys: &keys,
            host,
            layout,
            peers: &mut peers,
            peer_events: &link.peer_events,
            news: &news,
            imports_ended: crossings.imports.is_empty(),
            report: &mut report,
            put_ns: Distribution::default(),
            stop,
        },
        &node,
    );
    if let Err(GatewayError::LinkLost { host, .. }) = &outcome
        && let Ok(host) = HostName::new(host)
    {
        // The streams arriving here end saying why, so that this host's recordings are
        // complete up to the fault.
        let _ = abort_tx.try_send(EndFault::LinkLost { host });
    }
    drop(abort_tx);
    if let Some(thread) = attached.import_thread {
        let _ = thread.join();
    }
    let mut outcome = outcome;
    while let Ok(n) = news.try_recv() {
        match n {
            ImportNews::Ended(counts) => take_imports(&mut report, counts),
            ImportNews::Failed(e, counts) => {
                take_imports(&mut report, counts);
                if outcome.is_ok() {
                    outcome = Err(e);
                }
            }
            ImportNews::Attached => {}
        }
    }
    let _ = link.session.close().wait();
    outcome.map(|()| report)
}

/// The host's Zenoh session and what it declared: a subscriber per stream arriving here (into
/// `incoming`), the other gateways' `ready` tokens and `done` messages (into `peer_events`), a
/// publisher per stream leaving.
struct Link {
    session: zenoh::Session,
    publishers: BTreeMap<Stream, zenoh::pubsub::Publisher<'static>>,
    incoming: Receiver<Incoming>,
    peer_events: Receiver<PeerEvent>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Link {
    fn open(
        layout: &HostLayout,
        host: &Host,
        keys: &Keys,
        crossings: &hil_plan::hosts::Crossings,
    ) -> Result<Link, GatewayError> {
        let config = link::config(layout, host, keys.loop_name())?;
        let session = zenoh::open(config).wait().map_err(|e| GatewayError::Open {
            host: host.name.to_string(),
            endpoint: host.endpoint.to_string(),
            detail: if layout.is_hub(host) {
                e.to_string()
            } else {
                format!(
                    "{e} (is the gateway of host `{}` listening at {}?)",
                    layout.hub().name,
                    layout.hub().endpoint
                )
            },
        })?;
        // Subscriptions first, so that nothing a peer sends once it sees this host ready is
        // missed.
        let (incoming_tx, incoming) = channel::bounded::<Incoming>(IN_FLIGHT);
        let mut subscribers = Vec::new();
        for &(stream, _) in &crossings.imports {
            let tx = incoming_tx.clone();
            subscribers.push(
                session
                    .declare_subscriber(keys.stream(stream))
                    .callback(move |sample| {
                        let item = match wire::decode(&sample.payload().to_bytes()) {
                            Ok(frame) => Incoming::Frame(stream, frame),
                            Err(e) => Incoming::Garbled(stream, e),
                        };
                        // Blocks while the host's consumers are behind: backpressure reaches
                        // the sender through the link instead of a drop here.
                        let _ = tx.send(item);
                    })
                    .wait()
                    .map_err(zenoh_err)?,
            );
        }
        let (peer_tx, peer_events) = channel::unbounded::<PeerEvent>();
        let (ready_keys, ready_tx) = (keys.clone(), peer_tx.clone());
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(keys.all_ready())
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    if let Some(h) = ready_keys.host_in(key) {
                        let fingerprint = ready_keys.fingerprint_in(key).unwrap_or("");
                        let _ = ready_tx.send(match sample.kind() {
                            SampleKind::Put => {
                                PeerEvent::Ready(h.to_string(), fingerprint.to_string())
                            }
                            SampleKind::Delete => PeerEvent::Gone(h.to_string()),
                        });
                    }
                })
                .wait()
                .map_err(zenoh_err)?,
        );
        let done_keys = keys.clone();
        subscribers.push(
            session
                .declare_subscriber(keys.all_done())
                .callback(move |sample| {
                    if let Some(h) = done_keys.host_in(sample.key_expr().as_str()) {
                        let _ = peer_tx.send(PeerEvent::Done(h.to_string()));
                    }
                })
                .wait()
                .map_err(zenoh_err)?,
        );
        let mut publishers = BTreeMap::new();
        for &stream in &crossings.exports {
            publishers.insert(
                stream,
                session
                    .declare_publisher(keys.stream(stream))
                    .congestion_control(CongestionControl::Block)
                    .priority(Priority::RealTime)
                    .express(true)
                    .wait()
                    .map_err(zenoh_err)?,
            );
        }
        Ok(Link {
            session,
            publishers,
            incoming,
            peer_events,
            _subscribers: subscribers,
        })
    }
}

/// What the import thread is started with.
struct Importer {
    plan: ImportPlan,
    incoming: Receiver<Incoming>,
    abort: Receiver<EndFault>,
    news: Sender<ImportNews>,
}

impl Importer {
    fn start(&self) -> Result<std::thread::JoinHandle<()>, GatewayError> {
        let plan = self.plan.clone();
        let (incoming, abort, news) =
            (self.incoming.clone(), self.abort.clone(), self.news.clone());
        std::thread::Builder::new()
            .name("hil-gateway-import".into())
            .spawn(move || {
                let mut counts = ImportCounts::default();
                let outcome = import(&plan, &incoming, &abort, &news, &mut counts);
                let _ = news.send(match outcome {
                    Ok(()) => ImportNews::Ended(counts),
                    Err(e) => ImportNews::Failed(e, counts),
                });
            })
            .map_err(|e| GatewayError::Setup(format!("cannot start the import thread: {e}")))
    }
}

struct Attaching<'a> {
    plan: &'a Plan,
    exports: &'a [Stream],
    layout: &'a HostLayout,
    host: &'a Host,
    node: &'a LoopNode,
    link: &'a Link,
    keys: &'a Keys,
    importer: &'a Importer,
    news: &'a Receiver<ImportNews>,
    attach_by: Instant,
    stop: &'a StopFlag,
}

/// This host's side of the loop, attached.
struct Attached {
    sources: Vec<(Stream, Box<dyn Source>, bool)>,
    import_thread: Option<std::thread::JoinHandle<()>>,
    _ready: zenoh::liveliness::LivelinessToken,
}

/// The start barrier across hosts. The hub attaches its ports once every other host is
/// ready; any other host attaches at once and is ready when its processes are.
fn attach(a: &Attaching<'_>, peers: &mut PeerState) -> Result<Attached, GatewayError> {
    let hub = a.layout.is_hub(a.host);
    let imports = !a.importer.plan.streams.is_empty();
    if hub && let Err(e) = peers.await_ready(&a.link.peer_events, a.attach_by, a.stop, a.layout) {
        if matches!(e, GatewayError::Setup(_)) {
            // Another plan: the hub's token names its own, so that the other host refuses too
            // instead of waiting for a hub that will not come.
            let _token = a
                .link
                .session
                .liveliness()
                .declare_token(a.keys.ready(a.host.name.as_str(), &a.plan.fingerprint()))
                .wait();
            std::thread::sleep(Duration::from_millis(500));
        }
        return Err(e);
    }
    let import_thread = if imports {
        Some(a.importer.start()?)
    } else {
        None
    };
    let mut sources: Vec<(Stream, Box<dyn Source>, bool)> = Vec::new();
    for &stream in a.exports {
        let signals = a.plan.layouts.of(stream).len();
        sources.push((stream, source(a.node, stream, signals)?, false));
    }
    // Every stream leaving this host has its producer attached, every stream arriving its
    // consumers: this host's side of the loop is in place.
    let mut imports_attached = !imports;
    loop {
        while let Ok(n) = a.news.try_recv() {
            match n {
                ImportNews::Attached => imports_attached = true,
                ImportNews::Failed(e, _) => return Err(e),
                ImportNews::Ended(_) => {}
            }
        }
        let producers = sources.iter().all(|(_, s, _)| s.publishers() > 0);
        if imports_attached && (producers || hub) {
            break;
        }
        if a.stop.is_set() {
            return Err(GatewayError::Stopped);
        }
        if Instant::now() > a.attach_by {
            let missing: Vec<&str> = sources
                .iter()
                .filter(|(_, s, _)| s.publishers() == 0)
                .map(|(stream, _, _)| stream.name())
                .collect();
            return Err(GatewayError::Attach(format!(
                "the processes of host `{}` did not attach within {:.0} s{}",
                a.host.name,
                a.layout.gateway.attach_timeout_s,
                if missing.is_empty() {
                    " (consumers of the streams from other hosts)".to_string()
                } else {
                    format!(" (no producer of {})", missing.join(", "))
                }
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let ready = a
        .link
        .session
        .liveliness()
        .declare_token(a.keys.ready(a.host.name.as_str(), &a.plan.fingerprint()))
        .wait()
        .map_err(zenoh_err)?;
    if !hub {
        peers.await_ready(&a.link.peer_events, a.attach_by, a.stop, a.layout)?;
    }
    Ok(Attached {
        sources,
        import_thread,
        _ready: ready,
    })
}

#[derive(Clone)]
struct ImportPlan {
    loop_name: String,
    retention: hil_contract::sizing::Retention,
    /// Stream, its consumers on this host, its signals, the host it comes from.
    streams: Vec<(Stream, usize, usize, HostName)>,
    wait_for_consumers: bool,
    attach_by: Instant,
}

/// The import thread: publishes every sample from the network on this host's service, in
/// order, checked. It owns its node and ports (iceoryx2 ports stay on the thread that made
/// them).
fn import(
    plan: &ImportPlan,
    incoming: &Receiver<Incoming>,
    abort: &Receiver<EndFault>,
    news: &Sender<ImportNews>,
    counts: &mut ImportCounts,
) -> Result<(), GatewayError> {
    let node = LoopNode::join(&plan.loop_name, Role::Gateway)?.retaining(plan.retention);
    let mut lanes = Vec::new();
    for (stream, consumers, signals, from) in &plan.streams {
        lanes.push(ImportLane {
            stream: *stream,
            port: port(&node, *stream)?,
            consumers: *consumers,
            signals: *signals,
            from: from.clone(),
            next: 0,
            ended: false,
        });
    }
    if plan.wait_for_consumers {
        while !lanes.iter().all(|l| l.port.subscribers() >= l.consumers) {
            if Instant::now() > plan.attach_by || !abort.is_empty() {
                let missing: Vec<String> = lanes
                    .iter()
                    .filter(|l| l.port.subscribers() < l.consumers)
                    .map(|l| format!("{}: {}/{}", l.stream, l.port.subscribers(), l.consumers))
                    .collect();
                return Err(GatewayError::Attach(format!(
                    "the consumers on this host did not attach ({} subscribers)",
                    missing.join(", ")
                )));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let _ = news.send(ImportNews::Attached);
    let outcome = import_until_ended(&mut lanes, incoming, abort);
    for lane in &lanes {
        counts.imported.insert(lane.stream, lane.next);
        counts.backpressure_events += lane.port.backpressure_events();
    }
    outcome
}

struct ImportLane {
    stream: Stream,
    port: Box<dyn Port>,
    consumers: usize,
    signals: usize,
    from: HostName,
    next: u64,
    ended: bool,
}

impl ImportLane {
    fn end(&mut self, fault: &EndFault) {
        if !self.ended {
            let _ = self.port.send(Frame::end_with(self.next, 0, fault));
            self.ended = true;
        }
    }
}

fn import_until_ended(
    lanes: &mut [ImportLane],
    incoming: &Receiver<Incoming>,
    abort: &Receiver<EndFault>,
) -> Result<(), GatewayError> {
    while !lanes.iter().all(|l| l.ended) {
        crossbeam::select! {
            recv(incoming) -> item => {
                let (stream, frame) = match item {
                    Ok(Incoming::Frame(stream, frame)) => (stream, frame),
                    Ok(Incoming::Garbled(stream, e)) => {
                        let from = lane_of(lanes, stream).from.clone();
                        for lane in lanes.iter_mut() {
                            lane.end(&EndFault::LinkLost { host: from.clone() });
                        }
                        return Err(GatewayError::Setup(format!(
                            "a malformed {stream} sample from host `{from}` ({e}): is every \
                             host on this build of hil?"
                        )));
                    }
                    // The session closed under the subscriptions.
                    Err(_) => return Ok(()),
                };
                let lane = lane_of(lanes, stream);
                if let Err(fault) = admit(&frame, lane.next, lane.signals, stream, &lane.from) {
                    let host = lane.from.to_string();
                    for lane in lanes.iter_mut() {
                        lane.end(&fault);
                    }
                    return Err(GatewayError::Import { stream, host, fault });
                }
                lane.port.send(frame)?;
                if frame.is_end() {
                    lane.ended = true;
                } else {
                    lane.next += 1;
                }
            }
            recv(abort) -> fault => {
                if let Ok(fault) = fault {
                    for lane in lanes.iter_mut() {
                        lane.end(&fault);
                    }
                }
                return Ok(());
            }
        }
    }
    Ok(())
}

fn lane_of(lanes: &mut [ImportLane], stream: Stream) -> &mut ImportLane {
    lanes
        .iter_mut()
        .find(|l| l.stream == stream)
        .expect("only imported streams are subscribed")
}

/// Whether a sample from the network may be published: the next tick of its stream (or its end
/// marker), of the layout's length, every value finite. A sample ahead of the next tick means
/// samples went missing: the stream ends before the gap, saying which.
fn admit(
    frame: &Frame,
    next: u64,
    signals: usize,
    stream: Stream,
    from: &HostName,
) -> Result<(), EndFault> {
    if !frame.is_end() && frame.tick > next {
        return Err(EndFault::Missed {
            host: from.clone(),
            from: next,
            to: frame.tick,
        });
    }
    frame
        .check(stream, next, Some(signals))
        .map_err(|error| EndFault::Rejected {
            role: Role::Gateway,
            error,
        })
}

/// What the main thread knows of the other gateways.
struct PeerState {
    /// Peer host → (ready, done).
    peers: BTreeMap<String, (bool, bool)>,
    /// This host's plan, which every peer's must be.
    fingerprint: String,
    /// Peers whose token ended before their `done` came, after this host said its own.
    gone_early: BTreeMap<String, Instant>,
}

/// How long a peer gone at the loop's end may take to be heard saying `done`: the two travel
/// apart (a put, and the end of a liveliness token), and the token's end may come first.
const DONE_GRACE: Duration = Duration::from_secs(1);

/// What is wrong with a peer.
#[derive(Debug, PartialEq)]
enum PeerTrouble {
    /// Gone before it said `done`: the link or the host is lost.
    Lost(String),
    /// It resolved another plan of the loop (another file, other flags).
    OtherPlan { host: String, theirs: String },
}

impl PeerState {
    fn new(peers: &[&Host], fingerprint: &str) -> PeerState {
        PeerState {
            peers: peers
                .iter()
                .map(|h| (h.name.to_string(), (false, false)))
                .collect(),
            fingerprint: fingerprint.to_string(),
            gone_early: BTreeMap::new(),
        }
    }

    /// Applies an event once this host's exports have ended (or it has said `done`): a peer
    /// that leaves then has said `done` too, or will be heard saying it within [`DONE_GRACE`]
    /// (see [`PeerState::overdue`]).
    fn apply_after_done(&mut self, event: PeerEvent, now: Instant) -> Result<(), PeerTrouble> {
        match self.apply(event) {
            Err(PeerTrouble::Lost(h)) => {
                self.gone_early.entry(h).or_insert(now);
                Ok(())
            }
            other => other,
        }
    }

    /// Applies an event after this host has said `done`: a peer leaves only once it has heard
    /// that, and this host has every end marker it imports, so a peer gone now has finished —
    /// even if its own `done`, put just before its session closed, never arrives (seen in CI
    /// over QUIC: the token's end came, the put did not).
    fn apply_at_end(&mut self, event: PeerEvent) -> Result<(), PeerTrouble> {
        match event {
            PeerEvent::Gone(h) => {
                if let Some(p) = self.peers.get_mut(&h) {
                    p.1 = true;
                }
                Ok(())
            }
            other => self.apply(other),
        }
    }

    /// A peer gone early that has not said `done` within the grace: lost after all.
    fn overdue(&self, now: Instant) -> Option<PeerTrouble> {
        self.gone_early
            .iter()
            .find(|(h, at)| {
                !self.peers.get(*h).is_some_and(|p| p.1) && now.duration_since(**at) > DONE_GRACE
            })
            .map(|(h, _)| PeerTrouble::Lost(h.clone()))
    }

    /// Applies an event; a peer gone before it said `done` is a lost link.
    fn apply(&mut self, event: PeerEvent) -> Result<(), PeerTrouble> {
        match event {
            PeerEvent::Ready(h, theirs) => {
                if let Some(p) = self.peers.get_mut(&h) {
                    if theirs != self.fingerprint {
                        return Err(PeerTrouble::OtherPlan { host: h, theirs });
                    }
                    p.0 = true;
                }
            }
            PeerEvent::Done(h) => {
                if let Some(p) = self.peers.get_mut(&h) {
                    p.1 = true;
                }
            }
            PeerEvent::Gone(h) => {
                if let Some(&(ready, done)) = self.peers.get(&h)
                    && ready
                    && !done
                {
                    return Err(PeerTrouble::Lost(h));
                }
            }
        }
        Ok(())
    }

    fn all_ready(&self) -> bool {
        self.peers.values().all(|p| p.0)
    }

    fn all_done(&self) -> bool {
        self.peers.values().all(|p| p.1)
    }

    fn await_ready(
        &mut self,
        events: &Receiver<PeerEvent>,
        until: Instant,
        stop: &StopFlag,
        layout: &HostLayout,
    ) -> Result<(), GatewayError> {
        while !self.all_ready() {
            match events.recv_timeout(Duration::from_millis(20)) {
                Ok(event) => {
                    if let Err(trouble) = self.apply(event) {
                        return Err(self.error(trouble, layout, "before the loop started".into()));
                    }
                }
                Err(channel::RecvTimeoutError::Timeout) => {}
                Err(channel::RecvTimeoutError::Disconnected) => {
                    return Err(GatewayError::Zenoh("the session closed".into()));
                }
            }
            if stop.is_set() {
                return Err(GatewayError::Stopped);
            }
            if Instant::now() > until {
                let waiting: Vec<String> = self
                    .peers
                    .iter()
                    .filter(|(_, p)| !p.0)
                    .map(|(h, _)| {
                        let endpoint = layout.host(h).map(|h| h.endpoint.to_string());
                        format!("`{h}` ({})", endpoint.unwrap_or_default())
                    })
                    .collect();
                return Err(GatewayError::Attach(format!(
                    "host {} did not get ready within {:.0} s: start `hil up --host NAME` there",
                    waiting.join(", "),
                    layout.gateway.attach_timeout_s
                )));
            }
        }
        Ok(())
    }
}

impl PeerState {
    fn error(&self, trouble: PeerTrouble, layout: &HostLayout, when: String) -> GatewayError {
        match trouble {
            PeerTrouble::Lost(h) => lost(layout, &h, when),
            PeerTrouble::OtherPlan { host, theirs } => GatewayError::Setup(format!(
                "host `{host}` resolved another plan of this loop (fingerprint {theirs}, this \
                 host's {}): start every host with the same file and flags",
                self.fingerprint
            )),
        }
    }
}

fn lost(layout: &HostLayout, host: &str, when: String) -> GatewayError {
    GatewayError::LinkLost {
        host: host.to_string(),
        endpoint: layout
            .host(host)
            .map(|h| h.endpoint.to_string())
            .unwrap_or_default(),
        when,
    }
}

struct Forwarding<'a> {
    sources: &'a mut Vec<(Stream, Box<dyn Source>, bool)>,
    publishers: &'a BTreeMap<Stream, zenoh::pubsub::Publisher<'static>>,
    session: &'a zenoh::Session,
    keys: &'a Keys,
    host: &'a Host,
    layout: &'a HostLayout,
    peers: &'a mut PeerState,
    peer_events: &'a Receiver<PeerEvent>,
    news: &'a Receiver<ImportNews>,
    imports_ended: bool,
    report: &'a mut GatewayReport,
    put_ns: Distribution,
    stop: &'a StopFlag,
}

/// The main thread's loop: sends every sample of the streams leaving this host, watches the
/// peers and the import thread, and closes when the loop has ended everywhere.
fn forward(f: &mut Forwarding<'_>, node: &LoopNode) -> Result<(), GatewayError> {
    let mut bytes = Vec::with_capacity(wire::MAX_ENCODED);
    let mut liveness = LivenessWatch::new(node.loop_name());
    // The stream whose samples wake this thread: the critical path's, when it leaves here.
    let primary = f
        .sources
        .iter()
        .position(|(s, _, _)| *s == Stream::Sensor)
        .or_else(|| f.sources.iter().position(|(s, _, _)| *s == Stream::Command));
    let mut done_sent = false;
    let mut last_forwarded: BTreeMap<Stream, u64> = BTreeMap::new();
    loop {
        let mut taken = 0usize;
        if let Some(i) = primary
            && !f.sources[i].2
        {
            let until = now_ns() + 1_000_000;
            if let Some(frame) = f.sources[i].1.wait_next(until, f.stop)? {
                taken += 1;
                f.send(i, &frame, &mut bytes)?;
                last_forwarded.insert(f.sources[i].0, frame.tick);
            }
        }
        taken += f.drain(&mut bytes, &mut last_forwarded)?;
        let now = Instant::now();
        let mut trouble = None;
        // Once this host's exports have ended, a peer may be done before this host has heard
        // its own imports end: the import thread's news and the peer's leaving travel apart
        // (seen in CI: the peer's token ended before the news of its end markers came).
        let exports_ended = f.sources.iter().all(|s| s.2);
        while let Ok(event) = f.peer_events.try_recv() {
            let applied = if done_sent {
                f.peers.apply_at_end(event)
            } else if exports_ended {
                f.peers.apply_after_done(event, now)
            } else {
                f.peers.apply(event)
            };
            if let Err(t) = applied {
                trouble = Some(t);
                break;
            }
        }
        if let Some(trouble) = trouble.or_else(|| f.peers.overdue(now)) {
            let when = match last_forwarded.iter().next_back() {
                Some((stream, tick)) => format!("after {stream} tick {tick}"),
                None => "before the first sample".to_string(),
            };
            return Err(f.peers.error(trouble, f.layout, when));
        }
        while let Ok(n) = f.news.try_recv() {
            match n {
                ImportNews::Ended(counts) => {
                    f.imports_ended = true;
                    take_imports(f.report, counts);
                }
                ImportNews::Failed(e, counts) => {
                    take_imports(f.report, counts);
                    return Err(e);
                }
                ImportNews::Attached => {}
            }
        }
        if taken == 0
            && f.sources.iter().any(|s| !s.2)
            && let Some(lost) = liveness.lost_peer(|| {
                f.sources
                    .iter()
                    .find(|(_, s, ended)| !ended && s.producer_left())
                    .map(|(stream, _, _)| *stream)
            })
        {
            // A producer that sent its end marker and left between the drain above and this
            // look is not lost: the marker waits in the buffer (seen once in CI).
            f.drain(&mut bytes, &mut last_forwarded)?;
            let ended_after_all = match &lost {
                LostPeer::Left { stream } => {
                    f.sources.iter().any(|(s, _, ended)| s == stream && *ended)
                }
                LostPeer::Died(_) => false,
            };
            if !ended_after_all {
                f.end_exports_for(&lost, &mut bytes)?;
            }
        }
        let exports_ended = f.sources.iter().all(|s| s.2);
        if exports_ended && f.imports_ended && !done_sent {
            f.session
                .put(f.keys.done(f.host.name.as_str()), Vec::<u8>::new())
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .wait()
                .map_err(zenoh_err)?;
            done_sent = true;
        }
        if done_sent && f.peers.all_done() {
            f.report.put_ns = f.put_ns.percentiles();
            return Ok(());
        }
        if f.stop.is_set() && !done_sent {
            return Err(GatewayError::Stopped);
        }
        if primary.is_none() || exports_ended {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

impl Forwarding<'_> {
    /// Forwards every sample waiting on this host's streams; returns how many.
    fn drain(
        &mut self,
        bytes: &mut Vec<u8>,
        last_forwarded: &mut BTreeMap<Stream, u64>,
    ) -> Result<usize, GatewayError> {
        let mut taken = 0;
        for i in 0..self.sources.len() {
            while !self.sources[i].2
                && let Some(frame) = self.sources[i].1.try_next()?
            {
                taken += 1;
                self.send(i, &frame, bytes)?;
                last_forwarded.insert(self.sources[i].0, frame.tick);
            }
        }
        Ok(taken)
    }

    fn send(&mut self, i: usize, frame: &Frame, bytes: &mut Vec<u8>) -> Result<(), GatewayError> {
        let stream = self.sources[i].0;
        wire::encode(frame, bytes);
        let start = now_ns();
        self.publishers[&stream]
            .put(bytes.as_slice())
            .wait()
            .map_err(zenoh_err)?;
        let waited = now_ns().saturating_sub(start);
        self.put_ns.record(waited);
        if waited >= BLOCKED_PUT_NS {
            self.report.blocked_puts += 1;
        }
        if frame.is_end() {
            self.sources[i].2 = true;
        } else {
            *self.report.forwarded.entry(stream).or_default() += 1;
        }
        Ok(())
    }

    /// A producer on this host is gone: its streams end on the other hosts, saying so.
    fn end_exports_for(
        &mut self,
        lost: &LostPeer,
        bytes: &mut Vec<u8>,
    ) -> Result<(), GatewayError> {
        let role = match lost {
            LostPeer::Died(dead) => [
                Role::Plant,
                Role::Controller,
                Role::ReferenceGenerator,
                Role::Logger,
                Role::Viewer,
            ]
            .into_iter()
            .find(|r| r.node_name() == dead.role),
            LostPeer::Left { stream } => Some(stream.producer()),
        };
        let Some(role) = role else { return Ok(()) };
        let fault = EndFault::ProducerLost {
            host: self.host.name.clone(),
            role,
        };
        eprintln!(
            "hil-gateway: {lost} on host `{}`; ending its streams on the other hosts",
            self.host.name
        );
        for i in 0..self.sources.len() {
            let (stream, _, ended) = &self.sources[i];
            if *ended || stream.producer() != role {
                continue;
            }
            let next = *self.report.forwarded.get(stream).unwrap_or(&0);
            self.send(i, &Frame::end_with(next, 0, &fault), bytes)?;
        }
        Ok(())
    }
}

/// The report of the process, for `hil up`'s summary.
pub fn process_report(report: &GatewayReport) -> hil_runtime::report::ProcessReport {
    let mut r = hil_runtime::report::ProcessReport::new(
        Role::Gateway,
        hil_runtime::report::Details::Gateway(Box::new(report.clone())),
    );
    r.published = report.imported.clone();
    r.received = report.forwarded.clone();
    r.backpressure_events = report.backpressure_events;
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desk() -> HostName {
        HostName::new("desk").unwrap()
    }

    #[test]
    fn a_sample_ahead_of_the_next_tick_ends_the_stream_naming_the_ticks_that_never_came() {
        let next = 1200;
        assert_eq!(
            admit(
                &Frame::new(1200, 0, &[1.0]),
                next,
                1,
                Stream::Sensor,
                &desk()
            ),
            Ok(())
        );
        assert_eq!(
            admit(
                &Frame::new(1450, 0, &[1.0]),
                next,
                1,
                Stream::Sensor,
                &desk()
            ),
            Err(EndFault::Missed {
                host: desk(),
                from: 1200,
                to: 1450
            })
        );
        // Behind, wrong length, not finite: refused as the contract refuses any sample.
        for (frame, signals) in [
            (Frame::new(1199, 0, &[1.0]), 1),
            (Frame::new(1200, 0, &[1.0, 2.0]), 1),
            (Frame::new(1200, 0, &[f64::NAN]), 1),
        ] {
            assert!(matches!(
                admit(&frame, next, signals, Stream::Sensor, &desk()),
                Err(EndFault::Rejected {
                    role: Role::Gateway,
                    ..
                })
            ));
        }
        // An end marker carries the count of samples, whatever its tick.
        assert_eq!(
            admit(&Frame::end(1200, 0), next, 1, Stream::Sensor, &desk()),
            Ok(())
        );
    }

    fn peers() -> PeerState {
        PeerState {
            peers: BTreeMap::from([("desk".to_string(), (false, false))]),
            fingerprint: "00ff".into(),
            gone_early: BTreeMap::new(),
        }
    }

    #[test]
    fn at_the_end_a_peer_may_leave_before_its_done_is_heard_but_not_for_long() {
        let start = Instant::now();
        let mut p = peers();
        p.apply(PeerEvent::Ready("desk".into(), "00ff".into()))
            .unwrap();
        assert_eq!(
            p.apply_after_done(PeerEvent::Gone("desk".into()), start),
            Ok(())
        );
        assert_eq!(p.overdue(start + Duration::from_millis(100)), None);
        p.apply_after_done(
            PeerEvent::Done("desk".into()),
            start + Duration::from_millis(5),
        )
        .unwrap();
        assert!(p.all_done());
        assert_eq!(p.overdue(start + 2 * DONE_GRACE), None);

        let mut p = peers();
        p.apply(PeerEvent::Ready("desk".into(), "00ff".into()))
            .unwrap();
        p.apply_after_done(PeerEvent::Gone("desk".into()), start)
            .unwrap();
        assert_eq!(
            p.overdue(start + 2 * DONE_GRACE),
            Some(PeerTrouble::Lost("desk".into()))
        );
    }

    /// After this host's `done`, a peer that leaves has finished, its own `done` heard or not;
    /// before it, the grace above still applies.
    #[test]
    fn after_this_hosts_done_a_peer_that_leaves_has_finished() {
        let mut p = peers();
        p.apply(PeerEvent::Ready("desk".into(), "00ff".into()))
            .unwrap();
        assert!(!p.all_done());
        assert_eq!(p.apply_at_end(PeerEvent::Gone("desk".into())), Ok(()));
        assert!(p.all_done());
        assert_eq!(p.overdue(Instant::now() + 2 * DONE_GRACE), None);
        // A peer of another plan is still refused then.
        let mut p = peers();
        assert!(
            p.apply_at_end(PeerEvent::Ready("desk".into(), "abcd".into()))
                .is_err()
        );
    }

    #[test]
    fn a_peer_gone_before_it_said_done_is_a_lost_link_and_after_it_is_not() {
        let mut p = peers();
        // Gone before it was ever ready: not yet a peer of the running loop.
        assert_eq!(p.apply(PeerEvent::Gone("desk".into())), Ok(()));
        assert_eq!(
            p.apply(PeerEvent::Ready("desk".into(), "00ff".into())),
            Ok(())
        );
        assert!(p.all_ready() && !p.all_done());
        assert_eq!(
            p.apply(PeerEvent::Gone("desk".into())),
            Err(PeerTrouble::Lost("desk".into()))
        );
        let mut p = peers();
        p.apply(PeerEvent::Ready("desk".into(), "00ff".into()))
            .unwrap();
        p.apply(PeerEvent::Done("desk".into())).unwrap();
        assert_eq!(p.apply(PeerEvent::Gone("desk".into())), Ok(()));
        assert!(p.all_done());
        // A peer of another plan is refused before it counts as ready.
        let mut p = peers();
        assert_eq!(
            p.apply(PeerEvent::Ready("desk".into(), "abcd".into())),
            Err(PeerTrouble::OtherPlan {
                host: "desk".into(),
                theirs: "abcd".into()
            })
        );
        assert!(!p.all_ready());
        // Another loop's or an unknown host's events change nothing.
        let mut p = peers();
        p.apply(PeerEvent::Ready("lab".into(), "00ff".into()))
            .unwrap();
        assert!(!p.all_ready());
    }
}
