//! The reference generator's place: [`ReferenceNode::next`] offers tick k once the loop lets
//! reference k be published, [`ReferenceNode::send`] publishes it.
//!
//! As the built-in generator, the node runs ahead of the loop by the lookahead (`[loop]
//! reference_lookahead_s`), so that the controller never waits for the reference: tick k is
//! offered once sensor k − lookahead has been seen, and between batches the node rests
//! instead of waking on every tick. A program that reacts to the plant (an experiment that
//! waits for the axis to settle) reads the latest sensor sample seen in the tick
//! ([`ReferenceTick::sensor`]): tick k − lookahead or later.

use std::path::Path;
use std::time::Duration;

use hil_contract::parameters::ParameterOwner;
use hil_contract::sizing::DRAIN_BUFFER;
use hil_contract::{Frame, ReferenceSample, Role, SensorSample, Stream};
use hil_plan::Plan;
use hil_runtime::report::ProgressReports;
use hil_runtime::step::ProcessParameters;
use hil_transport::parameters::{self, ChangePublisher, RequestSubscriber};
use hil_transport::stop::StopFlag;
use hil_transport::{Inbox, IpcError, LivenessWatch, LoopNode};

use crate::own_stream::{self, OwnStream};
use crate::{Counts, LoopInfo, NodeError, Options, Started, load_plan};

/// How long the node rests when the loop has not let it publish further: the lookahead
/// covers this many times over, and waking more often would only take the critical path's
/// core (the built-in generator rests as long).
const REST: Duration = Duration::from_millis(2);

/// Tick k, which the program answers with reference k.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceTick {
    pub k: u64,
    /// Loop time of tick k: k·dt.
    pub time_s: f64,
    sensor: Frame,
}

impl ReferenceTick {
    /// The latest sensor sample the node has seen, in the order of [`LoopInfo::sensor`].
    pub fn sensor(&self) -> &[f64] {
        self.sensor.values()
    }

    /// The tick of that sensor sample.
    pub fn sensor_tick(&self) -> u64 {
        self.sensor.tick
    }
}

/// A process in the reference generator's place. The ports drop before the node.
pub struct ReferenceNode {
    sensors: Inbox<SensorSample>,
    references: OwnStream<ReferenceSample>,
    requests: RequestSubscriber,
    changes: ChangePublisher,
    node: LoopNode,
    info: LoopInfo,
    parameters: ProcessParameters,
    stop: StopFlag,
    dt_ns: u64,
    lookahead: u64,
    attach_timeout: Duration,
    peer_timeout: Duration,
    /// The latest sensor sample seen; `None` before sensor 0.
    latest: Option<Frame>,
    /// The tick offered last and not yet answered.
    offered: Option<u64>,
    counts: Counts,
}

impl ReferenceNode {
    /// The node of a process `hil up` started, from the environment ([`crate::env`]).
    pub fn from_env() -> Result<ReferenceNode, NodeError> {
        let started = Started::read(Role::ReferenceGenerator)?;
        let options = Options {
            report: started.report,
            ..Options::default()
        };
        ReferenceNode::open_with(&started.config, options)
    }

    /// The node of a process started by hand, in the loop of `loop_file`.
    pub fn open(loop_file: &Path) -> Result<ReferenceNode, NodeError> {
        ReferenceNode::open_with(loop_file, Options::default())
    }

    pub fn open_with(loop_file: &Path, options: Options) -> Result<ReferenceNode, NodeError> {
        ReferenceNode::join(&load_plan(loop_file)?, options)
    }

    /// The node in the reference generator's place of `plan`'s loop, its subscriber opened
    /// before its publisher (the clock master's start barrier counts them).
    pub fn join(plan: &Plan, options: Options) -> Result<ReferenceNode, NodeError> {
        let settings = plan.settings();
        let node = LoopNode::join(&settings.name, Role::ReferenceGenerator)?
            .retaining(settings.retention());
        // Only the latest sensor sample matters here, but every one is taken out of the
        // buffer: a full buffer would hold the plant back.
        let sensors =
            node.inbox::<SensorSample>(Some(plan.layouts.sensor.len()), DRAIN_BUFFER, false)?;
        let references = OwnStream::new(
            node.outbox::<ReferenceSample>(false)?,
            ProgressReports::new(&node, Stream::Reference)?,
            Role::ReferenceGenerator,
            settings.dt_ns(),
        );
        let requests = node.parameter_requests_in()?;
        let changes = node.parameter_changes_out()?;
        Ok(ReferenceNode {
            sensors,
            references,
            requests,
            changes,
            info: LoopInfo::of_plan(plan, Role::ReferenceGenerator),
            parameters: ProcessParameters::new(
                plan,
                ParameterOwner::ReferenceGenerator,
                "hil-node",
            ),
            stop: StopFlag::install().map_err(NodeError::Signals)?,
            dt_ns: settings.dt_ns(),
            lookahead: settings.reference_lookahead_ticks(),
            attach_timeout: options
                .attach_timeout
                .max(Duration::from_secs_f64(plan.attach_timeout_s(0.0))),
            peer_timeout: hil_transport::WaitPolicy::default().peer_timeout,
            latest: None,
            offered: None,
            counts: Counts::to(options.report),
            node,
        })
    }

    pub fn info(&self) -> &LoopInfo {
        &self.info
    }

