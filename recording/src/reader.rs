//! Reads recordings back into columns: for `hil mcap info`, for tests, and for identification
//! from a recording (`<stream>.<field>` columns).

use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a readable MCAP file: {detail}")]
    Mcap { path: String, detail: String },
    #[error("{path}: channel {topic}: {detail}")]
    Message {
        path: String,
        topic: String,
        detail: String,
    },
}

/// One channel's messages as columns.
#[derive(Debug, Clone, Default)]
pub struct Channel {
    pub topic: String,
    pub schema: String,
    /// Field names after `tick` (`time_s`, then the signals).
    pub fields: Vec<String>,
    pub ticks: Vec<u64>,
    /// `columns[f][i]`: field f of message i.
    pub columns: Vec<Vec<f64>>,
    /// The raw CDR payloads, for byte-level comparisons.
    pub payloads: Vec<Vec<u8>>,
    pub log_times_ns: Vec<u64>,
}

impl Channel {
    /// The stream's name: the last element of the topic.
    pub fn stream(&self) -> &str {
        self.topic.rsplit('/').next().unwrap_or(&self.topic)
    }

    pub fn column(&self, field: &str) -> Option<&[f64]> {
        self.fields
            .iter()
            .position(|f| f == field)
            .map(|i| self.columns[i].as_slice())
    }

    /// Ticks missing between the first and the last, and ticks seen more than once.
    pub fn gaps_and_repeats(&self) -> (Vec<(u64, u64)>, u64) {
        let mut gaps = Vec::new();
        let mut repeats = 0;
        for pair in self.ticks.windows(2) {
            if pair[1] == pair[0] {
                repeats += 1;
            } else if pair[1] > pair[0] + 1 {
                gaps.push((pair[0] + 1, pair[1] - 1));
            } else if pair[1] < pair[0] {
                repeats += 1;
            }
        }
        (gaps, repeats)
    }
}

/// The largest chunk a reader decompresses. The MCAP library allocates whatever a chunk header
/// claims; a damaged header would ask for exabytes and abort the process.
pub const MAX_CHUNK_BYTES: u64 = 256 * 1024 * 1024;

/// Walks the file's record framing without decompressing anything and returns how many bytes
/// from the start hold only plausible records, with the reason it stopped early, if it did.
/// A chunk is implausible when it claims more than [`MAX_CHUNK_BYTES`] uncompressed, or more
/// than a 1000-fold expansion of its compressed records (zstd and lz4 do not do that on
/// anything a logger writes).
pub fn plausible_prefix(bytes: &[u8]) -> (usize, Option<String>) {
    const CHUNK: u8 = 0x06;
    let u64_at = |at: usize| -> Option<u64> {
        bytes
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    };
    let u32_at = |at: usize| -> Option<u32> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
    };
    let mut at = 8; // magic
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let Some(len) = u64_at(at + 1) else { break };
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else {
            return (
                at,
                Some(format!("a record at byte {at} claims {len} bytes")),
            );
        };
        if op == CHUNK {
            // start time, end time, uncompressed size, crc, compression name, records length
            let uncompressed = u64_at(body + 16).unwrap_or(0);
            let name_len = u32_at(body + 28).unwrap_or(0) as usize;
            let name = bytes
                .get(body + 32..body + 32 + name_len)
                .unwrap_or_default();
            let compressed = u64_at(body + 32 + name_len).unwrap_or(0);
            let damaged = |what: &str| Some(format!("the chunk at byte {at} is damaged: {what}"));
            if uncompressed > MAX_CHUNK_BYTES || uncompressed > 1000 * compressed.max(1024) {
                return (
                    at,
                    damaged(&format!("it claims {uncompressed} bytes from {compressed}")),
                );
            }
            // The library also trusts the record lengths inside a chunk; check them on a
            // bounded decompression of what this product writes (zstd or none).
            let records_at = body + 40 + name_len;
            let Some(records) = usize::try_from(compressed)
                .ok()
                .and_then(|c| bytes.get(records_at..records_at.checked_add(c)?))
            else {
                break; // truncated: the library reports it
            };
            let inner = match name {
                b"zstd" => match zstd::bulk::decompress(records, uncompressed as usize) {
                    Ok(inner) => inner,
                    Err(_) => return (at, damaged("its zstd data does not decompress")),
                },
                b"" => records.to_vec(),
                _ => Vec::new(),
            };
            let mut inner_at = 0;
            while inner_at + 9 <= inner.len() {
                let len = u64::from_le_bytes(
                    inner[inner_at + 1..inner_at + 9]
                        .try_into()
                        .expect("8 bytes"),
                );
                match usize::try_from(len)
                    .ok()
                    .and_then(|l| (inner_at + 9).checked_add(l))
                {
                    Some(next) if next <= inner.len() => inner_at = next,
                    _ => return (at, damaged("a record inside it overruns the chunk")),
                }
            }
        }
        if end > bytes.len() {
            break; // a truncated last record: the library reports it
        }
        at = end;
    }
    (bytes.len(), None)
}

