//! A recording in parts: the logger died while the loop ran and another continued in a further
//! file (`run.1.mcap`, `run.2.mcap`, …), starting with what the loop's publishers retained. The
//! parts overlap by design; merged, each tick of each stream is taken from the first part that
//! holds it, and the overlap is checked to be the same samples.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hil_plan::metrics::{Tracking, TrackingAccumulator};

use crate::Recording;

/// The file of part `n` of the recording whose first part is `first` (`n = 0` is `first`).
pub fn part_path(first: &Path, n: usize) -> PathBuf {
    if n == 0 {
        return first.to_path_buf();
    }
    let stem = first
        .file_stem()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    let ext = first
        .extension()
        .map_or_else(|| "mcap".into(), |e| e.to_string_lossy().into_owned());
    first.with_file_name(format!("{stem}.{n}.{ext}"))
}

/// One stream over every part.
#[derive(Debug, Clone, Default)]
pub struct MergedChannel {
    pub fields: Vec<String>,
    /// Increasing, each tick once.
    pub ticks: Vec<u64>,
    /// `columns[f][i]`: field f (`time_s`, then the signals) at `ticks[i]`.
    pub columns: Vec<Vec<f64>>,
    /// Ticks held by two parts whose samples differ (a continuation must repeat the samples
    /// its predecessor wrote, bit for bit).
    pub disagreements: u64,
    /// Ticks held by more than one part.
    pub overlap: u64,
}

impl MergedChannel {
    /// The runs of ticks in `0..end` that no part holds, as inclusive ranges.
    pub fn missing(&self, end: u64) -> Vec<(u64, u64)> {
        let mut missing = Vec::new();
        let mut expected = 0;
        for &tick in self.ticks.iter().take_while(|&&t| t < end) {
            if tick > expected {
                missing.push((expected, tick - 1));
            }
            expected = tick + 1;
        }
        if expected < end {
            missing.push((expected, end - 1));
        }
        missing
    }

    /// How many of the ticks `0..end` some part holds.
    pub fn held(&self, end: u64) -> u64 {
        self.ticks.partition_point(|&t| t < end) as u64
    }

    fn column(&self, field: usize) -> &[f64] {
        self.columns.get(field).map_or(&[], Vec::as_slice)
    }
}

/// The streams of a recording's parts, merged.
#[derive(Debug, Clone, Default)]
pub struct Merged {
    pub streams: BTreeMap<String, MergedChannel>,
}

impl Merged {
    /// Parts in order: the first recording, then each continuation.
    pub fn of(parts: &[Recording]) -> Merged {
        let mut streams: BTreeMap<String, MergedChannel> = BTreeMap::new();
        // The payload each merged tick was taken from, to compare the overlap with.
        let mut payloads: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
        for part in parts {
            for channel in &part.channels {
                let name = channel.stream().to_string();
                let merged = streams
                    .entry(name.clone())
                    .or_insert_with(|| MergedChannel {
                        fields: channel.fields.clone(),
                        columns: vec![Vec::new(); channel.fields.len()],
                        ..Default::default()
                    });
                let taken = payloads.entry(name).or_default();
                for (i, &tick) in channel.ticks.iter().enumerate() {
                    let payload = &channel.payloads[i];
                    match merged.ticks.binary_search(&tick) {
                        Ok(at) => {
                            merged.overlap += 1;
                            if taken[at] != *payload {
                                merged.disagreements += 1;
                            }
                        }
                        Err(at) => {
                            merged.ticks.insert(at, tick);
                            taken.insert(at, payload.clone());
                            for (f, column) in merged.columns.iter_mut().enumerate() {
                                column.insert(at, channel.columns[f][i]);
                            }
                        }
                    }
                }
            }
        }
        Merged { streams }
    }

    pub fn stream(&self, name: &str) -> Option<&MergedChannel> {
        self.streams.get(name)
    }

