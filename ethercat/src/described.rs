//! A drive as its ESI file describes it, for the emulated drive to be: the object dictionary
//! of the file's objects with their types, access, PDO mappability and defaults; its PDOs as
//! the file lays them out (a fixed PDO's mapping read-only, a configurable one writable in
//! PRE-OP with room for [`servo::PDO_ENTRIES`]); the default assignment in 0x1C12/0x1C13
//! (the PDOs with an `Sm`), writable where the file's CoE says `PdoAssign`; and the identity
//! the file gives. What the emulated drive needs beyond the file (the sync manager types, the
//! sync manager parameters) is added only where the file lacks it.

use crate::esi::{self, Device, Direction, Mappable};
use crate::od::{Access, DataType, Mapping, Object, ObjectDictionary};
use crate::servo;
use crate::sii::Identity;

/// Objects without which no loop can run a drive: the refusal names the first one missing.
const REQUIRED: [u16; 2] = [servo::CONTROLWORD, servo::STATUSWORD];

/// The dictionary of `device`, or the first object a servo needs that it lacks.
pub fn dictionary(device: &Device) -> Result<ObjectDictionary, String> {
    let mut od = ObjectDictionary::default();
    for object in device.objects.values() {
        od.name_object(object.index, intern(&object.name));
        for entry in &object.entries {
            // An entry of a few bits (a BOOL in an array) cannot be addressed by the whole
            // bytes this dictionary holds: the emulated drive has no use for one.
            if entry.bits == 0 || !entry.bits.is_multiple_of(8) {
                continue;
            }
            let bytes = (entry.bits / 8) as usize;
            let data_type = entry
                .data_type
                .filter(|t| t.bytes() == bytes)
                .unwrap_or(DataType::Octets(bytes));
            let access = match entry.access {
                esi::Access::ReadOnly => Access::ReadOnly,
                esi::Access::ReadWrite | esi::Access::WriteOnly => Access::ReadWrite,
                esi::Access::ReadWritePreOp => Access::ReadWritePreOp,
            };
            let mapping = match entry.mappable {
                Mappable::No => Mapping::None,
                Mappable::Rx => Mapping::Rx,
                Mappable::Tx => Mapping::Tx,
                Mappable::Both => Mapping::Both,
            };
            od.insert(
                object.index,
                entry.sub,
                Object::new(intern(&entry.name), data_type, access, mapping),
                entry.default.as_deref().unwrap_or(&[]),
            );
        }
    }
    for index in REQUIRED {
        if od.entry(index, 0).is_none() {
            return Err(format!(
                "drive {:#x}:{:#x} ({}) has no {} ({index:#06x})",
                device.id.vendor,
                device.id.product,
                device.name,
                servo::object_name(index)
            ));
        }
    }
    let assignable = device.coe.as_ref().is_some_and(|c| c.pdo_assign);
    for direction in [Direction::Rx, Direction::Tx] {
        insert_pdos(&mut od, device, direction, assignable);
    }
    servo::insert_identity(&mut od, identity(device));
    add_missing_sync_manager_objects(&mut od);
    Ok(od)
}

/// The identity the drive reports (0x1018 and its SII): the file's, serial number 1.
pub fn identity(device: &Device) -> Identity {
    Identity {
        vendor: device.id.vendor,
        product: device.id.product,
        revision: device.id.revision,
        serial: 1,
    }
}

/// The PDO mapping objects of one direction as the file's `<RxPdo>`/`<TxPdo>` lay them out,
/// and its assignment object with the default assignment.
fn insert_pdos(od: &mut ObjectDictionary, device: &Device, direction: Direction, assignable: bool) {
    let pdos = device.pdos(direction);
    for pdo in pdos {
        let (access, room) = if pdo.fixed {
            (Access::ReadOnly, pdo.entries.len())
        } else {
            (
                Access::ReadWritePreOp,
                pdo.entries.len().max(usize::from(servo::PDO_ENTRIES)),
            )
        };
        od.insert(
            pdo.index,
            0,
            Object::new("mapped entries", DataType::U8, access, Mapping::None),
            &[pdo.entries.len() as u8],
        );
        for sub in 1..=room.min(255) {
            let word = pdo.entries.get(sub - 1).map_or(0u32, |e| {
                (u32::from(e.index) << 16) | (u32::from(e.sub) << 8) | (e.bits & 0xFF)
            });
            od.insert(
                pdo.index,
                sub as u8,
                Object::new("mapping entry", DataType::U32, access, Mapping::None),
                &word.to_le_bytes(),
            );
        }
    }
    let sm = match direction {
        Direction::Rx => 2,
        Direction::Tx => 3,
    };
    let assigned: Vec<u16> = pdos
        .iter()
        .filter(|p| p.sm == Some(sm))
        .map(|p| p.index)
        .collect();
    let access = if assignable {
        Access::ReadWritePreOp
    } else {
        Access::ReadOnly
    };
    let assign = direction.assign_object();
    od.insert(
        assign,
        0,
        Object::new("assigned PDOs", DataType::U8, access, Mapping::None),
        &[assigned.len() as u8],
    );
    for sub in 1..=pdos.len().clamp(1, 255) {
        let pdo = assigned.get(sub - 1).copied().unwrap_or(0);
        od.insert(
            assign,
            sub as u8,
            Object::new("assigned PDO", DataType::U16, access, Mapping::None),
            &pdo.to_le_bytes(),
        );
    }
}

