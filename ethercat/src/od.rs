//! A CANopen object dictionary (CiA 301) as a SubDevice holds it: entries by index and
//! subindex, each with a data type, an access right and whether it may be mapped into a PDO.
//! Values are kept as their little-endian bytes, the form in which SDOs and PDOs carry them.

use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    U8,
    U16,
    U32,
    I8,
    I16,
    I32,
    I64,
    F64,
    /// A VISIBLE_STRING of this many bytes.
    Text(usize),
    /// Bytes of a type this dictionary does not interpret (a REAL, a vendor's INT24: what a
    /// drive's ESI file may declare), kept and carried as they are.
    Octets(usize),
}

impl DataType {
    pub fn bytes(self) -> usize {
        match self {
            DataType::U8 | DataType::I8 => 1,
            DataType::U16 | DataType::I16 => 2,
            DataType::U32 | DataType::I32 => 4,
            DataType::I64 | DataType::F64 => 8,
            DataType::Text(n) | DataType::Octets(n) => n,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    ReadWrite,
    /// Writable in PRE-OP only (PDO mapping and assignment, CiA 301 §7.4.8).
    ReadWritePreOp,
}

/// Whether an entry may be mapped, and into which direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mapping {
    None,
    /// Into the RxPDO (MainDevice → SubDevice: outputs).
    Rx,
    /// Into the TxPDO (SubDevice → MainDevice: inputs).
    Tx,
    /// Into either (an ESI file's `RT`).
    Both,
}

impl Mapping {
    /// Whether an entry of this mapping may go into a PDO of direction `pdo` (`Rx` or `Tx`).
    pub fn allows(self, pdo: Mapping) -> bool {
        self == pdo || (self == Mapping::Both && pdo != Mapping::None)
    }
}

/// What an entry is, apart from its value.
#[derive(Debug, Clone, Copy)]
pub struct Object {
    pub name: &'static str,
    pub data_type: DataType,
    pub access: Access,
    pub mapping: Mapping,
}

impl Object {
    pub const fn new(
        name: &'static str,
        data_type: DataType,
        access: Access,
        mapping: Mapping,
    ) -> Object {
        Object {
            name,
            data_type,
            access,
            mapping,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Entry {
    pub name: &'static str,
    pub data_type: DataType,
    pub access: Access,
    pub mapping: Mapping,
    value: Vec<u8>,
}

/// SDO abort codes (CiA 301, Table 22) the server answers with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Abort {
    UnsupportedAccess,
    WriteOnly,
    ReadOnly,
    NoObject,
    LengthMismatch,
    NoSubindex,
    ValueRange,
    DeviceState,
    Toggle,
    UnknownCommand,
    /// The object cannot be mapped into this PDO (CiA 301: 0x06040041).
    NotMappable,
    /// The mapping's objects exceed what the PDO can hold (0x06040042).
    PdoLength,
    /// A mapping whose bit length is not its object's (0x06040043, general parameter
    /// incompatibility).
    Incompatible,
}

impl Abort {
    pub fn code(self) -> u32 {
        match self {
            Abort::Toggle => 0x0503_0000,
            Abort::UnknownCommand => 0x0504_0001,
            Abort::UnsupportedAccess => 0x0601_0000,
            Abort::WriteOnly => 0x0601_0001,
            Abort::ReadOnly => 0x0601_0002,
            Abort::NoObject => 0x0602_0000,
            Abort::LengthMismatch => 0x0607_0010,
            Abort::NoSubindex => 0x0609_0011,
            Abort::ValueRange => 0x0609_0030,
            Abort::DeviceState => 0x0800_0022,
            Abort::NotMappable => 0x0604_0041,
            Abort::PdoLength => 0x0604_0042,
            Abort::Incompatible => 0x0604_0043,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct ObjectDictionary {
    entries: BTreeMap<(u16, u8), Entry>,
    object_names: BTreeMap<u16, &'static str>,
}

impl ObjectDictionary {
    pub fn insert(&mut self, index: u16, sub: u8, object: Object, value: &[u8]) {
        let mut bytes = vec![0u8; object.data_type.bytes()];
        let n = value.len().min(bytes.len());
        bytes[..n].copy_from_slice(&value[..n]);
        self.entries.insert(
            (index, sub),
            Entry {
                name: object.name,
                data_type: object.data_type,
                access: object.access,
                mapping: object.mapping,
                value: bytes,
            },
        );
    }

    /// Every entry, by index and subindex in order.
    pub fn entries(&self) -> impl Iterator<Item = (u16, u8, &Entry)> {
        self.entries.iter().map(|(&(i, s), e)| (i, s, e))
    }

    /// The indices of the objects, in order.
    pub fn indices(&self) -> Vec<u16> {
        let mut v: Vec<u16> = self.entries.keys().map(|(i, _)| *i).collect();
        v.dedup();
        v
    }

    /// An object's own name (a record's, beside its entries' names), as SDO Information
    /// describes it.
    pub fn name_object(&mut self, index: u16, name: &'static str) {
        self.object_names.insert(index, name);
    }

    pub fn object_name(&self, index: u16) -> Option<&'static str> {
        self.object_names.get(&index).copied()
    }

    pub fn entry(&self, index: u16, sub: u8) -> Option<&Entry> {
        self.entries.get(&(index, sub))
    }

    fn lookup(&self, index: u16, sub: u8) -> Result<&Entry, Abort> {
        match self.entries.get(&(index, sub)) {
            Some(e) => Ok(e),
            None if self
                .entries
                .range((index, 0)..=(index, u8::MAX))
                .next()
                .is_some() =>
            {
                Err(Abort::NoSubindex)
            }
            None => Err(Abort::NoObject),
        }
    }

    /// The bytes of an entry, as an SDO upload reads it.
    pub fn read(&self, index: u16, sub: u8) -> Result<&[u8], Abort> {
        Ok(&self.lookup(index, sub)?.value)
    }

    /// An SDO download: access and length checked; `pre_op` says whether the device is in
    /// PRE-OP (where the PDO configuration may change).
    pub fn write(&mut self, index: u16, sub: u8, data: &[u8], pre_op: bool) -> Result<(), Abort> {
        let entry = self.lookup(index, sub)?;
        match entry.access {
            Access::ReadOnly => return Err(Abort::ReadOnly),
            Access::ReadWritePreOp if !pre_op => return Err(Abort::DeviceState),
            _ => {}
        }
        let size = entry.data_type.bytes();
        if data.len() < size || data[size..].iter().any(|&b| b != 0) {
            return Err(Abort::LengthMismatch);
        }
        self.check_pdo_configuration(index, sub, &data[..size])?;
        self.set(index, sub, &data[..size]);
        Ok(())
    }

    /// A PDO's mapping or a sync manager's assignment is checked as it is written, as a drive
    /// does, so that the MainDevice hears which entry is wrong instead of a refused SAFE-OP:
    /// a mapped entry must exist, be mappable in the PDO's direction and have its object's
    /// length; a PDO's count may not map more than a process image holds; an assigned PDO must
    /// exist in the assignment's direction.
    fn check_pdo_configuration(&self, index: u16, sub: u8, value: &[u8]) -> Result<(), Abort> {
        let word = |b: &[u8]| b.iter().rev().fold(0u32, |w, &x| (w << 8) | u32::from(x));
        let direction = |pdo: u16| match pdo {
            RX_PDOS_FIRST..=RX_PDOS_LAST => Some(Mapping::Rx),
            TX_PDOS_FIRST..=TX_PDOS_LAST => Some(Mapping::Tx),
            _ => None,
        };
        if let Some(wanted) = direction(index) {
            if sub == 0 {
                let count = value[0];
                let mut bytes = 0usize;
                for j in 1..=count {
                    let mapped = Mapped::from_word(self.u32(index, j));
                    self.check_mapped(mapped, wanted)?;
                    bytes += usize::from(mapped.bits) / 8;
                }
                if bytes > MAX_PDO_BYTES {
                    return Err(Abort::PdoLength);
                }
            } else if word(value) != 0 {
                self.check_mapped(Mapped::from_word(word(value)), wanted)?;
            }
        }
        let assigns = match index {
            RX_ASSIGN => Some(Mapping::Rx),
            TX_ASSIGN => Some(Mapping::Tx),
            _ => None,
        };
        if let Some(wanted) = assigns
            && sub > 0
        {
            let pdo = word(value) as u16;
            if direction(pdo) != Some(wanted) || self.entry(pdo, 0).is_none() {
                return Err(Abort::ValueRange);
            }
        }
        Ok(())
    }

    fn check_mapped(&self, mapped: Mapped, wanted: Mapping) -> Result<(), Abort> {
        // Index 0 is a gap of `bits` in the image (padding, as fixed PDOs of drives have); an
        // empty entry (no bits) maps nothing.
        if mapped.index == 0 {
            return if mapped.bits > 0 && mapped.bits.is_multiple_of(8) {
                Ok(())
            } else {
                Err(Abort::NoObject)
            };
        }
        let entry = self.lookup(mapped.index, mapped.sub)?;
        if !entry.mapping.allows(wanted) {
            return Err(Abort::NotMappable);
        }
        if usize::from(mapped.bits) != 8 * entry.data_type.bytes() {
            return Err(Abort::Incompatible);
        }
        Ok(())
    }

    /// Sets a value from the device's side (no access check); unknown entries are ignored.
    pub fn set(&mut self, index: u16, sub: u8, value: &[u8]) {
        if let Some(e) = self.entries.get_mut(&(index, sub)) {
            let n = value.len().min(e.value.len());
            e.value[..n].copy_from_slice(&value[..n]);
        }
    }

    pub fn u8(&self, index: u16, sub: u8) -> u8 {
        self.read(index, sub).map_or(0, |b| b[0])
    }

    pub fn u16(&self, index: u16, sub: u8) -> u16 {
        self.read(index, sub)
            .ok()
            .and_then(|b| b.get(..2))
            .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]))
    }

    pub fn u32(&self, index: u16, sub: u8) -> u32 {
        self.read(index, sub)
            .ok()
            .and_then(|b| b.get(..4))
            .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub fn f64(&self, index: u16, sub: u8) -> f64 {
        self.read(index, sub)
            .ok()
            .and_then(|b| b.get(..8))
            .map_or(0.0, |b| {
                let mut w = [0u8; 8];
                w.copy_from_slice(b);
                f64::from_le_bytes(w)
            })
    }
}

/// The receive PDOs' mapping objects (outputs), and the transmit PDOs' (inputs).
const RX_PDOS_FIRST: u16 = 0x1600;
const RX_PDOS_LAST: u16 = 0x17FF;
const TX_PDOS_FIRST: u16 = 0x1A00;
const TX_PDOS_LAST: u16 = 0x1BFF;
/// The sync managers' PDO assignments: outputs (SM2), inputs (SM3).
const RX_ASSIGN: u16 = 0x1C12;
const TX_ASSIGN: u16 = 0x1C13;
/// What the PDOs of one direction may map, in bytes: the emulated device's process image.
pub const MAX_PDO_BYTES: usize = 0x100;

/// One mapped entry of a PDO: `index << 16 | sub << 8 | bits` (CiA 301 §7.4.8.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mapped {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl Mapped {
    pub fn from_word(word: u32) -> Mapped {
        Mapped {
            index: (word >> 16) as u16,
            sub: (word >> 8) as u8,
            bits: word as u8,
        }
    }

    pub fn word(self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.sub) << 8) | u32::from(self.bits)
    }
}

