//! What a replay needs of a recording, and what it finds: the recorded sensor, reference and
//! command samples tick by tick, and how far a controller's new commands stray from the
//! recorded ones.

use std::collections::BTreeMap;

use hil_contract::Stream;

use crate::reader::{Channel, Recording};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(
        "{path}: no {stream} channel: a replay needs the recorded sensor, reference and command streams"
    )]
    MissingStream { path: String, stream: Stream },
    #[error("{path}: the {stream} channel has {found} signals, the loop's layout {expected}")]
    Layout {
        path: String,
        stream: Stream,
        found: usize,
        expected: usize,
    },
    #[error("{path}: the {stream} channel jumps from tick {after} to {next}: it is not whole")]
    NotWhole {
        path: String,
        stream: Stream,
        after: u64,
        next: u64,
    },
}

/// One stream's recorded signals, tick by tick from 0.
#[derive(Debug, Clone)]
pub struct RecordedStream {
    pub signals: Vec<String>,
    /// `values[k]`: the signals of tick k.
    pub values: Vec<Vec<f64>>,
}

impl RecordedStream {
    fn of(
        recording: &Recording,
        stream: Stream,
        signals: usize,
    ) -> Result<RecordedStream, ReplayError> {
        let channel = recording
            .channel(stream.name())
            .ok_or(ReplayError::MissingStream {
                path: recording.path.clone(),
                stream,
            })?;
        // fields[0] is `time_s`: the signals follow.
        let found = channel.fields.len().saturating_sub(1);
        if found != signals {
            return Err(ReplayError::Layout {
                path: recording.path.clone(),
                stream,
                found,
                expected: signals,
            });
        }
        check_whole(channel, recording, stream)?;
        let values = (0..channel.ticks.len())
            .map(|i| channel.columns[1..].iter().map(|c| c[i]).collect())
            .collect();
        Ok(RecordedStream {
            signals: channel.fields[1..].to_vec(),
            values,
        })
    }
}

fn check_whole(
    channel: &Channel,
    recording: &Recording,
    stream: Stream,
) -> Result<(), ReplayError> {
    for (expected, &tick) in (0u64..).zip(&channel.ticks) {
        if tick != expected {
            return Err(ReplayError::NotWhole {
                path: recording.path.clone(),
                stream,
                after: expected.wrapping_sub(1),
                next: tick,
            });
        }
    }
    Ok(())
}

/// The recorded inputs of a controller and what it answered.
#[derive(Debug, Clone)]
pub struct RecordedLoop {
    pub sensor: RecordedStream,
    pub reference: RecordedStream,
    pub command: RecordedStream,
    /// Ticks that have all three: what a replay feeds.
    pub ticks: u64,
}

impl RecordedLoop {
    /// The three streams, checked against the signal counts of the loop's layouts.
    pub fn of(
        recording: &Recording,
        sensor_signals: usize,
        reference_signals: usize,
        command_signals: usize,
    ) -> Result<RecordedLoop, ReplayError> {
        let sensor = RecordedStream::of(recording, Stream::Sensor, sensor_signals)?;
        let reference = RecordedStream::of(recording, Stream::Reference, reference_signals)?;
        let command = RecordedStream::of(recording, Stream::Command, command_signals)?;
        let ticks = sensor
            .values
            .len()
            .min(reference.values.len())
            .min(command.values.len()) as u64;
        Ok(RecordedLoop {
            sensor,
            reference,
            command,
            ticks,
        })
    }
}

/// How a replay's commands compare with the recorded ones: the first tick where any compared
/// signal differs in a single bit, and the largest difference per signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// (signal name, index in the recorded command, index in the new command)
    compared: Vec<(String, usize, usize)>,
    pub ticks: u64,
    pub first_differing_tick: Option<u64>,
    pub max_abs_difference: BTreeMap<String, f64>,
    /// Signals of one command only: not compared.
    pub not_compared: Vec<String>,
}

