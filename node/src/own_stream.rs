//! The stream a program of the user's publishes (a controller's commands, a generator's
//! references), and the three ways it ends: with the loop, on a fault the program saw, or
//! early, when the program lets go of its node before the loop's end.

use hil_contract::{EndFault, Frame, Role, Sample};
use hil_runtime::report::ProgressReports;
use hil_transport::{IpcError, Outbox};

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
}

impl<S: Sample> Drop for OwnStream<S> {
    /// A program that lets go of its node before the loop's end (it returned, or `finish`ed
    /// early) ends its stream saying so, so that the loop ends at once with that fault in
    /// every recording, rather than the clock master finding a publisher gone.
    fn drop(&mut self) {
        if !self.closed {
            let after = self.outbox.sent();
            let _ = self.outbox.send(Frame::end_with(
                after,
                after * self.dt_ns,
                &EndFault::EndedEarly {
                    role: self.role,
                    after,
                },
            ));
        }
    }
}