/// Why a PDO configuration cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MappingError {
    #[error("PDO {pdo:#06x} maps {index:#06x}:{sub:02x}, which the device does not have")]
    NoObject { pdo: u16, index: u16, sub: u8 },
    #[error("PDO {pdo:#06x} maps {index:#06x}:{sub:02x}, which cannot be mapped there")]
    NotMappable { pdo: u16, index: u16, sub: u8 },
    #[error("PDO {pdo:#06x} maps {index:#06x}:{sub:02x} with {bits} bits, the object has {has}")]
    Bits {
        pdo: u16,
        index: u16,
        sub: u8,
        bits: u8,
        has: usize,
    },
    #[error(
        "{assign:#06x} assigns PDO {pdo:#06x}, which the device does not have in that direction"
    )]
    Assign { assign: u16, pdo: u16 },
}

/// The entries the PDOs assigned to `assign` (0x1C12 outputs, 0x1C13 inputs) map, in the
/// order of the assignment, checked against the dictionary: the process image of that
/// direction. A gap (index 0) stays in the image as padding.
pub fn process_image(
    od: &ObjectDictionary,
    assign: u16,
    direction: Mapping,
) -> Result<Vec<Mapped>, MappingError> {
    let pdos = match direction {
        Mapping::Rx => RX_PDOS_FIRST..=RX_PDOS_LAST,
        _ => TX_PDOS_FIRST..=TX_PDOS_LAST,
    };
    let mut image = Vec::new();
    for i in 1..=od.u8(assign, 0) {
        let pdo = od.u16(assign, i);
        if !pdos.contains(&pdo) || od.entry(pdo, 0).is_none() {
            return Err(MappingError::Assign { assign, pdo });
        }
        for j in 1..=od.u8(pdo, 0) {
            let m = Mapped::from_word(od.u32(pdo, j));
            if m.index == 0 && m.bits > 0 && m.bits.is_multiple_of(8) {
                image.push(m);
                continue;
            }
            let Some(entry) = od.entry(m.index, m.sub) else {
                return Err(MappingError::NoObject {
                    pdo,
                    index: m.index,
                    sub: m.sub,
                });
            };
            if !entry.mapping.allows(direction) {
                return Err(MappingError::NotMappable {
                    pdo,
                    index: m.index,
                    sub: m.sub,
                });
            }
            if usize::from(m.bits) != 8 * entry.data_type.bytes() {
                return Err(MappingError::Bits {
                    pdo,
                    index: m.index,
                    sub: m.sub,
                    bits: m.bits,
                    has: 8 * entry.data_type.bytes(),
                });
            }
            image.push(m);
        }
    }
    Ok(image)
}