impl Divergence {
    /// Compares the signals both commands carry, by name.
    pub fn new(recorded: &[String], replayed: &[String]) -> Divergence {
        let mut compared = Vec::new();
        let mut not_compared = Vec::new();
        for (i, name) in recorded.iter().enumerate() {
            match replayed.iter().position(|n| n == name) {
                Some(j) => compared.push((name.clone(), i, j)),
                None => not_compared.push(name.clone()),
            }
        }
        not_compared.extend(replayed.iter().filter(|n| !recorded.contains(n)).cloned());
        let max_abs_difference = compared.iter().map(|(n, _, _)| (n.clone(), 0.0)).collect();
        Divergence {
            compared,
            ticks: 0,
            first_differing_tick: None,
            max_abs_difference,
            not_compared,
        }
    }

    /// Tick `tick`'s recorded and replayed commands. Equal means the same bits: a replay of the
    /// controller that made the recording is exact, not close.
    pub fn push(&mut self, tick: u64, recorded: &[f64], replayed: &[f64]) {
        self.ticks += 1;
        for (name, i, j) in &self.compared {
            let (a, b) = (recorded[*i], replayed[*j]);
            if a.to_bits() == b.to_bits() {
                continue;
            }
            if self.first_differing_tick.is_none() {
                self.first_differing_tick = Some(tick);
            }
            let d = (a - b).abs();
            let largest = self.max_abs_difference.entry(name.clone()).or_insert(0.0);
            // A NaN difference (a signal became non-finite) must show, not vanish in a max.
            if d.is_nan() || d > *largest {
                *largest = if d.is_nan() { f64::INFINITY } else { d };
            }
        }
    }

    pub fn identical(&self) -> bool {
        self.first_differing_tick.is_none()
    }

    /// `{"ticks", "first_differing_tick", "max_abs_difference", "not_compared"}`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "ticks": self.ticks,
            "first_differing_tick": self.first_differing_tick,
            "max_abs_difference": self.max_abs_difference,
            "not_compared": self.not_compared,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn identical_commands_have_no_first_differing_tick_and_zero_differences() {
        let mut d = Divergence::new(&names(&["u", "e"]), &names(&["u", "e"]));
        for k in 0..10 {
            let v = [k as f64 * 0.1, -(k as f64)];
            d.push(k, &v, &v);
        }
        assert_eq!(d.ticks, 10);
        assert!(d.identical());
        assert_eq!(d.max_abs_difference["u"], 0.0);
        assert_eq!(d.to_json()["first_differing_tick"], serde_json::Value::Null);
    }

    #[test]
    fn the_first_differing_tick_is_the_first_bit_that_differs_and_the_largest_difference_is_kept() {
        let mut d = Divergence::new(&names(&["u", "e"]), &names(&["e", "u"]));
        d.push(0, &[1.0, 2.0], &[2.0, 1.0]);
        // One ulp apart: different bits.
        d.push(1, &[1.0, 2.0], &[2.0, f64::from_bits(1.0f64.to_bits() + 1)]);
        d.push(2, &[1.0, 2.0], &[2.5, 1.0]);
        d.push(3, &[1.0, 2.0], &[2.25, 1.0]);
        assert_eq!(d.first_differing_tick, Some(1));
        assert_eq!(d.max_abs_difference["u"], f64::EPSILON);
        assert_eq!(d.max_abs_difference["e"], 0.5);
    }

    #[test]
    fn signals_of_one_command_only_are_listed_not_compared() {
        let d = Divergence::new(&names(&["u", "old_state"]), &names(&["u", "new_state"]));
        assert_eq!(d.not_compared, names(&["old_state", "new_state"]));
        assert_eq!(d.max_abs_difference.len(), 1);
    }

    #[test]
    fn a_command_that_became_nan_shows_an_infinite_difference() {
        let mut d = Divergence::new(&names(&["u"]), &names(&["u"]));
        d.push(4, &[1.0], &[f64::NAN]);
        assert_eq!(d.first_differing_tick, Some(4));
        assert_eq!(d.max_abs_difference["u"], f64::INFINITY);
    }
}
