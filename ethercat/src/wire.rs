//! EtherCAT frames as they cross the wire (ETG.1000.4): an Ethernet header with EtherType
//! 0x88A4, a 2-byte EtherCAT header (length, type 1), then datagrams chained by their "more"
//! bit, each `cmd | idx | address(4) | len/flags(2) | irq(2) | data | wkc(2)`.
//!
//! [`datagrams`] checks a whole frame before anything is touched, so that a SubDevice
//! answers a frame entirely or not at all: a malformed frame is an error, never a panic and
//! never a half-processed reply.

pub const ETHERTYPE: u16 = 0x88A4;
pub const ETHERNET_HEADER: usize = 14;
const ECAT_HEADER: usize = 2;
const DATAGRAM_HEADER: usize = 10;
const WKC: usize = 2;
const LEN_MASK: u16 = 0x07FF;
const MORE_FOLLOWS: u16 = 0x8000;
const CIRCULATING: u16 = 0x4000;

/// Datagram commands (ETG.1000.4, Table 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Nop,
    Aprd,
    Apwr,
    Aprw,
    Fprd,
    Fpwr,
    Fprw,
    Brd,
    Bwr,
    Brw,
    Lrd,
    Lwr,
    Lrw,
    Armw,
    Frmw,
}

impl Command {
    pub fn from_code(code: u8) -> Option<Command> {
        Some(match code {
            0x00 => Command::Nop,
            0x01 => Command::Aprd,
            0x02 => Command::Apwr,
            0x03 => Command::Aprw,
            0x04 => Command::Fprd,
            0x05 => Command::Fpwr,
            0x06 => Command::Fprw,
            0x07 => Command::Brd,
            0x08 => Command::Bwr,
            0x09 => Command::Brw,
            0x0A => Command::Lrd,
            0x0B => Command::Lwr,
            0x0C => Command::Lrw,
            0x0D => Command::Armw,
            0x0E => Command::Frmw,
            _ => return None,
        })
    }

    pub fn code(self) -> u8 {
        match self {
            Command::Nop => 0x00,
            Command::Aprd => 0x01,
            Command::Apwr => 0x02,
            Command::Aprw => 0x03,
            Command::Fprd => 0x04,
            Command::Fpwr => 0x05,
            Command::Fprw => 0x06,
            Command::Brd => 0x07,
            Command::Bwr => 0x08,
            Command::Brw => 0x09,
            Command::Lrd => 0x0A,
            Command::Lwr => 0x0B,
            Command::Lrw => 0x0C,
            Command::Armw => 0x0D,
            Command::Frmw => 0x0E,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("frame of {0} bytes is shorter than the Ethernet and EtherCAT headers")]
    Short(usize),
    #[error("EtherType {0:#06x} is not EtherCAT")]
    EtherType(u16),
    #[error("EtherCAT header type {0}, only 1 (datagrams) is served")]
    HeaderType(u8),
    #[error("EtherCAT header claims {claimed} bytes of datagrams, the frame holds {held}")]
    Length { claimed: usize, held: usize },
    #[error("datagram {index} runs past the EtherCAT length")]
    Datagram { index: usize },
    #[error("datagram {index} has unknown command {code:#04x}")]
    UnknownCommand { index: usize, code: u8 },
    #[error("a circulating datagram (index {index}) is refused")]
    Circulating { index: usize },
}

/// Where one datagram of a frame lies, with its decoded header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Datagram {
    pub command: Command,
    pub idx: u8,
    /// ADP (position or station address) for physical commands; the low half of the
    /// logical address otherwise.
    pub adp: u16,
    /// ADO (register offset); the high half of the logical address for logical commands.
    pub ado: u16,
    /// Offset of the data in the frame buffer, and its length.
    pub data_at: usize,
    pub len: usize,
}

impl Datagram {
    pub fn logical(&self) -> u32 {
        u32::from(self.adp) | (u32::from(self.ado) << 16)
    }

    pub fn wkc_at(&self) -> usize {
        self.data_at + self.len
    }

    /// Where ADP lies in the frame (auto-increment commands count it up on the way).
    pub fn adp_at(&self) -> usize {
        self.data_at - DATAGRAM_HEADER + 2
    }
}