    /// The tracking error over the ticks both streams hold: `reference`'s signal `wanted`
    /// against `sensor`'s signal `measured` (signal indices, as in the plan's layouts).
    pub fn tracking(
        &self,
        signal: &str,
        (sensor, measured): (&str, usize),
        (reference, wanted): (&str, usize),
    ) -> Tracking {
        let mut tracking = TrackingAccumulator::new(signal);
        let (Some(s), Some(r)) = (self.stream(sensor), self.stream(reference)) else {
            return tracking.result();
        };
        let (s_values, r_values) = (s.column(measured + 1), r.column(wanted + 1));
        let mut j = 0;
        for (i, &tick) in s.ticks.iter().enumerate() {
            while j < r.ticks.len() && r.ticks[j] < tick {
                j += 1;
            }
            if j < r.ticks.len() && r.ticks[j] == tick {
                tracking.push(r_values[j], s_values[i]);
            }
        }
        tracking.result()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reader::Channel;

    fn channel(stream: &str, ticks: std::ops::Range<u64>, value: impl Fn(u64) -> f64) -> Channel {
        let ticks: Vec<u64> = ticks.collect();
        Channel {
            topic: format!("/hil/t/{stream}"),
            fields: vec!["time_s".into(), "x".into()],
            columns: vec![
                ticks.iter().map(|&t| t as f64 * 1e-3).collect(),
                ticks.iter().map(|&t| value(t)).collect(),
            ],
            payloads: ticks
                .iter()
                .map(|&t| value(t).to_le_bytes().to_vec())
                .collect(),
            log_times_ns: ticks.iter().map(|&t| t * 1_000_000).collect(),
            ticks,
            ..Default::default()
        }
    }

    fn part(channels: Vec<Channel>) -> Recording {
        Recording {
            channels,
            ..Default::default()
        }
    }

    #[test]
    fn a_continuation_is_the_next_numbered_file_beside_the_first() {
        let first = Path::new("runs/a/run.mcap");
        assert_eq!(part_path(first, 0), first);
        assert_eq!(part_path(first, 1), Path::new("runs/a/run.1.mcap"));
        assert_eq!(part_path(first, 2), Path::new("runs/a/run.2.mcap"));
    }

    #[test]
    fn overlapping_parts_merge_into_every_tick_once() {
        let x = |t: u64| t as f64 * 0.5;
        let merged = Merged::of(&[
            part(vec![channel("sensor", 0..1200, x)]),
            part(vec![channel("sensor", 1000..3000, x)]),
        ]);
        let sensor = merged.stream("sensor").unwrap();
        assert_eq!(sensor.ticks, (0..3000).collect::<Vec<_>>());
        assert_eq!(sensor.overlap, 200);
        assert_eq!(sensor.disagreements, 0);
        assert_eq!(sensor.column(1)[2999], 1499.5);
        assert!(sensor.missing(3000).is_empty());
        assert_eq!(sensor.held(3000), 3000);
        // The loop ran on past the last part.
        assert_eq!(sensor.missing(3005), vec![(3000, 3004)]);
    }

    #[test]
    fn a_gap_between_parts_and_a_differing_overlap_are_told() {
        let merged = Merged::of(&[
            part(vec![channel("sensor", 0..1000, |t| t as f64)]),
            part(vec![channel("sensor", 990..1005, |t| t as f64 + 1.0)]),
            part(vec![channel("sensor", 1500..2000, |t| t as f64)]),
        ]);
        let sensor = merged.stream("sensor").unwrap();
        assert_eq!(sensor.missing(2000), vec![(1005, 1499)]);
        assert_eq!(sensor.held(2000), 1505);
        assert_eq!(sensor.overlap, 10);
        assert_eq!(sensor.disagreements, 10);
    }

    #[test]
    fn tracking_over_the_merged_ticks_both_streams_hold() {
        // Errors 1, 1, 1 and then 3 on the continuation's own tick: rms sqrt(12 / 4).
        let merged = Merged::of(&[
            part(vec![
                channel("sensor", 0..2, |_| 0.0),
                channel("reference", 0..3, |_| 1.0),
            ]),
            part(vec![
                channel("sensor", 2..4, |_| 0.0),
                channel("reference", 2..4, |t| if t == 2 { 1.0 } else { 3.0 }),
            ]),
        ]);
        let t = merged.tracking("x", ("sensor", 0), ("reference", 0));
        assert_eq!(t.samples, 4);
        assert!((t.rms_error - 3.0f64.sqrt()).abs() < 1e-12);
        assert_eq!(t.max_abs_error, 3.0);
        assert_eq!(t.final_error, 3.0);
    }
}
