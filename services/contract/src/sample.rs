//! Fixed-size `#[repr(C)]` samples exchanged through iceoryx2 shared memory.
//!
//! Invariants every producer keeps and every consumer checks ([`Frame::check`]):
//! - a stream carries tick k exactly once, in increasing order, starting at 0;
//! - `time_ns` is the tick's time of validity `k · dt`, never a wall clock, so that lockstep
//!   runs are bit-identical;
//! - `values[..len]` are finite; the rest are zero;
//! - a command names the sensor tick it answers in `tick`;
//! - the last sample of a stream carries [`Frame::END`] and no values; its tick is the number
//!   of ticks the stream carried.
//!
//! The contract version is part of every iceoryx2 type name: a peer built from another version
//! fails to open the service with `IncompatibleTypes` instead of misreading bytes.

use iceoryx2::prelude::ZeroCopySend;

/// Bumped whenever the layout of a sample changes.
pub const CONTRACT_VERSION: u32 = 1;

/// Room for signals in one sample. Fixed so that the wire format is the same for every rig.
pub const MAX_SIGNALS: usize = 16;

/// The common body of every sample.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Frame {
    pub tick: u64,
    /// Time of validity of the tick, `k · dt` in nanoseconds.
    pub time_ns: u64,
    /// Monotonic clock of the sender when it published, for latency figures only. Never logged.
    pub stamp_ns: u64,
    pub flags: u32,
    pub len: u32,
    pub values: [f64; MAX_SIGNALS],
}

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum FrameError {
    #[error("{stream} sample claims {len} signals, the contract allows {MAX_SIGNALS}")]
    TooLong { stream: Stream, len: u32 },
    #[error("{stream} sample at tick {tick}: signal {index} is {value}")]
    NotFinite {
        stream: Stream,
        tick: u64,
        index: usize,
        value: f64,
    },
    #[error("{stream} sample out of order: expected tick {expected}, got {got}")]
    OutOfOrder {
        stream: Stream,
        expected: u64,
        got: u64,
    },
    #[error("{stream} sample has {got} signals, the layout declares {expected}")]
    WrongLength {
        stream: Stream,
        expected: usize,
        got: usize,
    },
}

impl FrameError {
    /// Five numbers that carry this error in a sample: kind, stream, tick, two details.
    pub fn to_values(&self) -> [f64; 5] {
        let stream_code = |s: &Stream| f64::from(s.code());
        match self {
            FrameError::TooLong { stream, len } => {
                [1.0, stream_code(stream), 0.0, f64::from(*len), 0.0]
            }
            FrameError::NotFinite {
                stream,
                tick,
                index,
                value,
            } => [
                2.0,
                stream_code(stream),
                *tick as f64,
                *index as f64,
                if value.is_nan() { 0.0 } else { value.signum() },
            ],
            FrameError::OutOfOrder {
                stream,
                expected,
                got,
            } => [
                3.0,
                stream_code(stream),
                *expected as f64,
                *expected as f64,
                *got as f64,
            ],
            FrameError::WrongLength {
                stream,
                expected,
                got,
            } => [4.0, stream_code(stream), 0.0, *expected as f64, *got as f64],
        }
    }

    pub fn from_values(v: &[f64]) -> Option<FrameError> {
        let [kind, stream, tick, a, b] = *v else {
            return None;
        };
        let stream = Stream::from_code(stream as u8)?;
        Some(match kind as u8 {
            1 => FrameError::TooLong {
                stream,
                len: a as u32,
            },
            2 => FrameError::NotFinite {
                stream,
                tick: tick as u64,
                index: a as usize,
                value: match b {
                    x if x > 0.0 => f64::INFINITY,
                    x if x < 0.0 => f64::NEG_INFINITY,
                    _ => f64::NAN,
                },
            },
            3 => FrameError::OutOfOrder {
                stream,
                expected: a as u64,
                got: b as u64,
            },
            4 => FrameError::WrongLength {
                stream,
                expected: a as usize,
                got: b as usize,
            },
            _ => return None,
        })
    }
}

/// The processes of a loop, as fault records name them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Role {
    Plant = 1,
    Controller = 2,
    ReferenceGenerator = 3,
    DriveBridge = 4,
    Logger = 5,
    Viewer = 6,
    /// `hil up`, which only watches the status stream.
    Supervisor = 7,
    /// `hil-gateway`, which carries a loop's streams to and from another host.
    Gateway = 8,
    /// `hil replay`: the clock master of a loop without a plant, feeding recorded sensor and
    /// reference samples to a controller.
    Replay = 9,
    /// `hil set`, which asks the controller for parameter changes.
    Operator = 10,
}

