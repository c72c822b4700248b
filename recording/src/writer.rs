//! Writes frames of a loop's streams into an MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use hil_contract::{Frame, Layout, Stream};
use mcap::records::MessageHeader;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: cannot create: {source}")]
    Create {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Mcap {
        path: String,
        source: mcap::McapError,
    },
    #[error("{path}: no channel for the {stream} stream")]
    NoChannel { path: String, stream: Stream },
}

/// Target size of a chunk before compression. Smaller chunks bound what a crash can lose; larger
/// ones compress better. 256 KiB is about 1400 ticks of the EMPS loop's four streams.
const CHUNK_BYTES: u64 = 256 * 1024;

/// Metadata of a recording that continues another (`file`), whose logger died.
pub const CONTINUES: &str = "hil.continues";

pub const CDR_LITTLE_ENDIAN: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `hil.end` of a loop that ran every tick it was meant to (the same from `hil run` and from
/// the logger, so that lockstep recordings stay byte-identical).
pub const ENDED_COMPLETE: &str = "complete";

pub fn topic(loop_name: &str, stream: Stream) -> String {
    format!("/hil/{loop_name}/{stream}")
}

pub fn schema_name(stream: Stream) -> String {
    let mut name = stream.name().to_string();
    name[..1].make_ascii_uppercase();
    format!("hil_msgs/msg/{name}")
}

/// The ros2msg definition of a stream: tick, time, then the layout's signals.
pub fn schema_text(layout: &Layout) -> String {
    let mut text = String::from("uint64 tick\nfloat64 time_s\n");
    for name in layout.names() {
        text.push_str("float64 ");
        text.push_str(name);
        text.push('\n');
    }
    text
}

/// The topic of a loop's parameter changes: one message per change made.
pub fn parameters_topic(loop_name: &str) -> String {
    format!("/hil/{loop_name}/parameters")
}

/// Floats first, then the strings: no CDR padding between fields.
pub const PARAMETERS_SCHEMA: &str = "uint64 tick\nfloat64 time_s\nfloat64 old\nfloat64 new\n\
                                     string name\nstring unit\nstring source\n";

/// A parameter change as a recording holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterRecord {
    /// The change acts from this tick's command on.
    pub tick: u64,
    pub time_ns: u64,
    /// `ctrl.<parameter>`
    pub name: String,
    pub old: f64,
    pub new: f64,
    pub unit: String,
    /// `schedule` or `hil set`
    pub source: String,
}

impl ParameterRecord {
    /// A change the controller made, at its tick's time.
    pub fn of(change: &hil_contract::parameters::ParameterChange, dt_ns: u64) -> Self {
        ParameterRecord {
            tick: change.tick,
            time_ns: change.tick * dt_ns,
            name: change.name.as_str().to_string(),
            old: change.old,
            new: change.new,
            unit: change.unit.as_str().to_string(),
            source: change.source().name().to_string(),
        }
    }

    /// The CDR message, encapsulation header first, into `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&CDR_LITTLE_ENDIAN);
        out.extend_from_slice(&self.tick.to_le_bytes());
        out.extend_from_slice(&(self.time_ns as f64 * 1e-9).to_le_bytes());
        out.extend_from_slice(&self.old.to_le_bytes());
        out.extend_from_slice(&self.new.to_le_bytes());
        for (i, text) in [&self.name, &self.unit, &self.source]
            .into_iter()
            .enumerate()
        {
            if i > 0 {
                // A CDR string's length is 4-aligned from the start of the message.
                while !(out.len() - 4).is_multiple_of(4) {
                    out.push(0);
                }
            }
            out.extend_from_slice(&(text.len() as u32 + 1).to_le_bytes());
            out.extend_from_slice(text.as_bytes());
            out.push(0);
        }
    }
}

pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<Stream, (u16, usize)>,
    parameters: u16,
    sequence: u32,
    buffer: Vec<u8>,
    path: String,
    counts: BTreeMap<Stream, u64>,
}

impl Recorder<BufWriter<File>> {
    pub fn create(
        path: &Path,
        loop_name: &str,
        streams: &[(Stream, &Layout)],
        metadata: &BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let shown = path.display().to_string();
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: shown.clone(),
            source,
        })?;
        Recorder::new(BufWriter::new(file), &shown, loop_name, streams, metadata)
    }
}

