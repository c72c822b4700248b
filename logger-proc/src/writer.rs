//! Writes frames of a loop's streams into an MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use hil_services::{Frame, Layout, Stream};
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

/// Target size of a compressed chunk. Smaller chunks bound what a crash can lose; larger ones
/// compress better. 256 KiB is about two seconds of a 10 kHz loop's four streams.
const CHUNK_BYTES: u64 = 256 * 1024;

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

pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<Stream, (u16, usize)>,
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
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "hil.loop".to_string(),
                metadata: metadata.clone(),
            })
            .map_err(mcap_err)?;
        Ok(Recorder {
            writer,
            channels,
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

    /// Messages written per stream so far.
    pub fn counts(&self) -> &BTreeMap<Stream, u64> {
        &self.counts
    }

    /// Records how the loop ended (metadata `hil.end`: `ticks`, `ended`), writes the summary and
    /// index that let readers seek, and flushes.
    pub fn finish(mut self, ticks: u64, ended: &str) -> Result<(), RecordError> {
        let path = self.path.clone();
        let mcap_err = |source| RecordError::Mcap { path, source };
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: "hil.end".to_string(),
                metadata: BTreeMap::from([
                    ("ticks".to_string(), ticks.to_string()),
                    ("ended".to_string(), ended.to_string()),
                ]),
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