impl Role {
    /// The place in the loop, in words: what a program of the user's stands in.
    pub fn place(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
            Role::ReferenceGenerator => "reference generator",
            Role::DriveBridge => "drive bridge",
            Role::Logger => "logger",
            Role::Viewer => "viewer bridge",
            Role::Supervisor => "supervisor",
            Role::Gateway => "gateway",
            Role::Replay => "replay",
            Role::Operator => "operator",
        }
    }

    pub fn from_code(code: u8) -> Option<Role> {
        Some(match code {
            1 => Role::Plant,
            2 => Role::Controller,
            3 => Role::ReferenceGenerator,
            4 => Role::DriveBridge,
            5 => Role::Logger,
            6 => Role::Viewer,
            7 => Role::Supervisor,
            8 => Role::Gateway,
            9 => Role::Replay,
            10 => Role::Operator,
            _ => return None,
        })
    }

    pub fn process(self) -> &'static str {
        match self {
            Role::Plant => "hil-plant",
            Role::Controller => "hil-ctrl",
            Role::ReferenceGenerator => "hil-refgen",
            Role::DriveBridge => "hil-drive-bridge",
            Role::Logger => "hil-logger",
            Role::Viewer => "hil-viewer-bridge",
            Role::Supervisor => "hil up",
            Role::Gateway => "hil-gateway",
            Role::Replay => "hil replay",
            Role::Operator => "hil set",
        }
    }

    /// Whether the process is the loop's clock master: the plant, or a drive bridge in its
    /// place.
    pub fn is_clock_master(self) -> bool {
        matches!(self, Role::Plant | Role::DriveBridge)
    }

    /// The name of the process's node in its loop (`hil/<loop>/<node>`), which peers report
    /// when it dies. A drive bridge stands in the plant's place and takes its name.
    pub fn node_name(self) -> &'static str {
        match self {
            Role::Plant | Role::DriveBridge => "plant",
            Role::Controller => "ctrl",
            Role::ReferenceGenerator => "refgen",
            Role::Logger => "logger",
            Role::Viewer => "viewer",
            Role::Supervisor => "up",
            Role::Gateway => "gateway",
            Role::Replay => "replay",
            Role::Operator => "set",
        }
    }

    /// Whether a process of this role may subscribe to `stream`. The contract's rule, kept by
    /// every node: only recorders see the simulation's truth, so that no controller can
    /// compute with what a real rig would not measure.
    pub fn subscribes(self, stream: Stream) -> bool {
        match self {
            Role::Plant | Role::DriveBridge => {
                matches!(stream, Stream::Reference | Stream::Command)
            }
            Role::Controller => matches!(stream, Stream::Sensor | Stream::Reference),
            Role::ReferenceGenerator => stream == Stream::Sensor,
            Role::Logger | Role::Viewer => stream != Stream::Status,
            Role::Supervisor => stream == Stream::Status,
            // It hands every sample on unread to the same stream on another host, where the
            // contract's rule applies again.
            Role::Gateway => stream != Stream::Status,
            Role::Replay => stream == Stream::Command,
            Role::Operator => stream == Stream::Status,
        }
    }
}

impl Frame {
    /// The stream ends with this sample; it carries no values.
    pub const END: u32 = 1;
    /// The sample repeats earlier values: on the timing stream, the command for this tick missed
    /// its deadline and the previous one was held; on the sensor stream (a drive), the
    /// feedback for this tick did not come and the last values stand in.
    pub const HELD: u32 = 2;
    /// End markers only: the stream ended because a process rejected a sample that broke the
    /// contract; the values say who and what ([`FrameError::to_values`]).
    pub const FAULT: u32 = 4;
    /// End markers only: the loop was stopped (a signal) at this tick boundary.
    pub const STOPPED: u32 = 8;
    /// End markers only, with `STOPPED`: a quick stop; a drive was sent the CiA 402 quick stop.
    pub const QUICK_STOP: u32 = 16;

