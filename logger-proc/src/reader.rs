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

#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub path: String,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub channels: Vec<Channel>,
    /// Whether the file ends with a summary and index (a crashed writer leaves none).
    pub has_summary: bool,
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

impl Recording {
    /// The loop that made this recording, rebuilt from its `hil.loop` metadata.
    pub fn loop_models(&self) -> Result<hil_loop::LoopModels, RecordingError> {
        let bad = |detail: String| RecordingError::Mcap {
            path: self.path.clone(),
            detail,
        };
        let toml = self
            .loop_metadata()
            .and_then(|m| m.get("config_toml"))
            .ok_or_else(|| bad("no hil.loop metadata with the loop's configuration".into()))?;
        let file: hil_services::settings::LoopFile =
            hil_services::settings::parse_toml(toml, "hil.loop config_toml")
                .map_err(|e| bad(e.to_string()))?;
        let config = hil_loop::LoopConfig::from_file(&file).map_err(|e| bad(e.to_string()))?;
        hil_loop::LoopModels::build(config).map_err(|e| bad(e.to_string()))
    }
}