#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub path: String,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub channels: Vec<Channel>,
    /// Whether the file ends with a summary and index (a crashed writer leaves none).
    pub has_summary: bool,
    /// The parameter changes, in the order recorded.
    pub parameters: Vec<crate::writer::ParameterRecord>,
}

impl Recording {
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| RecordingError::Read {
            path: shown.clone(),
            source,
        })?;
        Recording::parse(&bytes, &shown)
    }

    pub fn parse(bytes: &[u8], path: &str) -> Result<Recording, RecordingError> {
        let mcap_err = |e: mcap::McapError| RecordingError::Mcap {
            path: path.to_string(),
            detail: e.to_string(),
        };
        let mut recording = Recording {
            path: path.to_string(),
            ..Default::default()
        };
        recording.has_summary = matches!(mcap::Summary::read(bytes), Ok(Some(_)));
        if let (_, Some(detail)) = plausible_prefix(bytes) {
            return Err(RecordingError::Mcap {
                path: path.to_string(),
                detail,
            });
        }
        let mut by_channel: BTreeMap<u16, usize> = BTreeMap::new();
        for record in mcap::read::LinearReader::new(bytes).map_err(mcap_err)? {
            let record = record.map_err(mcap_err)?;
            if let mcap::records::Record::Metadata(m) = record {
                recording
                    .metadata
                    .insert(m.name.clone(), m.metadata.clone());
            }
        }
        for message in mcap::MessageStream::new(bytes).map_err(mcap_err)? {
            let message = message.map_err(mcap_err)?;
            if message.channel.topic.ends_with("/parameters") {
                let change =
                    decode_parameter(&message.data).ok_or_else(|| RecordingError::Message {
                        path: path.to_string(),
                        topic: message.channel.topic.clone(),
                        detail: format!(
                            "a parameter change of {} bytes that does not decode",
                            message.data.len()
                        ),
                    })?;
                recording.parameters.push(change);
                continue;
            }
            let index = *by_channel.entry(message.channel.id).or_insert_with(|| {
                let schema = message
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| String::from_utf8_lossy(&s.data).into_owned())
                    .unwrap_or_default();
                let fields: Vec<String> = schema
                    .lines()
                    .filter_map(|l| l.split_whitespace().nth(1))
                    .skip(1)
                    .map(str::to_string)
                    .collect();
                recording.channels.push(Channel {
                    topic: message.channel.topic.clone(),
                    schema,
                    columns: vec![Vec::new(); fields.len()],
                    fields,
                    ..Default::default()
                });
                recording.channels.len() - 1
            });
            let channel = &mut recording.channels[index];
            let data = &message.data;
            let expected = 4 + 8 + 8 * channel.fields.len();
            if data.len() != expected || data[..4] != crate::writer::CDR_LITTLE_ENDIAN {
                return Err(RecordingError::Message {
                    path: path.to_string(),
                    topic: channel.topic.clone(),
                    detail: format!(
                        "message of {} bytes, the schema needs {expected}",
                        data.len()
                    ),
                });
            }
            let word = |i: usize| -> [u8; 8] {
                let mut b = [0u8; 8];
                b.copy_from_slice(&data[4 + 8 * i..12 + 8 * i]);
                b
            };
            channel.ticks.push(u64::from_le_bytes(word(0)));
            for f in 0..channel.fields.len() {
                channel.columns[f].push(f64::from_le_bytes(word(f + 1)));
            }
            channel.payloads.push(data.to_vec());
            channel.log_times_ns.push(message.log_time);
        }
        Ok(recording)
    }

    pub fn channel(&self, stream: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.stream() == stream)
    }

    /// Loop metadata written by the recorder.
    pub fn loop_metadata(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get("hil.loop")
    }
}