/// Checks a whole frame and lists its datagrams.
pub fn datagrams(frame: &[u8]) -> Result<Vec<Datagram>, WireError> {
    if frame.len() < ETHERNET_HEADER + ECAT_HEADER {
        return Err(WireError::Short(frame.len()));
    }
    let ethertype = u16::from_be_bytes([frame[12], frame[13]]);
    if ethertype != ETHERTYPE {
        return Err(WireError::EtherType(ethertype));
    }
    let header = u16::from_le_bytes([frame[14], frame[15]]);
    let kind = (header >> 12) as u8;
    if kind != 1 {
        return Err(WireError::HeaderType(kind));
    }
    let claimed = usize::from(header & LEN_MASK);
    let start = ETHERNET_HEADER + ECAT_HEADER;
    let held = frame.len() - start;
    if claimed > held {
        return Err(WireError::Length { claimed, held });
    }
    let end = start + claimed;
    let mut at = start;
    let mut list = Vec::new();
    loop {
        let index = list.len();
        if at + DATAGRAM_HEADER > end {
            return Err(WireError::Datagram { index });
        }
        let code = frame[at];
        let command = Command::from_code(code).ok_or(WireError::UnknownCommand { index, code })?;
        let flags = u16::from_le_bytes([frame[at + 6], frame[at + 7]]);
        if flags & CIRCULATING != 0 {
            return Err(WireError::Circulating { index });
        }
        let len = usize::from(flags & LEN_MASK);
        let data_at = at + DATAGRAM_HEADER;
        if data_at + len + WKC > end {
            return Err(WireError::Datagram { index });
        }
        list.push(Datagram {
            command,
            idx: frame[at + 1],
            adp: u16::from_le_bytes([frame[at + 2], frame[at + 3]]),
            ado: u16::from_le_bytes([frame[at + 4], frame[at + 5]]),
            data_at,
            len,
        });
        at = data_at + len + WKC;
        if flags & MORE_FOLLOWS == 0 {
            return Ok(list);
        }
    }
}

/// Adds to a datagram's working counter.
pub fn add_wkc(frame: &mut [u8], d: &Datagram, by: u16) {
    let at = d.wkc_at();
    let wkc = u16::from_le_bytes([frame[at], frame[at + 1]]).wrapping_add(by);
    frame[at..at + 2].copy_from_slice(&wkc.to_le_bytes());
}

/// Builds a frame of `datagrams` (command, address, data), as a MainDevice would send it:
/// for tests and tools.
pub fn build(src: [u8; 6], datagrams: &[(Command, u8, u16, u16, &[u8])]) -> Vec<u8> {
    let mut f = vec![0xFF; 6];
    f.extend_from_slice(&src);
    f.extend_from_slice(&ETHERTYPE.to_be_bytes());
    f.extend_from_slice(&[0, 0]);
    for (i, (cmd, idx, adp, ado, data)) in datagrams.iter().enumerate() {
        let more = if i + 1 < datagrams.len() {
            MORE_FOLLOWS
        } else {
            0
        };
        f.push(cmd.code());
        f.push(*idx);
        f.extend_from_slice(&adp.to_le_bytes());
        f.extend_from_slice(&ado.to_le_bytes());
        f.extend_from_slice(&((data.len() as u16 & LEN_MASK) | more).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(data);
        f.extend_from_slice(&[0, 0]);
    }
    let len = (f.len() - ETHERNET_HEADER - ECAT_HEADER) as u16 | 0x1000;
    f[14..16].copy_from_slice(&len.to_le_bytes());
    f
}

/// The working counter of datagram `index` of a frame that parsed.
pub fn wkc_of(frame: &[u8], index: usize) -> Option<u16> {
    let d = *datagrams(frame).ok()?.get(index)?;
    let at = d.wkc_at();
    Some(u16::from_le_bytes([frame[at], frame[at + 1]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An FPRD of AL status (0x0130, 2 bytes) to station 0x1000, as ethercrab 0.7.1 sends
    /// it (decoded from its replay captures).
    #[test]
    fn a_maindevice_frame_decodes_to_its_datagrams() {
        let f = build(
            [0x10; 6],
            &[
                (Command::Fprd, 7, 0x1000, 0x0130, &[0, 0]),
                (Command::Lrw, 8, 0x0000, 0x0000, &[1, 2, 3, 4]),
            ],
        );
        assert_eq!(&f[12..14], &[0x88, 0xA4]);
        // 2 datagrams: (10 + 2 + 2) + (10 + 4 + 2) bytes, type 1 in the top nibble.
        assert_eq!(u16::from_le_bytes([f[14], f[15]]), 0x1000 | 30);
        let d = datagrams(&f).unwrap();
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].command, Command::Fprd);
        assert_eq!((d[0].adp, d[0].ado, d[0].len), (0x1000, 0x0130, 2));
        assert_eq!(d[1].command, Command::Lrw);
        assert_eq!(d[1].logical(), 0);
        assert_eq!(&f[d[1].data_at..d[1].data_at + 4], &[1, 2, 3, 4]);
        assert_eq!(wkc_of(&f, 1), Some(0));
    }

    #[test]
    fn malformed_frames_name_what_is_wrong() {
        let good = build([0x10; 6], &[(Command::Brd, 0, 0, 0, &[0])]);
        assert!(datagrams(&good).is_ok());
        assert_eq!(datagrams(&good[..10]), Err(WireError::Short(10)));
        let mut f = good.clone();
        f[12] = 0x08;
        assert!(matches!(datagrams(&f), Err(WireError::EtherType(0x08A4))));
        let mut f = good.clone();
        f[15] = 0x50;
        assert!(matches!(datagrams(&f), Err(WireError::HeaderType(5))));
        let mut f = good.clone();
        f[16] = 0x3F;
        assert!(matches!(
            datagrams(&f),
            Err(WireError::UnknownCommand { code: 0x3F, .. })
        ));
        let truncated = &good[..good.len() - 1];
        assert!(matches!(
            datagrams(truncated),
            Err(WireError::Length { .. })
        ));
    }
}
