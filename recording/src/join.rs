//! A recording's parts joined into one file, as a logger that never died would have written
//! it: for tools that read one file, and for `hil replay`, which wants every tick from 0. Each
//! tick comes from the first part that holds it whole, with the parameter changes that part
//! wrote before it; the file says nothing of the parts, so that a lockstep loop's joined
//! recording is the same bytes as `hil run`'s.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hil_contract::{Frame, Layout, MAX_SIGNALS, Stream};

use mcap::read::ChunkFlattener;
use mcap::records::Record;

use crate::parts::part_path;
use crate::reader::{decode_parameter, plausible_prefix};
use crate::writer::{CDR_LITTLE_ENDIAN, CONTINUES, parameters_topic};
use crate::{RecordError, Recorder, RecordingError};

#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A part that does not fit the others (which continues which, their channels, its end).
    #[error("{path}: {detail}")]
    Part { path: String, detail: String },
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// What the joined file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Joined {
    pub parts: Vec<PathBuf>,
    /// Ticks written: `0..ticks` but for `missing`.
    pub ticks: u64,
    /// Tick ranges (inclusive) that no part holds whole.
    pub missing: Vec<(u64, u64)>,
    /// How the loop ended, from the last part.
    pub ended: String,
}

/// The parts of the recording whose first part is `first`: it and each `run.N.mcap` beside it.
pub fn parts_of(first: &Path) -> Vec<PathBuf> {
    (0..)
        .map(|n| part_path(first, n))
        .take_while(|p| p.exists())
        .collect()
}

/// One data channel of a recording: the stream, its signals, and which ticks a part holds.
#[derive(Debug, Clone, PartialEq)]
struct ChannelShape {
    stream: Stream,
    /// Field names after `tick` and `time_s`.
    signals: Vec<String>,
}

/// A part read for joining.
struct Part {
    path: String,
    bytes: Vec<u8>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    loop_name: String,
    /// By channel id, in id order (the order the recorder created them).
    channels: BTreeMap<u16, ChannelShape>,
    /// The ticks every channel holds: from the latest first tick to the earliest last one.
    whole: Option<(u64, u64)>,
}

