//! A recording whose writer died (a killed logger leaves no summary, index or footer, and maybe
//! half a chunk) made whole again: every complete message and metadata record is copied into a
//! new file with summary and index.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::read::Options;

use crate::writer::RecordError;

pub struct Recovered {
    /// Messages kept, per topic.
    pub messages: BTreeMap<String, u64>,
    /// Why reading stopped before the end of the file, if it did.
    pub ended_by: Option<String>,
}

pub fn recover(source: &Path, target: &Path) -> Result<Recovered, RecordError> {
    let shown = source.display().to_string();
    let err = |e: mcap::McapError| RecordError::Mcap {
        path: shown.clone(),
        source: e,
    };
    let bytes = std::fs::read(source).map_err(|e| RecordError::Mcap {
        path: shown.clone(),
        source: e.into(),
    })?;
    let file = File::create(target).map_err(|source| RecordError::Create {
        path: target.display().to_string(),
        source,
    })?;
    let out_err = |e: mcap::McapError| RecordError::Mcap {
        path: target.display().to_string(),
        source: e,
    };
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("hil ", env!("CARGO_PKG_VERSION"), " (recovered)"))
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(BufWriter::new(file))
        .map_err(out_err)?;
    // Chunks are checked before anything is decompressed (see `plausible_prefix`); reading
    // stops at the first damaged one, and everything before it is kept.
    let (usable, damaged) = crate::reader::plausible_prefix(&bytes);
    let bytes = &bytes[..usable];
    let stream = mcap::MessageStream::new_with_options(bytes, Options::IgnoreEndMagic.into())
        .map_err(err)?;
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut messages: BTreeMap<String, u64> = BTreeMap::new();
    let mut ended_by = damaged;
    let mut sequence = 0u32;
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                ended_by.get_or_insert(e.to_string());
                break;
            }
        };
        let id = match channels.get(&message.channel.id) {
            Some(id) => *id,
            None => {
                let schema = match &message.channel.schema {
                    Some(s) => writer
                        .add_schema(&s.name, &s.encoding, &s.data)
                        .map_err(out_err)?,
                    None => 0,
                };
                let id = writer
                    .add_channel(
                        schema,
                        &message.channel.topic,
                        &message.channel.message_encoding,
                        &message.channel.metadata,
                    )
                    .map_err(out_err)?;
                channels.insert(message.channel.id, id);
                id
            }
        };
        sequence = sequence.wrapping_add(1);
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence,
                    log_time: message.log_time,
                    publish_time: message.publish_time,
                },
                &message.data,
            )
            .map_err(out_err)?;
        *messages.entry(message.channel.topic.clone()).or_default() += 1;
    }
    // Metadata records stand outside chunks; keep every complete one.
    if let Ok(reader) =
        mcap::read::LinearReader::new_with_options(bytes, Options::IgnoreEndMagic.into())
    {
        for record in reader {
            match record {
                Ok(mcap::records::Record::Metadata(m)) => {
                    writer.write_metadata(&m).map_err(out_err)?
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    writer.finish().map_err(out_err)?;
    Ok(Recovered { messages, ended_by })
}