/// The sync manager types (0x1C00) and the outputs' and inputs' sync manager parameters
/// (0x1C32, 0x1C33), which the emulated drive keeps its cycle by, where the file has none.
fn add_missing_sync_manager_objects(od: &mut ObjectDictionary) {
    if od.entry(servo::SM_TYPES, 0).is_none() {
        servo::insert_sync_manager_types(od);
    }
    if od.entry(servo::SM2_PARAMETERS, 1).is_none() || od.entry(servo::SM3_PARAMETERS, 1).is_none()
    {
        servo::insert_sync_manager_parameters(od);
    }
}

/// A name from the file that lives as long as the dictionary's static names: the emulated
/// drive builds its dictionary once per process, so the few kilobytes are never reclaimed
/// on purpose.
fn intern(name: &str) -> &'static str {
    Box::leak(name.to_string().into_boxed_str())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::esi::EsiFile;
    use crate::od::{Mapped, process_image};

    fn hil_servo(product: u32) -> Device {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/data/esi/hil-servo.xml"
        );
        let file = EsiFile::read(path).unwrap_or_else(|e| panic!("{e}"));
        file.device(product, None).unwrap().clone()
    }

    #[test]
    fn a_drive_with_fixed_pdos_is_its_file() {
        let device = hil_servo(0x403);
        assert!(device.dc_only());
        assert!(!device.coe.as_ref().unwrap().sdo_info);
        let od = dictionary(&device).unwrap();
        assert_eq!(od.u32(servo::IDENTITY, 2), 0x403);
        assert_eq!(od.u32(servo::SUPPORTED_MODES, 0), 0x380);
        // The default assignment is the file's (the PDOs with an Sm), its mapping read-only.
        let m = |index, bits| Mapped {
            index,
            sub: 0,
            bits,
        };
        assert_eq!(
            process_image(&od, servo::RXPDO_ASSIGN, Mapping::Rx).unwrap(),
            [m(0x6040, 16), m(0x607A, 32), m(0x60B1, 32), m(0x60B2, 16)]
        );
        assert_eq!(
            od.entry(0x1701, 1).unwrap().access,
            Access::ReadOnly,
            "a fixed PDO's mapping"
        );
        // Another fixed PDO may be assigned in PRE-OP, padding and all.
        let mut od = od;
        od.write(servo::RXPDO_ASSIGN, 1, &0x1702u16.to_le_bytes(), true)
            .unwrap();
        let image = process_image(&od, servo::RXPDO_ASSIGN, Mapping::Rx).unwrap();
        assert_eq!(image[3], m(0, 8));
        assert_eq!(crate::od::image_bytes(&image), 6);
        assert!(
            od.write(0x1702, 1, &0x6071_0010u32.to_le_bytes(), true)
                .is_err()
        );
    }

    #[test]
    fn a_drive_with_configurable_pdos_takes_a_mapping_in_pre_op() {
        let device = hil_servo(0x404);
        assert!(!device.dc_only());
        let mut od = dictionary(&device).unwrap();
        for (sub, word) in [(0u8, 0u32), (1, 0x6040_0010), (2, 0x6071_0010)] {
            od.write(0x1600, sub, &word.to_le_bytes()[..4], true)
                .unwrap();
        }
        od.write(0x1600, 0, &[2], true).unwrap();
        let image = process_image(&od, servo::RXPDO_ASSIGN, Mapping::Rx).unwrap();
        assert_eq!(image.len(), 2);
        assert_eq!(image[1].index, 0x6071);
        // Not in SAFE-OP or OP.
        assert!(od.write(0x1600, 0, &[0], false).is_err());
    }

    #[test]
    fn a_file_without_a_statusword_is_refused_by_name() {
        let mut device = hil_servo(0x404);
        device.objects.remove(&servo::STATUSWORD);
        let e = dictionary(&device).unwrap_err();
        assert!(e.contains("statusword (0x6041)"), "{e}");
    }
}
