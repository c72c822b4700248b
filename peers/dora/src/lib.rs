//! What the ping and pong nodes share: the message layout and their parameters.
//!
//! A message is `size` bytes whose first eight are the sequence number (little-endian u64); the
//! rest is whatever the buffer dora hands out holds, never written, as the iceoryx2 ping-pong of
//! `hil bench` stamps only the header of its loaned blocks. The Arrow framing dora puts around
//! the bytes (headers and a validity bitmap) is dora's to write, and it does, on every send.

use anyhow::{Context, bail};
use dora_node_api::{DoraArray, Event};

/// The message size in bytes, at least the header.
pub const SIZE: &str = "HIL_DORA_SIZE";
/// Round trips measured, after `warmup(rounds)` more that are not.
pub const ROUNDS: &str = "HIL_DORA_ROUNDS";
/// Where ping writes the measured round trips, little-endian u64 nanoseconds.
pub const OUT: &str = "HIL_DORA_OUT";

/// The sequence number's bytes at the start of every message.
pub const HEADER: usize = 8;

/// Unmeasured round trips before the measured ones, as in the project's own ping-pong.
pub fn warmup(rounds: u64) -> u64 {
    (rounds / 10).max(100)
}

/// The environment variable `name`, parsed, or why it cannot be.
pub fn env<T>(name: &str) -> anyhow::Result<T>
where
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    let raw = std::env::var(name).with_context(|| format!("{name} is not set"))?;
    raw.parse()
        .map_err(|e| anyhow::anyhow!("{name}={raw:?} is invalid: {e}"))
}

/// The message size from [`SIZE`], checked to hold the header.
pub fn size() -> anyhow::Result<usize> {
    let size: usize = env(SIZE)?;
    if size < HEADER {
        bail!("{SIZE}={size} is invalid: a message holds at least the {HEADER}-byte header");
    }
    Ok(size)
}

/// An input's payload as the bytes it was sent as, borrowed from dora's buffer (shared memory
/// from the zero-copy threshold on), with its sequence number.
pub fn payload(data: &DoraArray) -> anyhow::Result<(&[u8], u64)> {
    let bytes: &[u8] = data
        .try_into()
        .map_err(|e| anyhow::anyhow!("an input is not raw bytes ({}): {e}", data.type_name()))?;
    let header = bytes
        .first_chunk::<HEADER>()
        .with_context(|| format!("an input of {} bytes has no header", bytes.len()))?;
    Ok((bytes, u64::from_le_bytes(*header)))
}

/// Writes the header into a buffer dora allocated and leaves the rest alone. The buffer is a
/// message, at least [`HEADER`] bytes long: [`size`] and [`payload`] see to that.
pub fn write_header(buffer: &mut [u8], seq: u64) {
    buffer[..HEADER].copy_from_slice(&seq.to_le_bytes());
}

/// A one-line description of an event a node did not expect, for its error.
pub fn describe(event: &Event) -> String {
    match event {
        Event::Input { id, data, .. } => format!("input `{id}` ({} elements)", data.len()),
        Event::Stop(cause) => format!("stop ({cause:?})"),
        Event::InputClosed { id } => format!("input `{id}` closed"),
        Event::NodeFailed { error, .. } => format!("the other node failed: {error}"),
        Event::Error(e) => format!("dora error: {e}"),
        other => format!("{other:?}"),
    }
}
