//! A frame on the network: little-endian, only the values it carries. The sender's clock
//! (`stamp_ns`) stays behind: it means nothing on another host, and the receiving gateway
//! stamps the sample when it publishes it there.
//!
//! `tick: u64 | time_ns: u64 | flags: u32 | len: u8 | values: len × f64`

use hil_contract::{Frame, MAX_SIGNALS};

const HEADER: usize = 8 + 8 + 4 + 1;

/// Bytes of the largest frame on the wire.
pub const MAX_ENCODED: usize = HEADER + 8 * MAX_SIGNALS;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("{got} bytes: shorter than a frame's {HEADER}-byte header")]
    Short { got: usize },
    #[error("claims {len} values, the contract allows {MAX_SIGNALS}")]
    TooLong { len: usize },
    #[error("{got} bytes where a frame of {len} values has {wanted}")]
    Length {
        got: usize,
        len: usize,
        wanted: usize,
    },
}

pub fn encode(frame: &Frame, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&frame.tick.to_le_bytes());
    out.extend_from_slice(&frame.time_ns.to_le_bytes());
    out.extend_from_slice(&frame.flags.to_le_bytes());
    let values = frame.values();
    out.push(values.len() as u8);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// The frame in `bytes`, checked whole: a sample the network garbled is refused, never read
/// partly. Its order and values are for the consumer's checks, as for any sample.
pub fn decode(bytes: &[u8]) -> Result<Frame, WireError> {
    if bytes.len() < HEADER {
        return Err(WireError::Short { got: bytes.len() });
    }
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let len = usize::from(bytes[20]);
    if len > MAX_SIGNALS {
        return Err(WireError::TooLong { len });
    }
    let wanted = HEADER + 8 * len;
    if bytes.len() != wanted {
        return Err(WireError::Length {
            got: bytes.len(),
            len,
            wanted,
        });
    }
    let mut values = [0.0; MAX_SIGNALS];
    for (i, v) in values.iter_mut().take(len).enumerate() {
        *v = f64::from_bits(u64_at(HEADER + 8 * i));
    }
    let mut frame = Frame::new(u64_at(0), u64_at(8), &values[..len]);
    frame.flags = u32::from_le_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_crosses_bit_for_bit() {
        let values = [1.5, -0.0, f64::MIN_POSITIVE, 1e300, -7.25e-12, 3.0];
        let mut frame = Frame::new(123_456_789_012, 987_654_321, &values);
        frame.flags = Frame::HELD;
        frame.stamp_ns = 42;
        let mut bytes = Vec::new();
        encode(&frame, &mut bytes);
        assert_eq!(bytes.len(), HEADER + 8 * values.len());
        let back = decode(&bytes).unwrap();
        assert_eq!(back.tick, frame.tick);
        assert_eq!(back.time_ns, frame.time_ns);
        assert_eq!(back.flags, frame.flags);
        assert_eq!(back.stamp_ns, 0, "the sender's clock stays behind");
        let bits = |f: &Frame| f.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&frame));
        let end = Frame::end(5000, 5_000_000);
        encode(&end, &mut bytes);
        assert!(decode(&bytes).unwrap().is_end());
    }

    #[test]
    fn a_garbled_frame_is_refused_whole() {
        let mut bytes = Vec::new();
        encode(&Frame::new(1, 2, &[1.0, 2.0]), &mut bytes);
        assert_eq!(
            decode(&bytes[..bytes.len() - 1]),
            Err(WireError::Length {
                got: HEADER + 15,
                len: 2,
                wanted: HEADER + 16
            })
        );
        assert_eq!(decode(&bytes[..5]), Err(WireError::Short { got: 5 }));
        let mut long = bytes.clone();
        long[20] = 17;
        assert_eq!(decode(&long), Err(WireError::TooLong { len: 17 }));
        // Every truncation and every length byte either decodes whole or is refused.
        for cut in 0..bytes.len() {
            let _ = decode(&bytes[..cut]);
        }
        for len in 0..=255u8 {
            let mut b = bytes.clone();
            b[20] = len;
            let _ = decode(&b);
        }
    }
}