    pub fn new(tick: u64, time_ns: u64, values: &[f64]) -> Self {
        let mut frame = Frame {
            tick,
            time_ns,
            stamp_ns: 0,
            flags: 0,
            len: values.len().min(MAX_SIGNALS) as u32,
            values: [0.0; MAX_SIGNALS],
        };
        frame.values[..frame.len as usize].copy_from_slice(&values[..frame.len as usize]);
        frame
    }

    pub fn end(tick: u64, time_ns: u64) -> Self {
        let mut frame = Frame::new(tick, time_ns, &[]);
        frame.flags = Frame::END;
        frame
    }

    /// An end marker that records why the loop stopped: `role` (a [`Role`]) rejected a sample.
    pub fn end_with_fault(tick: u64, time_ns: u64, role: Role, error: &FrameError) -> Self {
        Frame::end_with(
            tick,
            time_ns,
            &EndFault::Rejected {
                role,
                error: error.clone(),
            },
        )
    }

    /// An end marker that records why the stream ended before the loop's end.
    pub fn end_with(tick: u64, time_ns: u64, fault: &EndFault) -> Self {
        let mut frame = Frame::new(tick, time_ns, &fault.to_values());
        frame.flags = Frame::END | Frame::FAULT;
        frame
    }

    /// The fault an end marker carries.
    pub fn end_fault(&self) -> Option<EndFault> {
        if self.flags & Frame::FAULT == 0 {
            return None;
        }
        EndFault::from_values(self.values())
    }

    /// The fault an end marker carries, as a sentence naming the process and the sample.
    pub fn fault(&self) -> Option<String> {
        self.end_fault().map(|f| f.to_string())
    }

    pub fn is_end(&self) -> bool {
        self.flags & Frame::END != 0
    }

    /// How a stop ended the loop, from an end marker: `Some(true)` a quick stop.
    pub fn stopped(&self) -> Option<bool> {
        (self.is_end() && self.flags & Frame::STOPPED != 0)
            .then_some(self.flags & Frame::QUICK_STOP != 0)
    }

    pub fn values(&self) -> &[f64] {
        &self.values[..(self.len as usize).min(MAX_SIGNALS)]
    }

    /// Rejects what a consumer must never act on: a frame out of order, with the wrong number of
    /// signals, or with a value that is not finite.
    pub fn check(
        &self,
        stream: Stream,
        expected_tick: u64,
        len: Option<usize>,
    ) -> Result<(), FrameError> {
        if self.len as usize > MAX_SIGNALS {
            return Err(FrameError::TooLong {
                stream,
                len: self.len,
            });
        }
        if self.tick != expected_tick {
            return Err(FrameError::OutOfOrder {
                stream,
                expected: expected_tick,
                got: self.tick,
            });
        }
        if self.is_end() {
            return Ok(());
        }
        if let Some(len) = len
            && self.len as usize != len
        {
            return Err(FrameError::WrongLength {
                stream,
                expected: len,
                got: self.len as usize,
            });
        }
        if let Some((index, value)) = self
            .values()
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(FrameError::NotFinite {
                stream,
                tick: self.tick,
                index,
                value: *value,
            });
        }
        Ok(())
    }
}

/// Why a stream ended before the loop's end, as its end marker carries it (values only, so
/// that it crosses shared memory and the network alike).
#[derive(Debug, Clone, PartialEq)]
pub enum EndFault {
    /// `role` rejected a sample that broke the contract.
    Rejected { role: Role, error: FrameError },
    /// The gateway lost its link to `host`: the stream ends where its samples stopped coming.
    LinkLost { host: HostName },
    /// Samples `from..to` of the stream never reached this host from `host`: the stream ends
    /// before the gap, so that no reader is shown a silent one.
    Missed { host: HostName, from: u64, to: u64 },
    /// The stream's producer on `host` died or left without ending it; the host's gateway
    /// ends it for the other hosts.
    ProducerLost { host: HostName, role: Role },
    /// The process in `role`'s place ended its stream after `after` samples, before the loop's
    /// end: a program of the user's that returned early.
    EndedEarly { role: Role, after: u64 },
}

const LINK_LOST: f64 = 10.0;
const MISSED: f64 = 11.0;
const PRODUCER_LOST: f64 = 12.0;
const ENDED_EARLY: f64 = 13.0;