impl<W: Write + Seek> Recorder<W> {
    pub fn new(
        sink: W,
        path: &str,
        loop_name: &str,
        streams: &[(Stream, &Layout)],
        metadata: &BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let mcap_err = |source| RecordError::Mcap {
            path: path.to_string(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("hil ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // Compression threads would compete with the loop for the machine's cores.
            .compression_threads(0)
            .chunk_size(Some(CHUNK_BYTES))
            .create(sink)
            .map_err(mcap_err)?;
        let mut channels = BTreeMap::new();
        for (stream, layout) in streams {
            let schema = writer
                .add_schema(
                    &schema_name(*stream),
                    "ros2msg",
                    schema_text(layout).as_bytes(),
                )
                .map_err(mcap_err)?;
            let channel = writer
                .add_channel(schema, &topic(loop_name, *stream), "cdr", &BTreeMap::new())
                .map_err(mcap_err)?;
            channels.insert(*stream, (channel, layout.len()));
        }
        let schema = writer
            .add_schema(
                "hil_msgs/msg/Parameter",
                "ros2msg",
                PARAMETERS_SCHEMA.as_bytes(),
            )
            .map_err(mcap_err)?;
        let parameters = writer
            .add_channel(
                schema,
                &parameters_topic(loop_name),
                "cdr",
                &BTreeMap::new(),
            )
            .map_err(mcap_err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "hil.loop".to_string(),
                metadata: metadata.clone(),
            })
            .map_err(mcap_err)?;
        Ok(Recorder {
            writer,
            channels,
            parameters,
            sequence: 0,
            buffer: Vec::with_capacity(8 * 20),
            path: path.to_string(),
            counts: BTreeMap::new(),
        })
    }

    pub fn write(&mut self, stream: Stream, frame: &Frame) -> Result<(), RecordError> {
        let Some(&(channel_id, signals)) = self.channels.get(&stream) else {
            return Err(RecordError::NoChannel {
                path: self.path.clone(),
                stream,
            });
        };
        self.buffer.clear();
        self.buffer.extend_from_slice(&CDR_LITTLE_ENDIAN);
        self.buffer.extend_from_slice(&frame.tick.to_le_bytes());
        self.buffer
            .extend_from_slice(&(frame.time_ns as f64 * 1e-9).to_le_bytes());
        for v in &frame.values[..signals] {
            self.buffer.extend_from_slice(&v.to_le_bytes());
        }
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: frame.time_ns,
            publish_time: frame.time_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        *self.counts.entry(stream).or_default() += 1;
        Ok(())
    }

    /// A change of a parameter, before the frames of its tick.
    pub fn write_parameter(&mut self, change: &ParameterRecord) -> Result<(), RecordError> {
        change.encode(&mut self.buffer);
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: self.parameters,
            sequence: self.sequence,
            log_time: change.time_ns,
            publish_time: change.time_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Messages written per stream so far.
    pub fn counts(&self) -> &BTreeMap<Stream, u64> {
        &self.counts
    }

    /// Records how the loop ended (metadata `hil.end`: `ticks`, `ended`), writes the summary and
    /// index that let readers seek, and flushes.
    /// Says that this recording continues `earlier`, whose logger died while the loop ran.
    pub fn write_continuation(&mut self, earlier: &str) -> Result<(), RecordError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: CONTINUES.to_string(),
                metadata: BTreeMap::from([("file".to_string(), earlier.to_string())]),
            })
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Ends the recording: `ticks` is the tick after the last whole one, `first_tick` where a
    /// continuation began.
    pub fn finish(
        mut self,
        ticks: u64,
        ended: &str,
        first_tick: Option<u64>,
    ) -> Result<(), RecordError> {
        let path = self.path.clone();
        let mcap_err = |source| RecordError::Mcap { path, source };
        let mut end = BTreeMap::from([
            ("ticks".to_string(), ticks.to_string()),
            ("ended".to_string(), ended.to_string()),
        ]);
        if let Some(first) = first_tick {
            end.insert("first_tick".to_string(), first.to_string());
        }
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: "hil.end".to_string(),
                metadata: end,
            })
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        self.writer.finish().map_err(mcap_err)?;
        let mut sink = self.writer.into_inner();
        sink.flush().map_err(|e| RecordError::Mcap {
            path: self.path.clone(),
            source: e.into(),
        })?;
        Ok(())
    }
}
