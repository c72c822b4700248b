//! Whole ticks from the logged streams of a loop. The logger and the viewer bridge drain their
//! subscribers in batches and need the samples of each tick together, in stream order; this is
//! the one place that pairs them.

use std::collections::VecDeque;

use crate::{Inbox, IpcError, Joining, LoopNode};
use hil_contract::sample::{Frame, Sample, Stream};

/// A subscriber of one stream and the frames taken from it but not yet assembled.
pub struct Lane {
    stream: Stream,
    source: Box<dyn LaneSource>,
    queue: VecDeque<Frame>,
    end: Option<u64>,
    /// Why the stream ended, when its producer stopped on a rejected sample.
    fault: Option<String>,
    /// A sample of this stream broke the contract here: the lane ends there.
    rejected: Option<String>,
    /// The producer was stopped: `Some(true)` a quick stop.
    stopped: Option<bool>,
    received: u64,
    /// The subscriber's buffer, and the most frames found waiting in it at one drain since
    /// [`TickAssembler::take_peaks`]: how close this consumer came to making its producer wait.
    capacity: usize,
    peak: usize,
}

/// The subscriber behind a lane, with its sample type erased.
trait LaneSource {
    fn try_next(&mut self) -> Result<Option<Frame>, IpcError>;
    fn producer_left(&self) -> bool;
}

impl<S: Sample> LaneSource for Inbox<S> {
    fn try_next(&mut self) -> Result<Option<Frame>, IpcError> {
        Inbox::try_next(self)
    }

    fn producer_left(&self) -> bool {
        Inbox::producer_left(self)
    }
}

impl Lane {
    pub fn new<S: Sample>(inbox: Inbox<S>) -> Lane {
        Lane {
            capacity: inbox.capacity(),
            peak: 0,
            stream: S::STREAM,
            source: Box::new(inbox),
            queue: VecDeque::new(),
            end: None,
            fault: None,
            stopped: None,
            rejected: None,
            received: 0,
        }
    }

    pub fn stream(&self) -> Stream {
        self.stream
    }

    pub fn received(&self) -> u64 {
        self.received
    }
}

/// How long a batch consumer sleeps between drains. Its buffers (`DRAIN_BUFFER` samples per
/// stream) hold 80 ms of a 100 kHz loop, so 10 ms leaves a wide margin.
pub const REST: std::time::Duration = std::time::Duration::from_millis(10);

/// Streams in a fixed order; a tick is complete when every stream has delivered it.
pub struct TickAssembler {
    lanes: Vec<Lane>,
    next: u64,
    /// The first tick handed out; `None` while a resumed assembler has not found it yet.
    first: Option<u64>,
}

impl TickAssembler {
    /// `lanes` in the order their frames are handed out per tick; one must be the sensor stream,
    /// whose end marker gives the loop's length.
    pub fn new(lanes: Vec<Lane>) -> Self {
        debug_assert!(lanes.iter().any(|l| l.stream == Stream::Sensor));
        TickAssembler {
            lanes,
            next: 0,
            first: Some(0),
        }
    }

    /// For lanes that joined a running loop ([`crate::Joining::Resume`]): the first tick
    /// handed out is the first one every stream still holds; earlier frames are dropped.
    pub fn resuming(lanes: Vec<Lane>) -> Self {
        TickAssembler {
            first: None,
            ..Self::new(lanes)
        }
    }

    /// The first tick handed out (0 unless resumed), once known.
    pub fn first_tick(&self) -> Option<u64> {
        self.first
    }

    /// A resumed assembler starts once every stream has delivered a frame, at the latest of
    /// their first ticks: the earliest tick that can be whole.
    fn find_first(&mut self) -> Option<u64> {
        if self.first.is_none() {
            let fronts: Option<Vec<u64>> = self
                .lanes
                .iter()
                .map(|l| l.queue.front().map(|f| f.tick))
                .collect();
            let start = fronts?.into_iter().max()?;
            for lane in self.lanes.iter_mut() {
                while lane.queue.front().is_some_and(|f| f.tick < start) {
                    lane.queue.pop_front();
                }
            }
            self.first = Some(start);
            self.next = start;
        }
        self.first
    }

    /// A stream that has not ended though its producer is gone: it will never end. Call it
    /// after a drain that took nothing.
    pub fn abandoned(&self) -> Option<Stream> {
        self.lanes
            .iter()
            .find(|l| l.end.is_none() && l.source.producer_left())
            .map(|l| l.stream)
    }

    pub fn streams(&self) -> Vec<Stream> {
        self.lanes.iter().map(|l| l.stream).collect()
    }

