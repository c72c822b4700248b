//! The SII (slave information interface, ETG.1000.6 §5.4 and ETG.2010): the EEPROM a
//! MainDevice reads at start-up to learn a SubDevice's identity, mailbox and sync managers.
//! Word-addressed; the fixed part (words 0x00–0x3F) is followed by categories, each
//! `type u16, length in words u16, data`, ending with type 0xFFFF.

/// Identity of a device, as in object 0x1018 and SII words 0x08–0x0F.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    pub vendor: u32,
    pub product: u32,
    pub revision: u32,
    pub serial: u32,
}

/// A sync manager as the SII describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncManagerInfo {
    pub start: u16,
    pub len: u16,
    pub control: u8,
    pub enable: u8,
    /// 1 mailbox out (MainDevice writes), 2 mailbox in, 3 process data outputs, 4 inputs.
    pub kind: u8,
}

pub struct SiiLayout<'a> {
    pub identity: Identity,
    pub name: &'a str,
    pub mailbox_out: SyncManagerInfo,
    pub mailbox_in: SyncManagerInfo,
    pub outputs: SyncManagerInfo,
    pub inputs: SyncManagerInfo,
}

const CATEGORY_STRINGS: u16 = 10;
const CATEGORY_GENERAL: u16 = 30;
const CATEGORY_FMMU: u16 = 40;
const CATEGORY_SYNC_MANAGER: u16 = 41;
const CATEGORY_END: u16 = 0xFFFF;
const MAILBOX_COE: u16 = 0x0004;
/// CoE details in the General category (ETG.2010): bit 0 SDO, 1 SDO information, 2 PDO
/// assign, 3 PDO configuration, 4 upload at start-up, 5 complete access. This device serves
/// SDOs, and PDO assignment and configuration through them; no SDO information, no complete
/// access (a MainDevice that asks for them gets a mailbox error or an abort).
const COE_DETAILS: u8 = 0x01 | 0x04 | 0x08;

/// The whole EEPROM of a device, as words.
pub fn build(layout: &SiiLayout) -> Vec<u16> {
    let mut words = vec![0u16; 0x40];
    let id = layout.identity;
    for (at, v) in [
        (0x08, id.vendor),
        (0x0A, id.product),
        (0x0C, id.revision),
        (0x0E, id.serial),
    ] {
        words[at] = v as u16;
        words[at + 1] = (v >> 16) as u16;
    }
    // Bootstrap mailbox (0x14–0x17) as the standard one: no bootstrap state is served.
    let (out, inp) = (layout.mailbox_out, layout.mailbox_in);
    for base in [0x14, 0x18] {
        words[base] = out.start;
        words[base + 1] = out.len;
        words[base + 2] = inp.start;
        words[base + 3] = inp.len;
    }
    words[0x1C] = MAILBOX_COE;
    words[0x3E] = 0x000F; // EEPROM size: (15 + 1) kbit
    words[0x3F] = 0x0001; // version
    words[0x07] = u16::from(crc8(&to_bytes(&words[..7])));

    // Strings: one, the device's name (index 1).
    let name = layout.name.as_bytes();
    let name = &name[..name.len().min(255)];
    let mut strings = vec![1u8, name.len() as u8];
    strings.extend_from_slice(name);
    push_category(&mut words, CATEGORY_STRINGS, &strings);

    let mut general = [0u8; 32];
    general[2] = 1; // order number: string 1
    general[3] = 1; // name: string 1
    general[5] = COE_DETAILS;
    push_category(&mut words, CATEGORY_GENERAL, &general);

    // FMMU 0 outputs, 1 inputs, 2 mailbox status.
    push_category(&mut words, CATEGORY_FMMU, &[0x01, 0x02, 0x03, 0x00]);

    let mut sms = Vec::new();
    for sm in [out, inp, layout.outputs, layout.inputs] {
        sms.extend_from_slice(&sm.start.to_le_bytes());
        sms.extend_from_slice(&sm.len.to_le_bytes());
        sms.extend_from_slice(&[sm.control, 0, sm.enable, sm.kind]);
    }
    push_category(&mut words, CATEGORY_SYNC_MANAGER, &sms);
    words.push(CATEGORY_END);
    words.push(0);
    words
}

