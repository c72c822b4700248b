//! The drive link's one frame: fixed size, little-endian, CRC-32 at the end. Every message
//! kind uses the same layout so that a decoder has one path to get right and a fuzzer one
//! surface to cover; `docs/drive-link.md` gives the meaning of each field per kind.

use hil_contract::MAX_SIGNALS;

pub const MAGIC: [u8; 4] = *b"HILD";
pub const PROTOCOL_VERSION: u8 = 1;
/// Bytes of a frame on the wire, checksum included.
pub const FRAME_BYTES: usize = 204;
const BODY_BYTES: usize = FRAME_BYTES - 4;
const VALUES_AT: usize = 72;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Bridge → drive: a new session with the cycle time, mode and watchdog.
    Configure = 1,
    /// Drive → bridge: the session is accepted; names the rig and its signal counts.
    ConfigureAck = 2,
    /// Bridge → drive, acyclic: a controlword before the cycle starts.
    Control = 3,
    /// Drive → bridge, acyclic: the statusword after a Control.
    State = 4,
    /// Bridge → drive: start cycling; the next feedback is cycle 0.
    Start = 5,
    /// Bridge → drive, cyclic: the command answering feedback `seq`.
    Command = 6,
    /// Drive → bridge, cyclic: what the drive measured at cycle `seq`.
    Feedback = 7,
    /// Bridge → drive: end of the session; the drive disables and idles.
    Stop = 8,
    /// Drive → bridge: the session ended; nothing of it follows.
    StopAck = 9,
}

impl Kind {
    fn from_u8(v: u8) -> Option<Kind> {
        Some(match v {
            1 => Kind::Configure,
            2 => Kind::ConfigureAck,
            3 => Kind::Control,
            4 => Kind::State,
            5 => Kind::Start,
            6 => Kind::Command,
            7 => Kind::Feedback,
            8 => Kind::Stop,
            9 => Kind::StopAck,
            _ => return None,
        })
    }
}

/// One frame, decoded. Fields a kind does not use are zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFrame {
    pub kind: Kind,
    pub session: u32,
    /// Controlword (0x6040) from the bridge, statusword (0x6041) from the drive.
    pub word: u16,
    /// Modes of operation (0x6060) / modes of operation display (0x6061).
    pub mode: i8,
    /// Cyclic frames: the tick. Configure: the cycle time in ns.
    pub seq: u64,
    /// The sender's monotonic clock when it sent the frame.
    pub stamp_ns: u64,
    /// Feedback: `stamp_ns` of the last command the drive received.
    pub echo_ns: u64,
    /// Feedback: how long the drive held that command before sending this frame, so that
    /// the bridge gets the round trip without a shared clock.
    pub hold_ns: u64,
    /// Feedback: the tick of the command applied over the cycle that just ended, -1 for none.
    /// Configure: the watchdog in cycles.
    pub applied: i64,
    /// Error code (0x603F); 0 when there is no fault.
    pub error_code: u16,
    /// Feedback: commands the drive did not have by its deadline, since the start.
    pub missed: u32,
    /// Feedback: commands that came after their deadline and were discarded, since the start.
    pub late: u32,
    /// How many of `values` are used.
    pub len: u8,
    /// Command: target torque (0x6071) first, in the rig's input unit, then further inputs.
    /// Feedback: the rig's sensor signals in its layout's order (position actual 0x6064 …).
    /// Configure: deadline fraction, master timeout in s, command inputs. ConfigureAck: the
    /// rig name.
    pub values: [f64; MAX_SIGNALS],
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("frame of {0} bytes, the link uses {FRAME_BYTES}")]
    Size(usize),
    #[error("not a drive-link frame (magic {0:02x?})")]
    Magic([u8; 4]),
    #[error("protocol version {0}, this build speaks {PROTOCOL_VERSION}")]
    Version(u8),
    #[error("checksum mismatch")]
    Checksum,
    #[error("unknown frame kind {0}")]
    Kind(u8),
    #[error("frame claims {0} values, the link carries at most {MAX_SIGNALS}")]
    Length(u8),
    #[error("value {index} is not finite")]
    NotFinite { index: usize },
}

impl LinkFrame {
    pub fn new(kind: Kind, session: u32) -> Self {
        LinkFrame {
            kind,
            session,
            word: 0,
            mode: 0,
            seq: 0,
            stamp_ns: 0,
            echo_ns: 0,
            hold_ns: 0,
            applied: 0,
            error_code: 0,
            missed: 0,
            late: 0,
            len: 0,
            values: [0.0; MAX_SIGNALS],
        }
    }

    pub fn values(&self) -> &[f64] {
        &self.values[..usize::from(self.len).min(MAX_SIGNALS)]
    }

    pub fn with_values(mut self, values: &[f64]) -> Self {
        let n = values.len().min(MAX_SIGNALS);
        self.values = [0.0; MAX_SIGNALS];
        self.values[..n].copy_from_slice(&values[..n]);
        self.len = n as u8;
        self
    }