/// A parameter change's CDR message (see [`crate::writer::PARAMETERS_SCHEMA`]).
pub(crate) fn decode_parameter(data: &[u8]) -> Option<crate::writer::ParameterRecord> {
    if data.get(..4)? != crate::writer::CDR_LITTLE_ENDIAN {
        return None;
    }
    let body = &data[4..];
    let word = |at: usize| -> Option<[u8; 8]> { body.get(at..at + 8)?.try_into().ok() };
    let mut at: usize = 32;
    let mut text = || -> Option<String> {
        at = at.next_multiple_of(4);
        let len = u32::from_le_bytes(body.get(at..at + 4)?.try_into().ok()?) as usize;
        let bytes = body.get(at + 4..at + 4 + len)?;
        at += 4 + len;
        let (nul, chars) = bytes.split_last()?;
        (*nul == 0).then(|| String::from_utf8(chars.to_vec()).ok())?
    };
    let (name, unit, source) = (text()?, text()?, text()?);
    Some(crate::writer::ParameterRecord {
        tick: u64::from_le_bytes(word(0)?),
        time_ns: (f64::from_le_bytes(word(8)?) * 1e9).round() as u64,
        old: f64::from_le_bytes(word(16)?),
        new: f64::from_le_bytes(word(24)?),
        name,
        unit,
        source,
    })
}

impl Recording {
    /// The plan of the loop that made this recording, from its `hil.loop` metadata.
    pub fn plan(&self) -> Result<hil_plan::Plan, RecordingError> {
        let bad = |detail: String| RecordingError::Mcap {
            path: self.path.clone(),
            detail,
        };
        let toml = self
            .loop_metadata()
            .and_then(|m| m.get("config_toml"))
            .ok_or_else(|| bad("no hil.loop metadata with the loop's configuration".into()))?;
        let mut file: hil_plan::settings::LoopFile =
            hil_plan::settings::parse_toml(toml, "hil.loop config_toml")
                .map_err(|e| bad(e.to_string()))?;
        // A recorded configuration is resolved: its rate is the loop's, whatever the rig's own.
        file.rate_given = true;
        hil_plan::Plan::of_file(&file).map_err(|e| bad(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::writer::ParameterRecord;

    #[test]
    fn a_parameter_change_reads_back_as_written_whatever_its_strings_lengths() {
        for (name, unit) in [
            ("ctrl.kp_1_s", "1/s"),
            ("ctrl.k3", ""),
            ("ctrl.kv_v_s_m", "V·s/m"),
        ] {
            let change = ParameterRecord {
                tick: 2000,
                time_ns: 2_000_000_000,
                name: name.into(),
                old: 160.18,
                new: 200.0,
                unit: unit.into(),
                source: "hil set".into(),
            };
            let mut bytes = Vec::new();
            change.encode(&mut bytes);
            assert_eq!(decode_parameter(&bytes), Some(change.clone()), "{name}");
            assert_eq!(
                decode_parameter(&bytes[..bytes.len() - 1]),
                None,
                "truncated"
            );
        }
    }
}
