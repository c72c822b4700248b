//! CoE (CANopen over EtherCAT, ETG.1000.6 §5.6) SDO server: one mailbox request in, one
//! mailbox response out. Expedited and normal transfers both ways; objects larger than a
//! mailbox (segmented transfers) are not served, and are answered with an abort.
//!
//! Mailbox header (6 bytes): length of what follows, address, channel/priority, type (low
//! nibble; 3 = CoE) and counter. CoE header (2 bytes): service in the top nibble (2 = SDO
//! request, 3 = SDO response). SDO header: command byte, index, subindex, then 4 data bytes.

use crate::od::{Abort, ObjectDictionary};

const MAILBOX_HEADER: usize = 6;
const TYPE_ERROR: u8 = 0;
const TYPE_COE: u8 = 3;
const SERVICE_SDO_REQUEST: u16 = 2;
const SERVICE_SDO_RESPONSE: u16 = 3;
/// Mailbox, CoE and SDO headers before the data of a normal transfer (incl. its size word).
const NORMAL_OVERHEAD: usize = MAILBOX_HEADER + 2 + 4 + 4;

/// What a request mailbox held, when it is not an SDO the server can answer at all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MailboxError {
    #[error("mailbox of {0} bytes is shorter than its headers")]
    Short(usize),
    #[error("mailbox claims {claimed} bytes, the window holds {held}")]
    Length { claimed: usize, held: usize },
    #[error("mailbox type {0} is not CoE")]
    NotCoe(u8),
    #[error("CoE service {0} is not an SDO request")]
    NotSdoRequest(u16),
}

impl MailboxError {
    /// The mailbox error's detail code (ETG.1000.4 §5.6, "MBXERR_…").
    pub fn detail(&self) -> u16 {
        match self {
            MailboxError::Short(_) => 0x0006,         // size too short
            MailboxError::Length { .. } => 0x0008,    // invalid size
            MailboxError::NotCoe(_) => 0x0002,        // unsupported protocol
            MailboxError::NotSdoRequest(_) => 0x0004, // service not supported
        }
    }
}

/// The mailbox error a device answers a request it cannot serve with (mailbox type 0, type
/// 1, the detail), sized to `response_window`: the MainDevice hears at once why, instead of
/// waiting for an answer that never comes.
pub fn refusal(request: &[u8], response_window: usize, error: &MailboxError) -> Vec<u8> {
    let counter = request.get(5).map_or(0, |b| b >> 4);
    let mut response = vec![0u8; response_window.max(MAILBOX_HEADER + 4)];
    response[0..2].copy_from_slice(&4u16.to_le_bytes());
    response[5] = TYPE_ERROR | (counter << 4);
    response[6..8].copy_from_slice(&1u16.to_le_bytes());
    response[8..10].copy_from_slice(&error.detail().to_le_bytes());
    response
}

/// Answers one SDO request held in `request` (the whole SM0 window); the response, sized to
/// `response_window`, goes to SM1.
pub fn serve(
    request: &[u8],
    response_window: usize,
    od: &mut ObjectDictionary,
    pre_op: bool,
) -> Result<Vec<u8>, MailboxError> {
    if request.len() < MAILBOX_HEADER + 2 + 4 {
        return Err(MailboxError::Short(request.len()));
    }
    let length = usize::from(u16::from_le_bytes([request[0], request[1]]));
    let held = request.len() - MAILBOX_HEADER;
    if length > held || length < 2 + 4 {
        return Err(MailboxError::Length {
            claimed: length,
            held,
        });
    }
    let kind = request[5] & 0x0F;
    let counter = request[5] >> 4;
    if kind != TYPE_COE {
        return Err(MailboxError::NotCoe(kind));
    }
    let coe = u16::from_le_bytes([request[6], request[7]]);
    let service = coe >> 12;
    if service != SERVICE_SDO_REQUEST {
        return Err(MailboxError::NotSdoRequest(service));
    }
    let body = &request[8..MAILBOX_HEADER + length];
    let command = body[0];
    let index = u16::from_le_bytes([body[1], body[2]]);
    let sub = body[3];
    let data = &body[4..];
    let max_data = response_window.saturating_sub(NORMAL_OVERHEAD);
    let answer = match command >> 5 {
        1 => download(od, index, sub, command, data, pre_op),
        2 => upload(od, index, sub, command, max_data),
        _ => Err(Abort::UnknownCommand),
    };
    // An abort travels as an SDO request (ETG.1000.6 §5.6.2.7.1), as real devices send it:
    // SOEM reads a response whose service is "SDO response" as data, whatever its command.
    let (service, sdo) = match answer {
        Ok(sdo) => (SERVICE_SDO_RESPONSE, sdo),
        Err(abort) => {
            let mut b = vec![0x80];
            b.extend_from_slice(&index.to_le_bytes());
            b.push(sub);
            b.extend_from_slice(&abort.code().to_le_bytes());
            (SERVICE_SDO_REQUEST, b)
        }
    };
    let mut response = vec![0u8; response_window.max(MAILBOX_HEADER + 2 + sdo.len())];
    let length = (2 + sdo.len()) as u16;
    response[0..2].copy_from_slice(&length.to_le_bytes());
    response[5] = TYPE_COE | (counter << 4);
    response[6..8].copy_from_slice(&(service << 12).to_le_bytes());
    response[8..8 + sdo.len()].copy_from_slice(&sdo);
    Ok(response)
}