    pub fn encode(&self) -> [u8; FRAME_BYTES] {
        let mut b = [0u8; FRAME_BYTES];
        b[0..4].copy_from_slice(&MAGIC);
        b[4] = PROTOCOL_VERSION;
        b[5] = self.kind as u8;
        b[6] = self.len;
        b[8..12].copy_from_slice(&self.session.to_le_bytes());
        b[12..14].copy_from_slice(&self.word.to_le_bytes());
        b[14] = self.mode as u8;
        b[16..24].copy_from_slice(&self.seq.to_le_bytes());
        b[24..32].copy_from_slice(&self.stamp_ns.to_le_bytes());
        b[32..40].copy_from_slice(&self.echo_ns.to_le_bytes());
        b[40..48].copy_from_slice(&self.hold_ns.to_le_bytes());
        b[48..56].copy_from_slice(&self.applied.to_le_bytes());
        b[56..58].copy_from_slice(&self.error_code.to_le_bytes());
        b[60..64].copy_from_slice(&self.missed.to_le_bytes());
        b[64..68].copy_from_slice(&self.late.to_le_bytes());
        for (i, v) in self.values.iter().enumerate() {
            let at = VALUES_AT + 8 * i;
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
        let crc = crc32fast::hash(&b[..BODY_BYTES]);
        b[BODY_BYTES..].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes a datagram. Never panics: whatever arrives on a socket is either a frame whose
    /// checksum, kind, length and values are valid, or an error saying which one is not.
    pub fn decode(bytes: &[u8]) -> Result<LinkFrame, DecodeError> {
        let b: &[u8; FRAME_BYTES] = bytes
            .try_into()
            .map_err(|_| DecodeError::Size(bytes.len()))?;
        let magic = [b[0], b[1], b[2], b[3]];
        if magic != MAGIC {
            return Err(DecodeError::Magic(magic));
        }
        if b[4] != PROTOCOL_VERSION {
            return Err(DecodeError::Version(b[4]));
        }
        let crc = u32::from_le_bytes([b[200], b[201], b[202], b[203]]);
        if crc != crc32fast::hash(&b[..BODY_BYTES]) {
            return Err(DecodeError::Checksum);
        }
        let kind = Kind::from_u8(b[5]).ok_or(DecodeError::Kind(b[5]))?;
        let len = b[6];
        if usize::from(len) > MAX_SIGNALS {
            return Err(DecodeError::Length(len));
        }
        let u16_at = |at: usize| u16::from_le_bytes([b[at], b[at + 1]]);
        let u32_at = |at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let u64_at = |at: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[at..at + 8]);
            u64::from_le_bytes(w)
        };
        // Slots past `len` are not read: they stay zero whatever the sender put there, so that
        // a decoded frame holds no value nobody checked.
        let mut values = [0.0; MAX_SIGNALS];
        for (i, v) in values.iter_mut().enumerate().take(usize::from(len)) {
            *v = f64::from_bits(u64_at(VALUES_AT + 8 * i));
            if !v.is_finite() {
                return Err(DecodeError::NotFinite { index: i });
            }
        }
        Ok(LinkFrame {
            kind,
            session: u32_at(8),
            word: u16_at(12),
            mode: b[14] as i8,
            seq: u64_at(16),
            stamp_ns: u64_at(24),
            echo_ns: u64_at(32),
            hold_ns: u64_at(40),
            applied: u64_at(48) as i64,
            error_code: u16_at(56),
            missed: u32_at(60),
            late: u32_at(64),
            len,
            values,
        })
    }
}

/// A short ASCII name carried in the values of a ConfigureAck (8 bytes per value).
pub fn name_to_values(name: &str) -> Vec<f64> {
    let bytes = name.as_bytes();
    bytes
        .chunks(8)
        .take(2)
        .map(|chunk| {
            let mut w = [0u8; 8];
            w[..chunk.len()].copy_from_slice(chunk);
            // Stored as raw bits in a finite pattern: ASCII bytes keep the exponent small.
            f64::from_bits(u64::from_le_bytes(w))
        })
        .collect()
}

pub fn name_from_values(values: &[f64]) -> String {
    let bytes: Vec<u8> = values
        .iter()
        .take(2)
        .flat_map(|v| v.to_bits().to_le_bytes())
        .take_while(|&b| b != 0)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feedback() -> LinkFrame {
        let mut f = LinkFrame::new(Kind::Feedback, 0xdead_beef);
        f.word = 0x0237;
        f.mode = 10;
        f.seq = 123_456;
        f.stamp_ns = 9_999_999_999;
        f.echo_ns = 42;
        f.hold_ns = 7;
        f.applied = -1;
        f.error_code = 0x8130;
        f.missed = 3;
        f.late = 1;
        f.with_values(&[0.1, -2.5e-7, 1e300])
    }

    #[test]
    fn a_frame_survives_encoding_bit_for_bit() {
        let f = feedback();
        assert_eq!(LinkFrame::decode(&f.encode()), Ok(f));
    }

    #[test]
    fn any_flipped_bit_is_refused() {
        let bytes = feedback().encode();
        for bit in 0..FRAME_BYTES * 8 {
            let mut damaged = bytes;
            damaged[bit / 8] ^= 1 << (bit % 8);
            assert!(LinkFrame::decode(&damaged).is_err(), "bit {bit} accepted");
        }
    }

    #[test]
    fn wrong_sizes_and_non_finite_values_are_refused() {
        assert_eq!(LinkFrame::decode(&[0; 10]), Err(DecodeError::Size(10)));
        let nan = feedback().with_values(&[1.0, f64::NAN]);
        assert_eq!(
            LinkFrame::decode(&nan.encode()),
            Err(DecodeError::NotFinite { index: 1 })
        );
    }

    #[test]
    fn rig_names_travel_in_values() {
        let v = name_to_values("emps");
        assert!(v.iter().all(|x| x.is_finite()));
        assert_eq!(name_from_values(&v), "emps");
        assert_eq!(
            name_from_values(&name_to_values("emps-lqg-long")),
            "emps-lqg-long"
        );
    }
}
