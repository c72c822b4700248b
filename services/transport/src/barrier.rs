//! The start barrier: no tick starts until every consumer of the loop has attached.

use std::time::Duration;

use iceoryx2::prelude::*;

use hil_contract::{Sample, Stream};

use crate::error::IpcError;
use crate::node::LoopNode;
use crate::stop::StopFlag;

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
        use hil_contract::sample::*;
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
        self.await_attendance_watching(attendance, timeout, stop, || Ok(()))
    }

    /// The start barrier, asking `watch` between looks whether to give up: a process that
    /// started a peer says so at once when that peer ended before it attached.
    pub fn await_attendance_watching(
        &self,
        attendance: &Attendance,
        timeout: Duration,
        stop: &StopFlag,
        mut watch: impl FnMut() -> Result<(), String>,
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
            watch()?;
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