impl Part {
    fn read(path: &Path) -> Result<Part, JoinError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| RecordingError::Read {
            path: shown.clone(),
            source,
        })?;
        if let (_, Some(detail)) = plausible_prefix(&bytes) {
            return Err(RecordingError::Mcap {
                path: shown,
                detail,
            }
            .into());
        }
        let mut part = Part {
            path: shown,
            bytes: Vec::new(),
            metadata: BTreeMap::new(),
            loop_name: String::new(),
            channels: BTreeMap::new(),
            whole: None,
        };
        let mut schemas: BTreeMap<u16, Vec<String>> = BTreeMap::new();
        let mut spans: BTreeMap<u16, (u64, u64)> = BTreeMap::new();
        let path = part.path.clone();
        each_record(&path, &bytes, |record| {
            match record {
                Record::Schema { header, data } => {
                    let text = String::from_utf8_lossy(&data).into_owned();
                    let signals = text
                        .lines()
                        .filter_map(|l| l.split_whitespace().nth(1))
                        .skip(2)
                        .map(str::to_string)
                        .collect();
                    schemas.insert(header.id, signals);
                }
                Record::Channel(channel) => {
                    if let Some((loop_name, stream)) = data_topic(&channel.topic) {
                        part.loop_name = loop_name.to_string();
                        let signals = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                        part.channels
                            .entry(channel.id)
                            .or_insert(ChannelShape { stream, signals });
                    }
                }
                Record::Metadata(m) => {
                    part.metadata.insert(m.name, m.metadata);
                }
                Record::Message { header, data }
                    if part.channels.contains_key(&header.channel_id) =>
                {
                    let tick = frame_tick(&data).ok_or("a stream's message without a tick")?;
                    let span = spans.entry(header.channel_id).or_insert((tick, tick));
                    span.0 = span.0.min(tick);
                    span.1 = span.1.max(tick);
                }
                _ => {}
            }
            Ok(())
        })?;
        // Ticks a channel without a message holds: none.
        part.whole = part
            .channels
            .keys()
            .map(|id| spans.get(id).copied())
            .collect::<Option<Vec<_>>>()
            .and_then(|each| {
                each.into_iter()
                    .reduce(|(a0, a1), (b0, b1)| (a0.max(b0), a1.min(b1)))
            })
            .filter(|(from, to)| from <= to);
        part.bytes = bytes;
        Ok(part)
    }

    fn file_name(&self) -> String {
        Path::new(&self.path)
            .file_name()
            .map_or_else(|| self.path.clone(), |n| n.to_string_lossy().into_owned())
    }

    fn bad(&self, detail: String) -> JoinError {
        JoinError::Part {
            path: self.path.clone(),
            detail,
        }
    }

    /// Writes this part's ticks `from..=to` and the changes it made at them, in its order.
    fn copy<W: std::io::Write + std::io::Seek>(
        &self,
        from: u64,
        to: u64,
        recorder: &mut Recorder<W>,
    ) -> Result<(), JoinError> {
        let parameters = parameters_topic(&self.loop_name);
        let mut parameter_channels = Vec::new();
        let mut failed: Option<JoinError> = None;
        each_record(&self.path, &self.bytes, |record| {
            match record {
                Record::Channel(channel) if channel.topic == parameters => {
                    parameter_channels.push(channel.id);
                }
                Record::Message { header, data } => {
                    let written = if parameter_channels.contains(&header.channel_id) {
                        let mut change = decode_parameter(&data)
                            .ok_or("a parameter change that does not decode")?;
                        if !(from..=to).contains(&change.tick) {
                            return Ok(());
                        }
                        change.time_ns = header.log_time;
                        recorder.write_parameter(&change)
                    } else if let Some(shape) = self.channels.get(&header.channel_id) {
                        let tick = frame_tick(&data).ok_or("a stream's message without a tick")?;
                        if !(from..=to).contains(&tick) {
                            return Ok(());
                        }
                        let values = frame_values(&data, shape.signals.len())
                            .ok_or("a stream's message that its schema does not fit")?;
                        recorder.write(shape.stream, &Frame::new(tick, header.log_time, &values))
                    } else {
                        return Ok(());
                    };
                    if let Err(e) = written {
                        failed = Some(e.into());
                        return Err("not written");
                    }
                }
                _ => {}
            }
            Ok(())
        })
        .map_err(|e| failed.take().unwrap_or(e))
    }
}

/// Every record of the file `path`, those in chunks included, in file order; `each` refuses
/// one with the reason.
fn each_record(
    path: &str,
    bytes: &[u8],
    mut each: impl FnMut(Record<'_>) -> Result<(), &'static str>,
) -> Result<(), JoinError> {
    let mcap_err = |detail: String| RecordingError::Mcap {
        path: path.to_string(),
        detail,
    };
    let records = ChunkFlattener::new(bytes).map_err(|e| mcap_err(e.to_string()))?;
    for record in records {
        each(record.map_err(|e| mcap_err(e.to_string()))?).map_err(|detail| JoinError::Part {
            path: path.to_string(),
            detail: detail.to_string(),
        })?;
    }
    Ok(())
}

/// `/hil/<loop>/<stream>` of a recorded stream.
fn data_topic(topic: &str) -> Option<(&str, Stream)> {
    let (loop_name, name) = topic.strip_prefix("/hil/")?.rsplit_once('/')?;
    let stream = Stream::LOGGED.into_iter().find(|s| s.name() == name)?;
    Some((loop_name, stream))
}

/// The tick of a stream's CDR message (`uint64 tick`, `float64 time_s`, the signals).
fn frame_tick(data: &[u8]) -> Option<u64> {
    if data.get(..4)? != CDR_LITTLE_ENDIAN {
        return None;
    }
    Some(u64::from_le_bytes(data.get(4..12)?.try_into().ok()?))
}

fn frame_values(data: &[u8], signals: usize) -> Option<Vec<f64>> {
    if data.len() != 4 + 8 + 8 + 8 * signals || signals > MAX_SIGNALS {
        return None;
    }
    Some(
        data[20..]
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap_or_default()))
            .collect(),
    )
}

