//! Tracking metrics of a run, accumulated tick by tick so that the logger can report them live.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Tracking {
    /// The tracked signal, e.g. `position_m`; errors are in its unit.
    pub signal: String,
    pub samples: u64,
    pub rms_error: f64,
    pub max_abs_error: f64,
    pub final_error: f64,
}

#[derive(Debug, Clone, Default)]
pub struct TrackingAccumulator {
    signal: String,
    sum_sq: f64,
    max_abs: f64,
    last: f64,
    samples: u64,
}

impl TrackingAccumulator {
    pub fn new(signal: &str) -> Self {
        TrackingAccumulator {
            signal: signal.to_string(),
            ..Default::default()
        }
    }

    pub fn push(&mut self, reference: f64, measured: f64) {
        let e = reference - measured;
        self.sum_sq += e * e;
        self.max_abs = self.max_abs.max(e.abs());
        self.last = e;
        self.samples += 1;
    }

    pub fn result(&self) -> Tracking {
        Tracking {
            signal: self.signal.clone(),
            samples: self.samples,
            rms_error: if self.samples > 0 {
                (self.sum_sq / self.samples as f64).sqrt()
            } else {
                0.0
            },
            max_abs_error: self.max_abs,
            final_error: self.last,
        }
    }
}