fn download(
    od: &mut ObjectDictionary,
    index: u16,
    sub: u8,
    command: u8,
    data: &[u8],
    pre_op: bool,
) -> Result<Vec<u8>, Abort> {
    if command & 0x10 != 0 {
        return Err(Abort::UnsupportedAccess); // complete access
    }
    let expedited = command & 0x02 != 0;
    let sized = command & 0x01 != 0;
    let value: &[u8] = if expedited {
        let n = if sized {
            4 - usize::from((command >> 2) & 0x03)
        } else {
            4
        };
        data.get(..n).ok_or(Abort::LengthMismatch)?
    } else {
        let size = data
            .get(..4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or(Abort::LengthMismatch)?;
        data.get(4..4 + size).ok_or(Abort::LengthMismatch)?
    };
    let expected = od
        .entry(index, sub)
        .map(|e| e.data_type.bytes())
        .unwrap_or(value.len());
    // An expedited download without a size indication carries 4 bytes; only the object's
    // own bytes count then.
    let value = if expedited && !sized {
        &value[..expected.min(4)]
    } else {
        value
    };
    od.write(index, sub, value, pre_op)?;
    let mut b = vec![0x60];
    b.extend_from_slice(&index.to_le_bytes());
    b.extend_from_slice(&[sub, 0, 0, 0, 0]);
    Ok(b)
}

fn upload(
    od: &ObjectDictionary,
    index: u16,
    sub: u8,
    command: u8,
    max_data: usize,
) -> Result<Vec<u8>, Abort> {
    if command & 0x10 != 0 {
        return Err(Abort::UnsupportedAccess);
    }
    let value = od.read(index, sub)?;
    let mut b = Vec::with_capacity(8 + value.len());
    if value.len() <= 4 {
        b.push(0x43 | (((4 - value.len()) as u8) << 2));
        b.extend_from_slice(&index.to_le_bytes());
        b.push(sub);
        let mut data = [0u8; 4];
        data[..value.len()].copy_from_slice(value);
        b.extend_from_slice(&data);
    } else {
        if value.len() > max_data {
            return Err(Abort::UnsupportedAccess);
        }
        b.push(0x41);
        b.extend_from_slice(&index.to_le_bytes());
        b.push(sub);
        b.extend_from_slice(&(value.len() as u32).to_le_bytes());
        b.extend_from_slice(value);
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::{Access, DataType, Mapping, Object};

    fn od() -> ObjectDictionary {
        let mut od = ObjectDictionary::default();
        od.insert(
            0x1C12,
            0,
            Object::new("n", DataType::U8, Access::ReadWritePreOp, Mapping::None),
            &[1],
        );
        od.insert(
            0x1C13,
            1,
            Object::new("pdo", DataType::U16, Access::ReadWritePreOp, Mapping::None),
            &0x1A00u16.to_le_bytes(),
        );
        od.insert(
            0x1008,
            0,
            Object::new("name", DataType::Text(6), Access::ReadOnly, Mapping::None),
            b"EK1914",
        );
        od
    }

    fn pad(mut b: Vec<u8>, to: usize) -> Vec<u8> {
        b.resize(to, 0);
        b
    }

    fn hex(s: &str) -> Vec<u8> {
        let s: String = s.split_whitespace().collect();
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    /// Request and response bytes of an EL3004 in ethercrab 0.7.1's replay capture: an
    /// expedited download of 0x1C12:00 and an expedited 2-byte upload of 0x1C13:01.
    #[test]
    fn answers_are_byte_for_byte_those_of_a_real_subdevice() {
        let mut od = od();
        let download = pad(hex("0a00 0000 00 13 0020 2f 121c 00 00000000"), 128);
        let answer = serve(&download, 128, &mut od, true).unwrap();
        assert_eq!(
            &answer[..16],
            &hex("0a00 0000 00 13 0030 60 121c 00 00000000")[..]
        );
        assert_eq!(od.u8(0x1C12, 0), 0);
        let upload = pad(hex("0a00 0000 00 13 0020 40 131c 01 00000000"), 128);
        let answer = serve(&upload, 128, &mut od, true).unwrap();
        assert_eq!(
            &answer[..16],
            &hex("0a00 0000 00 13 0030 4b 131c 01 001a0000")[..]
        );
        // A normal upload of a 6-byte string, as the EK1914 answered 0x1008.
        let upload = pad(hex("0a00 0000 00 13 0020 40 0810 00 00000000"), 128);
        let answer = serve(&upload, 128, &mut od, true).unwrap();
        let expected = hex("1000 0000 00 13 0030 41 0810 00 06000000");
        assert_eq!(&answer[..16], &expected[..]);
        assert_eq!(&answer[16..22], b"EK1914");
        assert_eq!(answer.len(), 128);
    }

    #[test]
    fn refusals_are_aborts_with_their_codes() {
        let mut od = od();
        let request = |cmd: u8, index: u16, sub: u8| {
            let mut b = hex("0a00 0000 00 13 0020");
            b.push(cmd);
            b.extend_from_slice(&index.to_le_bytes());
            b.push(sub);
            b.extend_from_slice(&[0, 0, 0, 0]);
            pad(b, 128)
        };
        let code = |answer: &[u8]| {
            assert_eq!(&answer[6..8], &[0x00, 0x20], "an abort is an SDO request");
            assert_eq!(answer[8], 0x80);
            u32::from_le_bytes([answer[12], answer[13], answer[14], answer[15]])
        };
        let a = serve(&request(0x40, 0x6000, 0), 128, &mut od, true).unwrap();
        assert_eq!(code(&a), 0x0602_0000);
        let a = serve(&request(0x2F, 0x1008, 0), 128, &mut od, true).unwrap();
        assert_eq!(code(&a), 0x0601_0002);
        let a = serve(&request(0x2F, 0x1C12, 0), 128, &mut od, false).unwrap();
        assert_eq!(code(&a), 0x0800_0022, "mapping is fixed outside PRE-OP");
        let a = serve(&request(0xE0, 0x1C12, 0), 128, &mut od, true).unwrap();
        assert_eq!(code(&a), 0x0504_0001);
        let mut not_coe = request(0x40, 0x1C12, 0);
        not_coe[5] = 0x14;
        assert_eq!(
            serve(&not_coe, 128, &mut od, true),
            Err(MailboxError::NotCoe(4))
        );
        assert!(serve(&[0; 4], 128, &mut od, true).is_err());
    }

    /// A request the device cannot serve (SDO information, here) is answered with a mailbox
    /// error saying so, as SOES does, with the request's counter.
    #[test]
    fn an_unserved_request_gets_a_mailbox_error() {
        let mut sdo_info = pad(hex("0a00 0000 00 23 0080 01 00 0000 0000"), 128);
        let error = serve(&sdo_info, 128, &mut od(), true).unwrap_err();
        assert_eq!(error, MailboxError::NotSdoRequest(8));
        let answer = refusal(&sdo_info, 128, &error);
        assert_eq!(&answer[..10], &hex("0400 0000 00 20 0100 0400")[..]);
        assert_eq!(answer.len(), 128);
        sdo_info[5] = 0x24; // not CoE
        let error = serve(&sdo_info, 128, &mut od(), true).unwrap_err();
        assert_eq!(&refusal(&sdo_info, 128, &error)[8..10], &[0x02, 0x00]);
    }
}