impl EndFault {
    pub fn to_values(&self) -> Vec<f64> {
        match self {
            EndFault::Rejected { role, error } => {
                let mut v = error.to_values().to_vec();
                v.push(f64::from(*role as u8));
                v
            }
            EndFault::LinkLost { host } => {
                let mut v = vec![LINK_LOST];
                v.extend(host.to_values());
                v
            }
            EndFault::Missed { host, from, to } => {
                let mut v = vec![MISSED, *from as f64, *to as f64];
                v.extend(host.to_values());
                v
            }
            EndFault::ProducerLost { host, role } => {
                let mut v = vec![PRODUCER_LOST, f64::from(*role as u8)];
                v.extend(host.to_values());
                v
            }
            EndFault::EndedEarly { role, after } => {
                vec![ENDED_EARLY, f64::from(*role as u8), *after as f64]
            }
        }
    }

    pub fn from_values(v: &[f64]) -> Option<EndFault> {
        match *v.first()? {
            LINK_LOST => Some(EndFault::LinkLost {
                host: HostName::from_values(v.get(1..4)?)?,
            }),
            MISSED => Some(EndFault::Missed {
                from: *v.get(1)? as u64,
                to: *v.get(2)? as u64,
                host: HostName::from_values(v.get(3..6)?)?,
            }),
            PRODUCER_LOST => Some(EndFault::ProducerLost {
                role: Role::from_code(*v.get(1)? as u8)?,
                host: HostName::from_values(v.get(2..5)?)?,
            }),
            ENDED_EARLY => Some(EndFault::EndedEarly {
                role: Role::from_code(*v.get(1)? as u8)?,
                after: *v.get(2)? as u64,
            }),
            _ => {
                let error = FrameError::from_values(v.get(..5)?)?;
                let role = Role::from_code(*v.get(5)? as u8)?;
                Some(EndFault::Rejected { role, error })
            }
        }
    }
}

impl std::fmt::Display for EndFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EndFault::Rejected { role, error } => {
                write!(f, "{} rejected a sample: {error}", role.process())
            }
            EndFault::LinkLost { host } => {
                write!(f, "hil-gateway lost the link to host `{host}`")
            }
            EndFault::Missed { host, from, to } => write!(
                f,
                "ticks {from} to {} never arrived from host `{host}`",
                to.saturating_sub(1)
            ),
            EndFault::ProducerLost { host, role } => write!(
                f,
                "the {} process on host `{host}` is gone without ending its stream",
                role.process()
            ),
            EndFault::EndedEarly { role, after } => write!(
                f,
                "the {} ended its stream after {after} samples, before the loop's end",
                role.place()
            ),
        }
    }
}

/// The name of a host of a loop (`[hosts.<name>]`): letters, digits, '-' and '_', at most
/// [`HostName::MAX_LEN`] of them, so that an end marker can carry it in three values.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct HostName(String);

impl HostName {
    pub const MAX_LEN: usize = 18;

    pub fn new(name: &str) -> Result<HostName, String> {
        if (1..=Self::MAX_LEN).contains(&name.len())
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            Ok(HostName(name.to_string()))
        } else {
            Err(format!(
                "host name `{name}`: use 1-{} letters, digits, '-' or '_'",
                Self::MAX_LEN
            ))
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Six bytes per value, each value an integer below 2^48: exact in an f64, and finite.
    fn to_values(&self) -> [f64; 3] {
        let mut bytes = [0u8; Self::MAX_LEN];
        bytes[..self.0.len()].copy_from_slice(self.0.as_bytes());
        std::array::from_fn(|i| {
            let mut word = [0u8; 8];
            word[..6].copy_from_slice(&bytes[i * 6..i * 6 + 6]);
            u64::from_le_bytes(word) as f64
        })
    }

    fn from_values(v: &[f64]) -> Option<HostName> {
        let mut bytes = Vec::with_capacity(Self::MAX_LEN);
        for &x in v {
            if !(x >= 0.0 && x < (1u64 << 48) as f64) {
                return None;
            }
            bytes.extend_from_slice(&(x as u64).to_le_bytes()[..6]);
        }
        let name = std::str::from_utf8(&bytes).ok()?.trim_end_matches('\0');
        HostName::new(name).ok()
    }
}

impl std::fmt::Display for HostName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The streams of a loop. Each is one iceoryx2 service `hil/<loop>/<stream>`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Stream {
    Sensor,
    Command,
    Reference,
    Timing,
    Status,
    /// What a simulation knows that no sensor measures (true position, friction): recorded
    /// and shown, never subscribed by a controller ([`Role::subscribes`]).
    Truth,
}

impl Stream {
    /// The recorded streams, in the order a recording writes each tick.
    pub const LOGGED: [Stream; 5] = [
        Stream::Reference,
        Stream::Sensor,
        Stream::Truth,
        Stream::Command,
        Stream::Timing,
    ];