    /// Takes everything waiting in the subscribers; returns how many frames came.
    pub fn drain(&mut self) -> Result<usize, IpcError> {
        let mut taken = 0;
        for lane in self.lanes.iter_mut() {
            if lane.rejected.is_some() {
                continue;
            }
            let mut waiting = 0;
            loop {
                let frame = match lane.source.try_next() {
                    Ok(Some(frame)) => frame,
                    Ok(None) => break,
                    // What came before stays; the stream ends at the bad sample, which the
                    // clock master rejects too and reports in its end markers.
                    Err(IpcError::Frame(e)) => {
                        lane.end = Some(lane.received);
                        lane.rejected = Some(format!("a recorder rejected a sample: {e}"));
                        break;
                    }
                    Err(e) => return Err(e),
                };
                taken += 1;
                waiting += 1;
                if frame.is_end() {
                    lane.end = Some(frame.tick);
                    lane.fault = frame.fault();
                    lane.stopped = frame.stopped();
                } else {
                    lane.received += 1;
                    lane.queue.push_back(frame);
                }
            }
            lane.peak = lane.peak.max(waiting);
        }
        Ok(taken)
    }

    /// How long a consumer that drained `taken` frames rests before draining again. Every
    /// wake-up of a batch consumer preempts a process of the critical path on a two-core
    /// machine, so it drains seldom and much ([`REST`]), unless its buffers are filling (then
    /// it catches up at once). Until every stream has delivered its first frame it polls
    /// briefly instead: a subscriber reaches a publisher's samples only once it has connected
    /// on a receive, and a loop short enough to end within one rest would otherwise take its
    /// samples with it when its producer exits.
    pub fn rest(&self, taken: usize) -> Option<std::time::Duration> {
        if taken >= hil_contract::sizing::DRAIN_BUFFER / 8 {
            return None;
        }
        let connected = self
            .lanes
            .iter()
            .all(|l| l.received > 0 || l.end.is_some() || l.rejected.is_some());
        Some(if connected {
            REST
        } else {
            std::time::Duration::from_micros(200)
        })
    }

    /// Whether a stop ended the loop, from the plant's end marker: `Some(true)` a quick stop.
    pub fn stopped(&self) -> Option<bool> {
        self.lanes
            .iter()
            .find(|l| l.stream == Stream::Sensor)
            .and_then(|l| l.stopped)
    }

    /// The loop's length, once the plant has ended it.
    pub fn end(&self) -> Option<u64> {
        self.lanes
            .iter()
            .find(|l| l.stream == Stream::Sensor)
            .and_then(|l| l.end)
    }

    /// Hands out each complete tick's frames, in lane order, and returns how many ticks.
    /// Ticks at or past the loop's end (references published ahead) are never complete.
    pub fn complete_ticks(&mut self, mut each: impl FnMut(&[Frame])) -> usize {
        if self.find_first().is_none() {
            return 0;
        }
        let end = self.end();
        let mut frames = Vec::with_capacity(self.lanes.len());
        let mut n = 0;
        while end.is_none_or(|e| self.next < e)
            && self
                .lanes
                .iter()
                .all(|l| l.queue.front().is_some_and(|f| f.tick == self.next))
        {
            frames.clear();
            for lane in self.lanes.iter_mut() {
                frames.extend(lane.queue.pop_front());
            }
            each(&frames);
            self.next += 1;
            n += 1;
        }
        n
    }

    /// The fault that ended the loop: the one a producer recorded in its end marker, else a
    /// sample this consumer rejected itself.
    pub fn fault(&self) -> Option<String> {
        self.lanes
            .iter()
            .find_map(|l| l.fault.clone())
            .or_else(|| self.lanes.iter().find_map(|l| l.rejected.clone()))
    }

    /// Samples this consumer rejected, one per stream at most (the stream ended there).
    pub fn rejected(&self) -> Vec<String> {
        self.lanes
            .iter()
            .filter_map(|l| l.rejected.as_ref().map(|r| format!("{}: {r}", l.stream)))
            .collect()
    }

    /// Every stream has sent its end marker.
    pub fn all_ended(&self) -> bool {
        self.lanes.iter().all(|l| l.end.is_some())
    }

    /// The tick after the last one handed out: from tick 0, the number of ticks handed out.
    pub fn ticks_complete(&self) -> u64 {
        self.next
    }

    /// What arrived but never formed a whole tick (a loop that broke), before the loop's end.
    pub fn take_unpaired(&mut self) -> Vec<(Stream, Frame)> {
        let end = self.end().unwrap_or(u64::MAX);
        let mut rest = Vec::new();
        for lane in self.lanes.iter_mut() {
            rest.extend(
                lane.queue
                    .drain(..)
                    .filter(|f| f.tick < end)
                    .map(|f| (lane.stream, f)),
            );
        }
        rest
    }

    /// Per stream: the most frames found waiting at one drain since the last call, and the
    /// subscriber's buffer size; the peaks start again from zero.
    pub fn take_peaks(&mut self) -> Vec<(Stream, usize, usize)> {
        self.lanes
            .iter_mut()
            .map(|l| (l.stream, std::mem::take(&mut l.peak), l.capacity))
            .collect()
    }

    pub fn received(&self) -> Vec<(Stream, u64)> {
        self.lanes.iter().map(|l| (l.stream, l.received)).collect()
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
    use hil_contract::sample::*;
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