/// Joins `parts` (the first recording, then each continuation in order) into `out`.
pub fn join(parts: &[PathBuf], out: &Path) -> Result<Joined, JoinError> {
    let read: Vec<Part> = parts
        .iter()
        .map(|p| Part::read(p))
        .collect::<Result<_, _>>()?;
    let Some(first) = read.first() else {
        return Err(JoinError::Part {
            path: out.display().to_string(),
            detail: "no parts to join".into(),
        });
    };
    check_chain(&read)?;
    let last = &read[read.len() - 1];
    let end = last.metadata.get("hil.end").ok_or_else(|| {
        last.bad("no end record (its logger died): `hil mcap recover` it first".into())
    })?;
    let ended = end.get("ended").cloned().unwrap_or_default();
    let end_ticks: u64 = end
        .get("ticks")
        .and_then(|t| t.parse().ok())
        .ok_or_else(|| last.bad("its end record has no tick count".into()))?;
    let layouts: Vec<(Stream, Layout)> = first
        .channels
        .values()
        .map(|c| (c.stream, Layout::new(c.signals.iter().map(String::as_str))))
        .collect();
    let channels: Vec<(Stream, &Layout)> = layouts.iter().map(|(s, l)| (*s, l)).collect();
    let loop_meta = first.metadata.get("hil.loop").cloned().unwrap_or_default();
    let mut recorder = Recorder::create(out, &first.loop_name, &channels, &loop_meta)?;
    let mut next = 0u64;
    let mut missing = Vec::new();
    for part in &read {
        let Some((holds_from, holds_to)) = part.whole else {
            continue;
        };
        let from = next.max(holds_from);
        if holds_to < from {
            continue;
        }
        if from > next {
            missing.push((next, from - 1));
        }
        part.copy(from, holds_to, &mut recorder)?;
        next = holds_to + 1;
    }
    if next < end_ticks {
        missing.push((next, end_ticks - 1));
    }
    recorder.finish(end_ticks, &ended, None)?;
    Ok(Joined {
        parts: parts.to_vec(),
        ticks: next,
        missing,
        ended,
    })
}