    /// The process that publishes the stream (the status stream has several; the clock
    /// master's is the one a supervisor reads).
    pub fn producer(self) -> Role {
        match self {
            Stream::Sensor | Stream::Timing | Stream::Truth | Stream::Status => Role::Plant,
            Stream::Command => Role::Controller,
            Stream::Reference => Role::ReferenceGenerator,
        }
    }

    /// A small number per stream, for fault records.
    pub fn code(self) -> u8 {
        match self {
            Stream::Sensor => 1,
            Stream::Command => 2,
            Stream::Reference => 3,
            Stream::Timing => 4,
            Stream::Status => 5,
            Stream::Truth => 6,
        }
    }

    pub fn from_code(code: u8) -> Option<Stream> {
        Some(match code {
            1 => Stream::Sensor,
            2 => Stream::Command,
            3 => Stream::Reference,
            4 => Stream::Timing,
            5 => Stream::Status,
            6 => Stream::Truth,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Stream::Sensor => "sensor",
            Stream::Command => "command",
            Stream::Reference => "reference",
            Stream::Timing => "timing",
            Stream::Status => "status",
            Stream::Truth => "truth",
        }
    }
}

impl std::fmt::Display for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Implemented by the typed wrappers so that generic port code can reach the frame.
pub trait Sample: Copy + std::fmt::Debug + ZeroCopySend + 'static {
    const STREAM: Stream;
    fn from_frame(frame: Frame) -> Self;
    fn frame(&self) -> &Frame;
}

macro_rules! typed_sample {
    ($(#[$doc:meta])* $name:ident, $stream:expr, $type_name:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
        #[repr(C)]
        #[type_name($type_name)]
        pub struct $name {
            pub frame: Frame,
        }

        impl Sample for $name {
            const STREAM: Stream = $stream;
            fn from_frame(frame: Frame) -> Self {
                Self { frame }
            }
            fn frame(&self) -> &Frame {
                &self.frame
            }
        }
    };
}

typed_sample!(
    /// What the plant (or a drive) measured at tick k, at `t_k`.
    SensorSample,
    Stream::Sensor,
    "hil.contract.v1.SensorSample"
);
typed_sample!(
    /// The controller's answer to sensor tick k: actuator inputs first, then its internal signals.
    CommandSample,
    Stream::Command,
    "hil.contract.v1.CommandSample"
);
typed_sample!(
    /// The reference for tick k, and the exogenous inputs the plant applies over `[t_k, t_k+1)`.
    ReferenceSample,
    Stream::Reference,
    "hil.contract.v1.ReferenceSample"
);
typed_sample!(
    /// Real-time mode only: how tick k went (wake-up lateness, latency, a held command).
    TimingSample,
    Stream::Timing,
    "hil.contract.v1.TimingSample"
);
typed_sample!(
    /// A simulated plant's truth at tick k: what it knows beside what it measures.
    TruthSample,
    Stream::Truth,
    "hil.contract.v1.TruthSample"
);
typed_sample!(
    /// A process's progress for status displays; lossy by design and never on the critical path.
    StatusSample,
    Stream::Status,
    "hil.contract.v1.StatusSample"
);

/// What a status sample says, by who sent it (the first value is the sender's code).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StatusReport {
    /// The clock master: ticks completed, deadline misses, ticks per second so far.
    ClockMaster {
        ticks: f64,
        misses: f64,
        ticks_per_s: f64,
    },
    /// The logger: whole ticks written, the tracking error's RMS so far.
    Logger { ticks: f64, tracking_rms: f64 },
    /// The clock master's timing so far: how late its ticks woke (real time) and the
    /// sensor → command latency, percentiles in µs.
    ClockTiming {
        wake_p50_us: f64,
        wake_p99_us: f64,
        wake_max_us: f64,
        latency_p50_us: f64,
        latency_p99_us: f64,
    },
    /// A stream's publisher other than the clock master (controller, reference generator):
    /// samples sent so far and sends that waited for a full subscriber (backpressure).
    Publisher {
        stream: Stream,
        sent: f64,
        backpressure_events: f64,
    },
    /// A batch consumer's subscriber of one stream (logger, viewer bridge): the most samples it
    /// found waiting at one drain since its last report, and its buffer's size. A peak that
    /// reaches the size makes the stream's publisher wait.
    Buffer {
        consumer: Role,
        stream: Stream,
        peak: f64,
        capacity: f64,
    },
}

impl StatusReport {
    const CLOCK_MASTER: f64 = 1.0;
    const LOGGER: f64 = 2.0;
    const PUBLISHER: f64 = 3.0;
    const CLOCK_TIMING: f64 = 4.0;
    const BUFFER: f64 = 5.0;

