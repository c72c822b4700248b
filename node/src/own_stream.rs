//! The stream a program of the user's publishes (a controller's commands, a generator's
//! references), and the three ways it ends: with the loop, on a fault the program saw, or
//! early, when the program lets go of its node before the loop's end.

use std::time::{Duration, Instant};

use hil_contract::{EndFault, Frame, Role, Sample, SensorSample};
use hil_runtime::report::ProgressReports;
use hil_transport::{Inbox, IpcError, Outbox};

pub(crate) struct OwnStream<S: Sample> {
    outbox: Outbox<S>,
    progress: ProgressReports,
    role: Role,
    dt_ns: u64,
    /// The stream has ended, or the program left the loop's end to the clock master: no
    /// end marker goes out when the node is dropped.
    closed: bool,
}

impl<S: Sample> OwnStream<S> {
    pub(crate) fn new(
        outbox: Outbox<S>,
        progress: ProgressReports,
        role: Role,
        dt_ns: u64,
    ) -> OwnStream<S> {
        OwnStream {
            outbox,
            progress,
            role,
            dt_ns,
            closed: false,
        }
    }

    /// Sample `tick`, written straight into a loaned slot of shared memory.
    pub(crate) fn send(&mut self, tick: u64, values: &[f64]) -> Result<(), IpcError> {
        self.outbox
            .send(Frame::new(tick, tick * self.dt_ns, values))?;
        self.progress
            .sent(self.outbox.sent(), self.outbox.backpressure_events())
    }

    /// Samples sent (end marker not counted).
    pub(crate) fn sent(&self) -> u64 {
        self.outbox.sent()
    }

    pub(crate) fn backpressure_events(&self) -> u64 {
        self.outbox.backpressure_events()
    }

    pub(crate) fn closed(&self) -> bool {
        self.closed
    }

    /// Ends the stream after `count` samples, as the loop's end asks.
    pub(crate) fn end(&mut self, count: u64) -> Result<(), IpcError> {
        self.closed = true;
        self.outbox.send(Frame::end(count, count * self.dt_ns))
    }

    /// The loop ends without this stream's end marker: a stop asked of the program (the clock
    /// master ends the loop), or a peer lost (its end says why).
    pub(crate) fn leave(&mut self) {
        self.closed = true;
    }

    /// A sample that broke the contract, seen at `tick`: the stream ends with the fault in its
    /// end marker, so that the loop stops and its recording says why; then the error.
    pub(crate) fn end_on_fault(&mut self, error: IpcError, tick: u64) -> IpcError {
        self.closed = true;
        if let IpcError::Frame(fault) = &error {
            let _ = self.outbox.send(Frame::end_with_fault(
                self.outbox.sent(),
                tick * self.dt_ns,
                self.role,
                fault,
            ));
        }
        error
    }

    /// A program that lets go of its node before the loop's end (it returned, or `finish`ed
    /// early) ends its stream saying so, so that the loop ends at once with that fault in
    /// every recording, rather than the clock master finding a publisher gone. `true` when
    /// it did (the stream had not ended).
    pub(crate) fn end_early(&mut self) -> bool {
        if self.closed {
            return false;
        }
        self.closed = true;
        let after = self.outbox.sent();
        let _ = self.outbox.send(Frame::end_with(
            after,
            after * self.dt_ns,
            &EndFault::EndedEarly {
                role: self.role,
                after,
            },
        ));
        true
    }
}

impl<S: Sample> Drop for OwnStream<S> {
    fn drop(&mut self) {
        self.end_early();
    }
}

/// How long a program that ended its stream early stays for the loop to end.
const LINGER: Duration = Duration::from_secs(10);

/// After a program ended its stream early: the loop ends on that fault, and the node stays
/// until the plant's end marker comes (or the plant is gone, or [`LINGER`] has passed), so
/// that its publisher outlives what the loop has still to take — iceoryx2 drops the samples
/// of a publisher that leaves which no one has taken yet (seen in CI: a reference generator
/// that returned right after publishing its first 300 references left the loop without them).
pub(crate) fn linger(sensors: &mut Inbox<SensorSample>) {
    let until = Instant::now() + LINGER;
    while Instant::now() < until {
        match sensors.try_next() {
            Ok(Some(frame)) if frame.is_end() => return,
            Ok(Some(_)) => {}
            Ok(None) if sensors.publishers() == 0 => return,
            // Polled, not woken: the loop's end is seconds away at most, and this process
            // has nothing else to do.
            Ok(None) => std::thread::sleep(Duration::from_millis(1)),
            Err(_) => return,
        }
    }
}