/// Each part after the first continues the one before it, with the same channels.
fn check_chain(parts: &[Part]) -> Result<(), JoinError> {
    let continues = |p: &Part| {
        p.metadata
            .get(CONTINUES)
            .and_then(|m| m.get("file"))
            .cloned()
    };
    if let Some(earlier) = continues(&parts[0]) {
        return Err(parts[0].bad(format!(
            "continues {earlier}: give the parts from the first on"
        )));
    }
    for pair in parts.windows(2) {
        let (before, part) = (&pair[0], &pair[1]);
        match continues(part) {
            Some(file) if file == before.file_name() => {}
            Some(file) => {
                return Err(part.bad(format!("continues {file}, not {}", before.file_name())));
            }
            None => {
                return Err(part.bad(format!(
                    "does not continue {} (it is a recording of its own)",
                    before.file_name()
                )));
            }
        }
        let shapes = |p: &Part| p.channels.values().cloned().collect::<Vec<_>>();
        if shapes(part) != shapes(&parts[0]) || part.loop_name != parts[0].loop_name {
            return Err(part.bad(format!(
                "its channels are not those of {}",
                parts[0].file_name()
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::writer::ParameterRecord;

    const DT_NS: u64 = 1_000_000;

    fn layouts() -> [(Stream, Layout); 2] {
        [
            (Stream::Reference, Layout::new(["position_m"])),
            (Stream::Sensor, Layout::new(["position_m", "current_a"])),
        ]
    }

    fn change(tick: u64) -> ParameterRecord {
        ParameterRecord {
            tick,
            time_ns: tick * DT_NS,
            name: "ctrl.kp_1_s".into(),
            old: tick as f64,
            new: tick as f64 + 1.0,
            unit: "1/s".into(),
            source: "hil set".into(),
        }
    }

    /// A recording of ticks `ticks` with the changes at `changes`, as a logger writes it:
    /// a tick's changes before its frames. `continues`: the part before it; `end`: its end
    /// record (`None`: its logger died).
    fn write(
        path: &Path,
        ticks: std::ops::Range<u64>,
        changes: &[u64],
        continues: Option<&str>,
        end: Option<(u64, Option<u64>)>,
    ) {
        let layouts = layouts();
        let channels: Vec<(Stream, &Layout)> = layouts.iter().map(|(s, l)| (*s, l)).collect();
        let meta = BTreeMap::from([("name".to_string(), "j".to_string())]);
        let mut recorder = Recorder::create(path, "j", &channels, &meta).unwrap();
        if let Some(earlier) = continues {
            recorder.write_continuation(earlier).unwrap();
        }
        for tick in ticks {
            for c in changes.iter().filter(|&&c| c == tick) {
                recorder.write_parameter(&change(*c)).unwrap();
            }
            let x = (tick as f64 * 0.37).sin();
            recorder
                .write(Stream::Reference, &Frame::new(tick, tick * DT_NS, &[x]))
                .unwrap();
            recorder
                .write(Stream::Sensor, &Frame::new(tick, tick * DT_NS, &[x, -x]))
                .unwrap();
        }
        match end {
            Some((ticks, first)) => recorder.finish(ticks, "complete", first).unwrap(),
            // A dead logger's file as `hil up` recovers it: every message and a summary, no
            // end record (dropping the writer writes its summary).
            None => drop(recorder),
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hil-join-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn joined_parts_are_the_bytes_of_one_unbroken_recording() {
        let dir = scratch("bytes");
        let (first, second, whole) = (dir.join("r.mcap"), dir.join("r.1.mcap"), dir.join("w.mcap"));
        // The dead logger wrote the change of tick 10 but not the tick; the next one has ticks
        // 6.. and the changes from its first tick on.
        write(&first, 0..10, &[3, 8, 10], None, None);
        write(
            &second,
            6..20,
            &[8, 10, 12],
            Some("r.mcap"),
            Some((20, Some(6))),
        );
        let parts = parts_of(&first);
        assert_eq!(parts, [first.clone(), second.clone()]);
        let joined = join(&parts, &whole).unwrap();
        assert_eq!((joined.ticks, joined.missing.as_slice()), (20, &[][..]));
        let unbroken = dir.join("u.mcap");
        write(&unbroken, 0..20, &[3, 8, 10, 12], None, Some((20, None)));
        assert!(
            std::fs::read(&whole).unwrap() == std::fs::read(&unbroken).unwrap(),
            "the joined file differs from one logger's"
        );
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn ticks_in_no_part_are_named_and_parts_out_of_order_refused() {
        let dir = scratch("gaps");
        let (first, second) = (dir.join("r.mcap"), dir.join("r.1.mcap"));
        write(&first, 0..10, &[], None, None);
        write(&second, 12..20, &[], Some("r.mcap"), Some((20, Some(12))));
        let joined = join(&[first.clone(), second.clone()], &dir.join("w.mcap")).unwrap();
        assert_eq!(joined.missing, [(10, 11)]);
        assert_eq!(joined.ticks, 20);

        let err = join(&[second.clone(), first.clone()], &dir.join("x.mcap")).unwrap_err();
        assert!(
            err.to_string()
                .ends_with("r.1.mcap: continues r.mcap: give the parts from the first on"),
            "{err}"
        );
        let alone = dir.join("other.mcap");
        write(&alone, 0..5, &[], None, Some((5, None)));
        let err = join(&[first, alone], &dir.join("y.mcap")).unwrap_err();
        assert!(
            err.to_string()
                .contains("other.mcap: does not continue r.mcap"),
            "{err}"
        );
        std::fs::remove_dir_all(dir).ok();
    }
}
