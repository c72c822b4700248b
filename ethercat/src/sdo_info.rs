//! CoE SDO Information (ETG.1000.6 §5.6.3): a MainDevice reads the object dictionary of a
//! drive that serves it — the list of its objects, each object's description and each
//! entry's — without an ESI file. A drive whose file says `SdoInfo="0"` answers it with a
//! mailbox error instead.
//!
//! After the mailbox and CoE headers (service 8), the SDO Information header: the opcode
//! (bit 7: more fragments follow), a reserved byte, and the fragments still to come. An
//! answer longer than the mailbox is sent in fragments, one mailbox each.

use crate::od::{Access, DataType, Entry, Mapping, ObjectDictionary};

const MAILBOX_HEADER: usize = 6;
const TYPE_COE: u8 = 3;
/// CoE service of SDO Information.
pub const SERVICE: u16 = 8;
/// CoE header and SDO Information header.
const HEADERS: usize = 2 + 4;

const GET_OD_LIST: u8 = 1;
const OD_LIST: u8 = 2;
const GET_OBJECT_DESCRIPTION: u8 = 3;
const OBJECT_DESCRIPTION: u8 = 4;
const GET_ENTRY_DESCRIPTION: u8 = 5;
const ENTRY_DESCRIPTION: u8 = 6;
const INFO_ERROR: u8 = 7;
const INCOMPLETE: u8 = 0x80;

/// CiA 301 object codes.
const VAR: u8 = 7;
const RECORD: u8 = 9;

/// SDO abort codes the service answers with.
const NO_OBJECT: u32 = 0x0602_0000;
const NO_SUBINDEX: u32 = 0x0609_0011;
const UNSUPPORTED: u32 = 0x0601_0000;