    /// The next tick to publish the reference of, once the loop lets it be published; `None`
    /// when the loop has ended (or this process was asked to stop). A tick offered is
    /// offered again until it is answered.
    // Not `Iterator::next`: a tick can fail, and the end of the loop is not an error.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Result<Option<ReferenceTick>, NodeError> {
        let mut watch = LivenessWatch::new(self.node.loop_name());
        let mut silent_since = std::time::Instant::now();
        loop {
            if self.references.closed() {
                return Ok(None);
            }
            let seen = self.sensors.received();
            match self.drain() {
                Ok(true) => {}
                Ok(false) => return Ok(None),
                Err(e) => return Err(self.end_on_fault(e)),
            }
            if self.sensors.received() > seen {
                silent_since = std::time::Instant::now();
            }
            let k = self.references.sent();
            if let Some(sensor) = self.latest
                && k <= sensor.tick + self.lookahead
            {
                self.apply_parameters(k)?;
                self.offered = Some(k);
                return Ok(Some(ReferenceTick {
                    k,
                    time_s: (k * self.dt_ns) as f64 * 1e-9,
                    sensor,
                }));
            }
            if self.stop.is_set() {
                // A stop asked of this process: the clock master ends the loop, not this side.
                self.references.leave();
                return Ok(None);
            }
            let timeout = if self.latest.is_none() {
                self.attach_timeout
            } else {
                self.peer_timeout
            };
            if silent_since.elapsed() > timeout {
                let silent = IpcError::PeerSilent {
                    stream: Stream::Sensor,
                    tick: self.sensors.next_tick(),
                    waited_s: silent_since.elapsed().as_secs_f64(),
                    producer: "plant",
                };
                return Err(self.end_on_fault(silent));
            }
            if let Some(lost) = self.sensors.lost_producer(&mut watch, "plant") {
                // What the plant sent before it went (its end marker) is read first.
                let before = self.sensors.received();
                match self.drain() {
                    Ok(false) => return Ok(None),
                    Ok(true) if self.sensors.received() > before => continue,
                    Ok(true) => return Err(self.end_on_fault(lost)),
                    Err(e) => return Err(self.end_on_fault(e)),
                }
            }
            std::thread::sleep(REST);
        }
    }

    /// Takes every sensor sample that is there; `false` when the plant's end marker came
    /// (the reference stream is then ended too).
    fn drain(&mut self) -> Result<bool, IpcError> {
        while let Some(frame) = self.sensors.try_next()? {
            if frame.is_end() {
                self.end()?;
                return Ok(false);
            }
            self.latest = Some(frame);
        }
        Ok(true)
    }

    /// `hil set` requests answered, the changes due at tick k made and published before
    /// reference k (a recorder that has the reference has the change).
    fn apply_parameters(&mut self, tick: u64) -> Result<(), NodeError> {
        if self.offered == Some(tick) {
            return Ok(());
        }
        while let Some(request) = parameters::receive(&self.requests)? {
            if let Some(refused) = self.parameters.request(request, tick) {
                parameters::send(&self.changes, refused)?;
            }
        }
        for change in self.parameters.apply(tick) {
            parameters::send(&self.changes, change)?;
        }
        Ok(())
    }

    /// The value of parameter `index` of [`LoopInfo::parameters`] at the tick `next` offered
    /// last; `None` for an index the loop file does not declare.
    pub fn parameter(&self, index: usize) -> Option<f64> {
        self.parameters.values().get(index).copied()
    }

    /// Reference k: `reference` holds the loop's reference signals in the order of
    /// [`LoopInfo::reference`]. A reference for another tick than the one offered, or with a
    /// value that is not finite, is the loop's to refuse: the controller ends the loop saying
    /// which tick and signal, and the recording keeps everything before it.
    pub fn send(&mut self, tick: u64, reference: &[f64]) -> Result<(), NodeError> {
        if reference.len() != self.info.reference.len() {
            return Err(NodeError::Length {
                what: "reference",
                tick,
                got: reference.len(),
                expected: self.info.reference.len(),
            });
        }
        self.references.send(tick, reference)?;
        self.offered = None;
        Ok(())
    }

    /// References published so far (end marker not counted).
    pub fn sent(&self) -> u64 {
        self.references.sent()
    }

    /// Ends the reference stream as the loop's end asks. The end marker carries the number
    /// of references published, which runs ahead of the loop's length by up to the lookahead.
    fn end(&mut self) -> Result<(), IpcError> {
        let n = self.references.sent();
        self.references.end(n)
    }

    /// A broken sample or a lost plant: the stream ends with the fault in its end marker when
    /// it is one, so that the recording says why; then the error.
    fn end_on_fault(&mut self, error: IpcError) -> NodeError {
        let n = self.references.sent();
        self.references.end_on_fault(error, n).into()
    }

    /// Writes the process's counts for the loop's summary, when a place was given; once.
    pub fn finish(mut self) -> Result<(), NodeError> {
        self.write_report()
    }

    fn write_report(&mut self) -> Result<(), NodeError> {
        self.counts.write(
            Role::ReferenceGenerator,
            (Stream::Reference, self.references.sent()),
            &[(Stream::Sensor, self.sensors.received())],
            self.references.backpressure_events(),
        )
    }
}

impl Drop for ReferenceNode {
    /// A program that just returns is counted; its reference stream then ends early, saying
    /// so ([`OwnStream`]).
    fn drop(&mut self) {
        if self.references.end_early() {
            own_stream::linger(&mut self.sensors);
        }
        if let Err(e) = self.write_report() {
            eprintln!("hil-node: {e}");
        }
    }
}