    /// The report of a status sample; `None` for a sender this build does not know.
    pub fn of(frame: &Frame) -> Option<StatusReport> {
        match frame.values() {
            [code, ticks, misses, ticks_per_s, ..] if *code == Self::CLOCK_MASTER => {
                Some(StatusReport::ClockMaster {
                    ticks: *ticks,
                    misses: *misses,
                    ticks_per_s: *ticks_per_s,
                })
            }
            [code, ticks, tracking_rms, ..] if *code == Self::LOGGER => {
                Some(StatusReport::Logger {
                    ticks: *ticks,
                    tracking_rms: *tracking_rms,
                })
            }
            [
                code,
                wake_p50,
                wake_p99,
                wake_max,
                latency_p50,
                latency_p99,
                ..,
            ] if *code == Self::CLOCK_TIMING => Some(StatusReport::ClockTiming {
                wake_p50_us: *wake_p50,
                wake_p99_us: *wake_p99,
                wake_max_us: *wake_max,
                latency_p50_us: *latency_p50,
                latency_p99_us: *latency_p99,
            }),
            [code, stream, sent, backpressure_events, ..] if *code == Self::PUBLISHER => {
                Some(StatusReport::Publisher {
                    stream: Stream::from_code(*stream as u8)?,
                    sent: *sent,
                    backpressure_events: *backpressure_events,
                })
            }
            [code, consumer, stream, peak, capacity, ..] if *code == Self::BUFFER => {
                Some(StatusReport::Buffer {
                    consumer: Role::from_code(*consumer as u8)?,
                    stream: Stream::from_code(*stream as u8)?,
                    peak: *peak,
                    capacity: *capacity,
                })
            }
            _ => None,
        }
    }