/// The responses to one SDO Information request in `request` (the whole SM0 window), each
/// sized to `window`: the first goes to SM1 at once, the others as the MainDevice reads it
/// empty. `None`: not an SDO Information request.
pub fn serve(request: &[u8], window: usize, od: &ObjectDictionary) -> Option<Vec<Vec<u8>>> {
    if request.len() < MAILBOX_HEADER + HEADERS || request[5] & 0x0F != TYPE_COE {
        return None;
    }
    let coe = u16::from_le_bytes([request[6], request[7]]);
    if coe >> 12 != SERVICE {
        return None;
    }
    let counter = request[5] >> 4;
    let length = usize::from(u16::from_le_bytes([request[0], request[1]]));
    let end = (MAILBOX_HEADER + length).min(request.len());
    let body = request.get(MAILBOX_HEADER + HEADERS..end).unwrap_or(&[]);
    let u16_at = |at: usize| {
        body.get(at..at + 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
    };
    let (opcode, data) = match request[8] & 0x7F {
        GET_OD_LIST => match u16_at(0) {
            Some(list) => (OD_LIST, od_list(od, list)),
            None => (INFO_ERROR, UNSUPPORTED.to_le_bytes().to_vec()),
        },
        GET_OBJECT_DESCRIPTION => match u16_at(0).map(|i| object_description(od, i)) {
            Some(Ok(d)) => (OBJECT_DESCRIPTION, d),
            Some(Err(code)) => (INFO_ERROR, code.to_le_bytes().to_vec()),
            None => (INFO_ERROR, UNSUPPORTED.to_le_bytes().to_vec()),
        },
        GET_ENTRY_DESCRIPTION => {
            let asked = u16_at(0)
                .zip(body.get(2).copied())
                .zip(body.get(3).copied());
            match asked.map(|((i, s), info)| entry_description(od, i, s, info)) {
                Some(Ok(d)) => (ENTRY_DESCRIPTION, d),
                Some(Err(code)) => (INFO_ERROR, code.to_le_bytes().to_vec()),
                None => (INFO_ERROR, UNSUPPORTED.to_le_bytes().to_vec()),
            }
        }
        _ => (INFO_ERROR, UNSUPPORTED.to_le_bytes().to_vec()),
    };
    Some(fragments(opcode, &data, window, counter))
}

/// `data` cut into mailboxes of `window` bytes, each with its headers; an OD list's later
/// fragments carry indices only (whole ones: the cut falls on an even byte).
fn fragments(opcode: u8, data: &[u8], window: usize, counter: u8) -> Vec<Vec<u8>> {
    let room = (window.saturating_sub(MAILBOX_HEADER + HEADERS)) & !1;
    let pieces: Vec<&[u8]> = if data.is_empty() || room == 0 {
        vec![data]
    } else {
        data.chunks(room).collect()
    };
    let n = pieces.len();
    pieces
        .iter()
        .enumerate()
        .map(|(i, piece)| {
            let left = (n - 1 - i) as u16;
            let mut m = vec![0u8; window.max(MAILBOX_HEADER + HEADERS + piece.len())];
            let length = (HEADERS + piece.len()) as u16;
            m[0..2].copy_from_slice(&length.to_le_bytes());
            m[5] = TYPE_COE | (counter << 4);
            m[6..8].copy_from_slice(&(SERVICE << 12).to_le_bytes());
            m[8] = opcode | if left > 0 { INCOMPLETE } else { 0 };
            m[10..12].copy_from_slice(&left.to_le_bytes());
            m[12..12 + piece.len()].copy_from_slice(piece);
            m
        })
        .collect()
}

/// The list type, then the indices of the objects on it: 1 all, 2 mappable into an RxPDO,
/// 3 into a TxPDO, 4 and 5 (backup, settings) none; list type 0 gives the five lists' lengths.
fn od_list(od: &ObjectDictionary, list: u16) -> Vec<u8> {
    let mut indices: Vec<u16> = Vec::new();
    let mut on = |index: u16, wanted: bool| {
        if wanted && indices.last() != Some(&index) {
            indices.push(index);
        }
    };
    let lists = |direction: Mapping| {
        let mut v: Vec<u16> = od
            .entries()
            .filter(|(_, _, e)| e.mapping.allows(direction))
            .map(|(i, _, _)| i)
            .collect();
        v.dedup();
        v
    };
    let mut out = list.to_le_bytes().to_vec();
    match list {
        0 => {
            let all = od.indices().len() as u16;
            let rx = lists(Mapping::Rx).len() as u16;
            let tx = lists(Mapping::Tx).len() as u16;
            for n in [all, rx, tx, 0, 0] {
                out.extend_from_slice(&n.to_le_bytes());
            }
            return out;
        }
        1 => od.indices().into_iter().for_each(|i| on(i, true)),
        2 => lists(Mapping::Rx).into_iter().for_each(|i| on(i, true)),
        3 => lists(Mapping::Tx).into_iter().for_each(|i| on(i, true)),
        _ => {}
    }
    for i in indices {
        out.extend_from_slice(&i.to_le_bytes());
    }
    out
}

/// Index, data type, highest subindex, object code, name.
fn object_description(od: &ObjectDictionary, index: u16) -> Result<Vec<u8>, u32> {
    let subs: Vec<(u8, &Entry)> = od
        .entries()
        .filter(|(i, _, _)| *i == index)
        .map(|(_, s, e)| (s, e))
        .collect();
    let Some(&(_, first)) = subs.first() else {
        return Err(NO_OBJECT);
    };
    let max_sub = subs.last().map_or(0, |(s, _)| *s);
    let (kind, data_type) = if max_sub == 0 {
        (VAR, type_code(first.data_type))
    } else {
        // A record's own type is its entries'; the code of a record without a type of its own.
        (RECORD, 0x002A)
    };
    let mut out = index.to_le_bytes().to_vec();
    out.extend_from_slice(&data_type.to_le_bytes());
    out.push(max_sub);
    out.push(kind);
    // A record's entries have names of their own: the object's is the standard's, where
    // the dictionary does not give one.
    let standard = crate::servo::object_name(index);
    let name = match od.object_name(index) {
        Some(name) => name,
        None if kind == RECORD && !standard.starts_with("a ") && !standard.starts_with("not ") => {
            standard
        }
        None => first.name,
    };
    out.extend_from_slice(name.as_bytes());
    Ok(out)
}

/// Index, subindex, the value information echoed (no unit, default or limits given), data
/// type, bit length, access and mappability, name.
fn entry_description(
    od: &ObjectDictionary,
    index: u16,
    sub: u8,
    _asked: u8,
) -> Result<Vec<u8>, u32> {
    let Some(e) = od.entry(index, sub) else {
        return Err(if od.indices().contains(&index) {
            NO_SUBINDEX
        } else {
            NO_OBJECT
        });
    };
    let mut access: u16 = 0b111; // read in PRE-OP, SAFE-OP, OP
    access |= match e.access {
        Access::ReadOnly => 0,
        Access::ReadWritePreOp => 0b1000,
        Access::ReadWrite => 0b11_1000,
    };
    if e.mapping.allows(Mapping::Rx) {
        access |= 1 << 6;
    }
    if e.mapping.allows(Mapping::Tx) {
        access |= 1 << 7;
    }
    let mut out = index.to_le_bytes().to_vec();
    out.push(sub);
    out.push(0);
    out.extend_from_slice(&type_code(e.data_type).to_le_bytes());
    out.extend_from_slice(&((8 * e.data_type.bytes()) as u16).to_le_bytes());
    out.extend_from_slice(&access.to_le_bytes());
    out.extend_from_slice(e.name.as_bytes());
    Ok(out)
}

/// CiA 301's data type index of a basic type.
fn type_code(t: DataType) -> u16 {
    match t {
        DataType::I8 => 0x0002,
        DataType::I16 => 0x0003,
        DataType::I32 => 0x0004,
        DataType::U8 => 0x0005,
        DataType::U16 => 0x0006,
        DataType::U32 => 0x0007,
        DataType::Text(_) => 0x0009,
        DataType::Octets(_) => 0x000A,
        DataType::F64 => 0x0011,
        DataType::I64 => 0x0015,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::Object;

    fn od() -> ObjectDictionary {
        let mut od = ObjectDictionary::default();
        for index in 0x6000..0x6040u16 {
            od.insert(
                index,
                0,
                Object::new("value", DataType::I32, Access::ReadOnly, Mapping::Tx),
                &[],
            );
        }
        od.insert(
            0x6040,
            0,
            Object::new("controlword", DataType::U16, Access::ReadWrite, Mapping::Rx),
            &[],
        );
        od
    }

    fn request(opcode: u8, data: &[u8]) -> Vec<u8> {
        let mut r = vec![0u8; 128];
        r[0..2].copy_from_slice(&((HEADERS + data.len()) as u16).to_le_bytes());
        r[5] = TYPE_COE | (2 << 4);
        r[6..8].copy_from_slice(&(SERVICE << 12).to_le_bytes());
        r[8] = opcode;
        r[12..12 + data.len()].copy_from_slice(data);
        r
    }

    #[test]
    fn the_object_list_comes_in_fragments_of_a_mailbox_each() {
        let answers = serve(&request(GET_OD_LIST, &1u16.to_le_bytes()), 64, &od()).unwrap();
        // 65 objects: the list type and 130 bytes of indices, 52 bytes a fragment.
        assert_eq!(answers.len(), 3);
        assert_eq!(answers[0][8], OD_LIST | INCOMPLETE);
        assert_eq!(u16::from_le_bytes([answers[0][10], answers[0][11]]), 2);
        assert_eq!(answers[2][8], OD_LIST);
        let mut indices = Vec::new();
        for (i, a) in answers.iter().enumerate() {
            let length = usize::from(u16::from_le_bytes([a[0], a[1]]));
            let data = &a[12..MAILBOX_HEADER + length];
            let data = if i == 0 { &data[2..] } else { data };
            indices.extend(data.chunks(2).map(|b| u16::from_le_bytes([b[0], b[1]])));
        }
        assert_eq!(indices, (0x6000..=0x6040).collect::<Vec<_>>());
        let rx = serve(&request(GET_OD_LIST, &2u16.to_le_bytes()), 128, &od()).unwrap();
        assert_eq!(&rx[0][12..16], &[2, 0, 0x40, 0x60]);
    }

    #[test]
    fn objects_and_entries_are_described_with_their_types_access_and_names() {
        let d = serve(
            &request(GET_OBJECT_DESCRIPTION, &0x6040u16.to_le_bytes()),
            128,
            &od(),
        )
        .unwrap();
        let a = &d[0];
        assert_eq!(a[8], OBJECT_DESCRIPTION);
        // Index, UNSIGNED16, max subindex 0, VAR, "controlword".
        assert_eq!(&a[12..18], &[0x40, 0x60, 0x06, 0x00, 0, VAR]);
        assert_eq!(&a[18..29], b"controlword");
        let e = serve(
            &request(GET_ENTRY_DESCRIPTION, &[0x40, 0x60, 0, 0]),
            128,
            &od(),
        )
        .unwrap();
        let a = &e[0];
        assert_eq!(a[8], ENTRY_DESCRIPTION);
        // UNSIGNED16, 16 bits, read always, written in every state, RxPDO-mappable.
        assert_eq!(&a[16..22], &[0x06, 0, 16, 0, 0x7F, 0]);
        let missing = serve(
            &request(GET_OBJECT_DESCRIPTION, &0x7000u16.to_le_bytes()),
            128,
            &od(),
        )
        .unwrap();
        assert_eq!(missing[0][8], INFO_ERROR);
        assert_eq!(&missing[0][12..16], &NO_OBJECT.to_le_bytes());
    }
}