fn push_category(words: &mut Vec<u16>, kind: u16, data: &[u8]) {
    let mut data = data.to_vec();
    if data.len() % 2 == 1 {
        data.push(0);
    }
    words.push(kind);
    words.push((data.len() / 2) as u16);
    words.extend(data.chunks(2).map(|c| u16::from_le_bytes([c[0], c[1]])));
}

fn to_bytes(words: &[u16]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// CRC-8 of the SII's configuration area (polynomial 0x07, initial 0xFF, ETG.2010).
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Reads `n` bytes from word `address` on, as an ESC's SII interface hands them out: words
/// beyond the image read as a blank EEPROM (0xFFFF).
pub fn read(words: &[u16], address: u32, n: usize) -> Vec<u8> {
    (0..n.div_ceil(2))
        .map(|i| {
            usize::try_from(address)
                .ok()
                .and_then(|a| a.checked_add(i))
                .and_then(|a| words.get(a))
                .copied()
                .unwrap_or(0xFFFF)
        })
        .flat_map(u16::to_le_bytes)
        .take(n)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> SiiLayout<'static> {
        let sm = |start, len, control, kind| SyncManagerInfo {
            start,
            len,
            control,
            enable: 1,
            kind,
        };
        SiiLayout {
            identity: Identity {
                vendor: 0x0000_0002,
                product: 0x0772_3052,
                revision: 0x0011_0000,
                serial: 0,
            },
            name: "hil emulated servo",
            mailbox_out: sm(0x1000, 128, 0x26, 1),
            mailbox_in: sm(0x1080, 128, 0x22, 2),
            outputs: sm(0x1100, 0, 0x64, 3),
            inputs: sm(0x1200, 0, 0x20, 4),
        }
    }

    /// ETG.2010's CRC of the configuration area against a bit-serial definition of the same
    /// polynomial (a shift register fed one bit at a time, as the standard describes it).
    #[test]
    fn the_configuration_crc_is_the_polynomial_of_etg_2010() {
        for bytes in [
            &[0x01u8, 0x05, 0x03, 0x0C, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0][..],
            b"123456789",
            &[0xFF; 14],
        ] {
            assert_eq!(crc8(bytes), crc8_reference(bytes), "{bytes:02x?}");
        }
    }

    /// Bit-by-bit definition, independent of the loop above.
    fn crc8_reference(bytes: &[u8]) -> u8 {
        let mut reg: u16 = 0xFF;
        for &b in bytes {
            for i in (0..8).rev() {
                let bit = (b >> i) & 1;
                let top = ((reg >> 7) & 1) as u8;
                reg = (reg << 1) & 0xFF;
                if top ^ bit == 1 {
                    reg ^= 0x07;
                }
            }
        }
        reg as u8
    }

    #[test]
    fn identity_mailbox_and_categories_are_where_a_maindevice_reads_them() {
        let words = build(&layout());
        let bytes = read(&words, 0x08, 16);
        assert_eq!(&bytes[0..4], &2u32.to_le_bytes());
        assert_eq!(&bytes[4..8], &0x0772_3052u32.to_le_bytes());
        assert_eq!(
            &read(&words, 0x18, 10),
            &[0, 0x10, 128, 0, 0x80, 0x10, 128, 0, 4, 0]
        );
        // Walk the categories as a MainDevice does.
        let mut at = 0x40usize;
        let mut kinds = Vec::new();
        loop {
            let kind = words[at];
            if kind == CATEGORY_END {
                break;
            }
            kinds.push(kind);
            at += 2 + usize::from(words[at + 1]);
        }
        assert_eq!(kinds, vec![10, 30, 40, 41]);
        assert!(read(&words, 0x1_0000, 4).iter().all(|&b| b == 0xFF));
        assert_eq!(read(&words, u32::MAX, 8), vec![0xFF; 8]);
    }
}