    /// The status sample's values.
    pub fn values(&self) -> Vec<f64> {
        match *self {
            StatusReport::ClockMaster {
                ticks,
                misses,
                ticks_per_s,
            } => vec![Self::CLOCK_MASTER, ticks, misses, ticks_per_s],
            StatusReport::Logger {
                ticks,
                tracking_rms,
            } => vec![Self::LOGGER, ticks, tracking_rms],
            StatusReport::ClockTiming {
                wake_p50_us,
                wake_p99_us,
                wake_max_us,
                latency_p50_us,
                latency_p99_us,
            } => vec![
                Self::CLOCK_TIMING,
                wake_p50_us,
                wake_p99_us,
                wake_max_us,
                latency_p50_us,
                latency_p99_us,
            ],
            StatusReport::Publisher {
                stream,
                sent,
                backpressure_events,
            } => vec![
                Self::PUBLISHER,
                f64::from(stream.code()),
                sent,
                backpressure_events,
            ],
            StatusReport::Buffer {
                consumer,
                stream,
                peak,
                capacity,
            } => vec![
                Self::BUFFER,
                f64::from(consumer as u8),
                f64::from(stream.code()),
                peak,
                capacity,
            ],
        }
    }
}

/// Signals of a timing sample, in order.
pub const TIMING_SIGNALS: [&str; 4] = [
    "wake_late_us",
    "latency_us",
    "deadline_missed",
    "applied_command_tick",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_report_reads_back_from_its_sample_and_unknown_senders_are_none() {
        for report in [
            StatusReport::ClockMaster {
                ticks: 1200.0,
                misses: 3.0,
                ticks_per_s: 999.5,
            },
            StatusReport::Logger {
                ticks: 1100.0,
                tracking_rms: 2.5e-6,
            },
            StatusReport::Publisher {
                stream: Stream::Command,
                sent: 1199.0,
                backpressure_events: 2.0,
            },
            StatusReport::ClockTiming {
                wake_p50_us: 12.0,
                wake_p99_us: 80.5,
                wake_max_us: 410.0,
                latency_p50_us: 5.5,
                latency_p99_us: 40.0,
            },
            StatusReport::Buffer {
                consumer: Role::Viewer,
                stream: Stream::Timing,
                peak: 37.0,
                capacity: 8192.0,
            },
        ] {
            let frame = Frame::new(7, 7_000_000, &report.values());
            assert_eq!(StatusReport::of(&frame), Some(report));
        }
        assert_eq!(
            StatusReport::of(&Frame::new(0, 0, &[9.0, 1.0, 2.0, 3.0])),
            None
        );
        assert_eq!(
            StatusReport::of(&Frame::new(0, 0, &[1.0, 2.0])),
            None,
            "too short"
        );
    }

    #[test]
    fn check_rejects_nan_order_and_length() {
        let ok = Frame::new(3, 3_000, &[1.0, 2.0]);
        assert_eq!(ok.check(Stream::Sensor, 3, Some(2)), Ok(()));
        assert!(matches!(
            ok.check(Stream::Sensor, 4, Some(2)),
            Err(FrameError::OutOfOrder {
                expected: 4,
                got: 3,
                ..
            })
        ));
        assert!(matches!(
            ok.check(Stream::Sensor, 3, Some(3)),
            Err(FrameError::WrongLength { .. })
        ));
        let nan = Frame::new(0, 0, &[1.0, f64::NAN]);
        assert!(matches!(
            nan.check(Stream::Command, 0, Some(2)),
            Err(FrameError::NotFinite { index: 1, .. })
        ));
        let inf = Frame::new(0, 0, &[f64::INFINITY]);
        assert!(inf.check(Stream::Command, 0, None).is_err());
        assert_eq!(Frame::end(7, 0).check(Stream::Sensor, 7, Some(5)), Ok(()));
    }

    #[test]
    fn a_fault_travels_in_an_end_marker() {
        for error in [
            FrameError::NotFinite {
                stream: Stream::Command,
                tick: 500,
                index: 0,
                value: f64::NAN,
            },
            FrameError::OutOfOrder {
                stream: Stream::Command,
                expected: 7,
                got: 6,
            },
            FrameError::WrongLength {
                stream: Stream::Sensor,
                expected: 1,
                got: 3,
            },
        ] {
            let end = Frame::end_with_fault(500, 0, Role::Plant, &error);
            assert!(end.is_end());
            assert_eq!(
                end.fault(),
                Some(format!("hil-plant rejected a sample: {error}"))
            );
        }
        assert_eq!(Frame::end(3, 0).fault(), None);
    }

    #[test]
    fn a_lost_link_and_a_gap_cross_an_end_marker_with_the_host_named() {
        let desk = HostName::new("desk-2_b").unwrap();
        let longest = HostName::new("abcdefghijklmnopqr").unwrap();
        for fault in [
            EndFault::LinkLost { host: desk.clone() },
            EndFault::LinkLost {
                host: longest.clone(),
            },
            EndFault::Missed {
                host: longest.clone(),
                from: 1200,
                to: 1450,
            },
            EndFault::ProducerLost {
                host: longest,
                role: Role::Controller,
            },
            EndFault::EndedEarly {
                role: Role::Controller,
                after: 300,
            },
        ] {
            let end = Frame::end_with(77, 0, &fault);
            end.check(Stream::Sensor, 77, None).unwrap();
            assert_eq!(end.end_fault(), Some(fault));
        }
        assert_eq!(
            Frame::end_with(3, 0, &EndFault::LinkLost { host: desk }).fault(),
            Some("hil-gateway lost the link to host `desk-2_b`".to_string())
        );
        assert_eq!(
            Frame::end_with(
                300,
                0,
                &EndFault::EndedEarly {
                    role: Role::Controller,
                    after: 300
                }
            )
            .fault(),
            Some("the controller ended its stream after 300 samples, before the loop's end".into())
        );
        assert!(HostName::new("abcdefghijklmnopqrs").is_err());
        assert!(HostName::new("a.b").is_err());
        assert!(HostName::new("").is_err());
    }

    #[test]
    fn type_names_carry_the_contract_version() {
        let name = unsafe { <SensorSample as ZeroCopySend>::type_name() };
        assert!(name.contains(&format!("v{CONTRACT_VERSION}")), "{name}");
    }
}