/// Bytes of a process image.
pub fn image_bytes(image: &[Mapped]) -> usize {
    image.iter().map(|m| usize::from(m.bits) / 8).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dictionary() -> ObjectDictionary {
        let mut od = ObjectDictionary::default();
        od.insert(
            0x6040,
            0,
            Object::new("controlword", DataType::U16, Access::ReadWrite, Mapping::Rx),
            &[],
        );
        od.insert(
            0x6041,
            0,
            Object::new("statusword", DataType::U16, Access::ReadOnly, Mapping::Tx),
            &[0x40, 0x02],
        );
        od.insert(
            0x1600,
            0,
            Object::new("count", DataType::U8, Access::ReadWritePreOp, Mapping::None),
            &[1],
        );
        od.insert(
            0x1600,
            1,
            Object::new(
                "entry 1",
                DataType::U32,
                Access::ReadWritePreOp,
                Mapping::None,
            ),
            &0x6040_0010u32.to_le_bytes(),
        );
        od.insert(
            0x1C12,
            0,
            Object::new("count", DataType::U8, Access::ReadWritePreOp, Mapping::None),
            &[1],
        );
        od.insert(
            0x1C12,
            1,
            Object::new("pdo", DataType::U16, Access::ReadWritePreOp, Mapping::None),
            &0x1600u16.to_le_bytes(),
        );
        od
    }

    #[test]
    fn sdo_access_follows_the_access_rights_and_sizes() {
        let mut od = dictionary();
        assert_eq!(od.u16(0x6041, 0), 0x0240);
        assert_eq!(od.write(0x6041, 0, &[0, 0], true), Err(Abort::ReadOnly));
        assert_eq!(
            od.write(0x6040, 0, &[0x0F], true),
            Err(Abort::LengthMismatch)
        );
        assert_eq!(od.write(0x6040, 0, &[0x0F, 0, 0, 0], true), Ok(()));
        assert_eq!(od.u16(0x6040, 0), 0x000F);
        assert_eq!(
            od.write(0x6040, 0, &[0x0F, 0, 1, 0], true),
            Err(Abort::LengthMismatch)
        );
        assert_eq!(od.read(0x6042, 0), Err(Abort::NoObject));
        assert_eq!(od.read(0x6040, 1), Err(Abort::NoSubindex));
        assert_eq!(od.write(0x1600, 0, &[0], false), Err(Abort::DeviceState));
        assert_eq!(Abort::NoObject.code(), 0x0602_0000);
    }

    #[test]
    fn a_mapping_is_checked_against_the_dictionary() {
        let mut od = dictionary();
        let image = process_image(&od, 0x1C12, Mapping::Rx).unwrap();
        assert_eq!(image, vec![Mapped::from_word(0x6040_0010)]);
        assert_eq!(image_bytes(&image), 2);
        assert_eq!(Mapped::from_word(0x6040_0010).word(), 0x6040_0010);
        od.set(0x1600, 1, &0x6041_0010u32.to_le_bytes());
        assert!(matches!(
            process_image(&od, 0x1C12, Mapping::Rx),
            Err(MappingError::NotMappable { index: 0x6041, .. })
        ));
        od.set(0x1600, 1, &0x6040_0020u32.to_le_bytes());
        assert!(matches!(
            process_image(&od, 0x1C12, Mapping::Rx),
            Err(MappingError::Bits {
                bits: 32,
                has: 16,
                ..
            })
        ));
        od.set(0x1C12, 1, &0x1601u16.to_le_bytes());
        assert!(matches!(
            process_image(&od, 0x1C12, Mapping::Rx),
            Err(MappingError::Assign { pdo: 0x1601, .. })
        ));
    }

    /// A MainDevice that writes a mapping or an assignment the device cannot take hears why
    /// at once, in the abort code a drive answers with, and nothing changes.
    #[test]
    fn a_pdo_configuration_is_refused_as_it_is_written() {
        let mut od = dictionary();
        let entry = |word: u32| word.to_le_bytes();
        assert_eq!(
            od.write(0x1600, 1, &entry(0x6042_0010), true),
            Err(Abort::NoObject)
        );
        assert_eq!(Abort::NotMappable.code(), 0x0604_0041);
        assert_eq!(
            od.write(0x1600, 1, &entry(0x6041_0010), true),
            Err(Abort::NotMappable),
            "the statusword is an input"
        );
        assert_eq!(
            od.write(0x1600, 1, &entry(0x6040_0020), true),
            Err(Abort::Incompatible)
        );
        assert_eq!(od.u32(0x1600, 1), 0x6040_0010, "nothing changed");
        // Emptied (count 0, entry 0) and written back, as MainDevices configure a PDO.
        assert_eq!(od.write(0x1600, 0, &[0], true), Ok(()));
        assert_eq!(od.write(0x1600, 1, &entry(0), true), Ok(()));
        assert_eq!(
            od.write(0x1600, 0, &[1], true),
            Err(Abort::NoObject),
            "the count maps an empty entry"
        );
        assert_eq!(od.write(0x1600, 1, &entry(0x6040_0010), true), Ok(()));
        assert_eq!(od.write(0x1600, 0, &[1], true), Ok(()));
        assert_eq!(
            od.write(0x1C12, 1, &0x1601u16.to_le_bytes(), true),
            Err(Abort::ValueRange),
            "no such PDO"
        );
        assert_eq!(
            od.write(0x1C12, 1, &0x1A00u16.to_le_bytes(), true),
            Err(Abort::ValueRange),
            "an input PDO assigned to the outputs"
        );
        assert_eq!(od.write(0x1C12, 1, &0x1600u16.to_le_bytes(), true), Ok(()));
    }
}
