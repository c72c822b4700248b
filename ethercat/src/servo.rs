//! The object dictionary of a CiA 402 servo drive (IEC 61800-7-201) in cyclic synchronous
//! torque mode, as the emulated drive holds it and as the bridge maps it: the standard
//! objects, and manufacturer objects (0x2000–0x2200) that carry the rig's own signals as
//! REAL64 in SI units and the cycle each sample belongs to, so that a loop through the drive
//! is sample-exact.

use hil_drive_link::{ObjectMap, ObjectType};

use crate::od::{Access, DataType, Mapped, Mapping, Object, ObjectDictionary};
use crate::sii::Identity;

pub const DEVICE_TYPE: u16 = 0x1000;
pub const DEVICE_NAME: u16 = 0x1008;
pub const IDENTITY: u16 = 0x1018;
pub const ERROR_REGISTER: u16 = 0x1001;
pub const SM_TYPES: u16 = 0x1C00;
pub const RXPDO: u16 = 0x1600;
pub const TXPDO: u16 = 0x1A00;
pub const RXPDO_ASSIGN: u16 = 0x1C12;
pub const TXPDO_ASSIGN: u16 = 0x1C13;
/// Sync manager 2 parameters: :01 synchronisation type, :02 cycle time in ns.
pub const SM2_PARAMETERS: u16 = 0x1C32;
/// Sync manager 3 parameters, the same for the inputs.
pub const SM3_PARAMETERS: u16 = 0x1C33;
pub const ERROR_CODE: u16 = 0x603F;
pub const CONTROLWORD: u16 = 0x6040;
pub const STATUSWORD: u16 = 0x6041;
pub const MODES_OF_OPERATION: u16 = 0x6060;
pub const MODES_DISPLAY: u16 = 0x6061;
pub const POSITION_ACTUAL: u16 = 0x6064;
pub const VELOCITY_ACTUAL: u16 = 0x606C;
pub const TARGET_TORQUE: u16 = 0x6071;
pub const TORQUE_ACTUAL: u16 = 0x6077;
pub const CURRENT_ACTUAL: u16 = 0x6078;
pub const SUPPORTED_MODES: u16 = 0x6502;
/// The tick a command answers (RxPDO), UNSIGNED32.
pub const COMMAND_CYCLE: u16 = 0x2000;
/// The tick of the actual values (TxPDO), UNSIGNED32.
pub const FEEDBACK_CYCLE: u16 = 0x2001;
/// The tick of the command applied over the cycle that just ended, `NO_CYCLE` for none.
pub const APPLIED_CYCLE: u16 = 0x2002;
/// The rig's sensor signals, :01.. in its layout's order, REAL64 (TxPDO).
pub const SENSOR_SIGNALS: u16 = 0x2100;
/// The rig's command inputs, :01.. in its layout's order, REAL64 (RxPDO).
pub const COMMAND_INPUTS: u16 = 0x2200;
pub const NO_CYCLE: u32 = u32::MAX;
/// 0x6060: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;
/// 0x1C32:01: synchronous with the SM2 event (each new output image is a cycle).
pub const SYNC_SM2: u16 = 0x0001;
/// Mapping entries a PDO object offers.
pub const PDO_ENTRIES: u8 = 32;

/// The emulated drive's identity: vendor 0x0000_0F1E is not assigned by ETG; it marks a
/// device that is software.
pub const EMULATED: Identity = Identity {
    vendor: 0x0000_0F1E,
    product: 0x0000_0402,
    revision: 0x0001_0000,
    serial: 1,
};

/// The dictionary of a drive of `sensors` feedback signals and `inputs` command inputs,
/// mapped as [`default_mapping`] says.
pub fn dictionary(
    identity: Identity,
    name: &str,
    sensors: usize,
    inputs: usize,
) -> ObjectDictionary {
    use Access::*;
    use DataType::*;
    use Mapping::{None as Unmapped, Rx, Tx};
    let mut od = ObjectDictionary::default();
    // CiA 402 servo profile (0x0192), type "servo drive" (0x0002).
    od.insert(
        DEVICE_TYPE,
        0,
        Object::new("device type", U32, ReadOnly, Unmapped),
        &0x0002_0192u32.to_le_bytes(),
    );
    // CiA 301's mandatory error register: no error while the drive serves the bus (a fault
    // shows in the statusword and 0x603F).
    od.insert(
        ERROR_REGISTER,
        0,
        Object::new("error register", U8, ReadOnly, Unmapped),
        &[0],
    );
    let name_bytes = name.as_bytes();
    od.insert(
        DEVICE_NAME,
        0,
        Object::new("device name", Text(name_bytes.len()), ReadOnly, Unmapped),
        name_bytes,
    );
    od.insert(
        IDENTITY,
        0,
        Object::new("identity entries", U8, ReadOnly, Unmapped),
        &[4],
    );
    for (sub, v) in [
        identity.vendor,
        identity.product,
        identity.revision,
        identity.serial,
    ]
    .into_iter()
    .enumerate()
    {
        od.insert(
            IDENTITY,
            sub as u8 + 1,
            Object::new("identity", U32, ReadOnly, Unmapped),
            &v.to_le_bytes(),
        );
    }
    od.insert(
        SM_TYPES,
        0,
        Object::new("sync manager types", U8, ReadOnly, Unmapped),
        &[4],
    );
    for (sub, kind) in [1u8, 2, 3, 4].into_iter().enumerate() {
        od.insert(
            SM_TYPES,
            sub as u8 + 1,
            Object::new("sync manager type", U8, ReadOnly, Unmapped),
            &[kind],
        );
    }
    let (rx, tx) = default_mapping(sensors, inputs);
    for (pdo, assign, image) in [(RXPDO, RXPDO_ASSIGN, &rx), (TXPDO, TXPDO_ASSIGN, &tx)] {
        od.insert(
            assign,
            0,
            Object::new("assigned PDOs", U8, ReadWritePreOp, Unmapped),
            &[1],
        );
        od.insert(
            assign,
            1,
            Object::new("assigned PDO", U16, ReadWritePreOp, Unmapped),
            &pdo.to_le_bytes(),
        );
        od.insert(
            pdo,
            0,
            Object::new("mapped entries", U8, ReadWritePreOp, Unmapped),
            &[image.len() as u8],
        );
        for sub in 1..=PDO_ENTRIES {
            let word = image.get(usize::from(sub) - 1).map_or(0, |m| m.word());
            od.insert(
                pdo,
                sub,
                Object::new("mapping entry", U32, ReadWritePreOp, Unmapped),
                &word.to_le_bytes(),
            );
        }
    }
    // The outputs' sync manager and the inputs' one, both synchronised to the SM2 event.
    for parameters in [SM2_PARAMETERS, SM3_PARAMETERS] {
        od.insert(
            parameters,
            0,
            Object::new("entries", U8, ReadOnly, Unmapped),
            &[2],
        );
        od.insert(
            parameters,
            1,
            Object::new("synchronisation type", U16, ReadWrite, Unmapped),
            &SYNC_SM2.to_le_bytes(),
        );
        od.insert(
            parameters,
            2,
            Object::new("cycle time [ns]", U32, ReadWrite, Unmapped),
            &1_000_000u32.to_le_bytes(),
        );
    }
    od.insert(
        ERROR_CODE,
        0,
        Object::new("error code", U16, ReadOnly, Tx),
        &[],
    );
    od.insert(
        CONTROLWORD,
        0,
        Object::new("controlword", U16, ReadWrite, Rx),
        &[],
    );
    od.insert(
        STATUSWORD,
        0,
        Object::new("statusword", U16, ReadOnly, Tx),
        &[],
    );
    od.insert(
        MODES_OF_OPERATION,
        0,
        Object::new("modes of operation", I8, ReadWrite, Rx),
        &[10],
    );
    od.insert(
        MODES_DISPLAY,
        0,
        Object::new("modes of operation display", I8, ReadOnly, Tx),
        &[10],
    );
    od.insert(
        POSITION_ACTUAL,
        0,
        Object::new("position actual value", I32, ReadOnly, Tx),
        &[],
    );
    od.insert(
        VELOCITY_ACTUAL,
        0,
        Object::new("velocity actual value", I32, ReadOnly, Tx),
        &[],
    );
    od.insert(
        TARGET_TORQUE,
        0,
        Object::new("target torque", I16, ReadWrite, Rx),
        &[],
    );
    od.insert(
        TORQUE_ACTUAL,
        0,
        Object::new("torque actual value", I16, ReadOnly, Tx),
        &[],
    );
    od.insert(
        CURRENT_ACTUAL,
        0,
        Object::new("current actual value", I16, ReadOnly, Tx),
        &[],
    );
    // Cyclic synchronous torque (bit 9).
    od.insert(
        SUPPORTED_MODES,
        0,
        Object::new("supported drive modes", U32, ReadOnly, Unmapped),
        &(1u32 << 9).to_le_bytes(),
    );
    od.insert(
        COMMAND_CYCLE,
        0,
        Object::new("command cycle", U32, ReadWrite, Rx),
        &NO_CYCLE.to_le_bytes(),
    );
    od.insert(
        FEEDBACK_CYCLE,
        0,
        Object::new("feedback cycle", U32, ReadOnly, Tx),
        &[],
    );
    od.insert(
        APPLIED_CYCLE,
        0,
        Object::new("applied command cycle", U32, ReadOnly, Tx),
        &NO_CYCLE.to_le_bytes(),
    );
    od.insert(
        SENSOR_SIGNALS,
        0,
        Object::new("sensor signals", U8, ReadOnly, Unmapped),
        &[sensors as u8],
    );
    for sub in 1..=sensors as u8 {
        od.insert(
            SENSOR_SIGNALS,
            sub,
            Object::new("sensor signal", F64, ReadOnly, Tx),
            &[],
        );
    }
    od.insert(
        COMMAND_INPUTS,
        0,
        Object::new("command inputs", U8, ReadOnly, Unmapped),
        &[inputs as u8],
    );
    for sub in 1..=inputs as u8 {
        od.insert(
            COMMAND_INPUTS,
            sub,
            Object::new("command input", F64, ReadWrite, Rx),
            &[],
        );
    }
    od
}

/// The mapping a loop uses when every signal travels as REAL64: see [`mapping`].
pub fn default_mapping(sensors: usize, inputs: usize) -> (Vec<Mapped>, Vec<Mapped>) {
    let rx: Vec<Mapped> = (1..=inputs as u8).map(input_real64).collect();
    let tx: Vec<Mapped> = (1..=sensors as u8).map(sensor_real64).collect();
    mapping(&tx, &rx)
}

/// The REAL64 object that carries sensor signal `sub` (1-based).
pub fn sensor_real64(sub: u8) -> Mapped {
    Mapped {
        index: SENSOR_SIGNALS,
        sub,
        bits: 64,
    }
}

/// The REAL64 object that carries command input `sub` (1-based).
pub fn input_real64(sub: u8) -> Mapped {
    Mapped {
        index: COMMAND_INPUTS,
        sub,
        bits: 64,
    }
}

/// The mapping a loop uses: outputs controlword, command cycle and the objects carrying the
/// rig's inputs (in its layout's order); inputs statusword, error code, feedback and applied
/// cycles and the objects carrying the rig's sensor signals.
pub fn mapping(sensor_objects: &[Mapped], input_objects: &[Mapped]) -> (Vec<Mapped>, Vec<Mapped>) {
    let m = |index, sub, bits| Mapped { index, sub, bits };
    let mut rx = vec![m(CONTROLWORD, 0, 16), m(COMMAND_CYCLE, 0, 32)];
    rx.extend_from_slice(input_objects);
    let mut tx = vec![
        m(STATUSWORD, 0, 16),
        m(ERROR_CODE, 0, 16),
        m(FEEDBACK_CYCLE, 0, 32),
        m(APPLIED_CYCLE, 0, 32),
    ];
    tx.extend_from_slice(sensor_objects);
    (rx, tx)
}

/// The drive object that carries one of the loop's signals, its type and scale (SI value =
/// raw × scale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carrier {
    pub object: Mapped,
    pub kind: ObjectType,
    pub scale: f64,
}

impl Carrier {
    /// The REAL64 object of the hil objects, exact.
    pub fn real64(object: Mapped) -> Carrier {
        Carrier {
            object,
            kind: ObjectType::F64,
            scale: 1.0,
        }
    }
}

/// What carries each of `names` (a rig's sensor signals or inputs, in order): the object
/// `maps` gives it (`[[drive.sensor]]`, `[[drive.inputs]]`), else the REAL64 object `real64`
/// makes of its 1-based position. A map naming no signal of `names` is an error.
pub fn carriers(
    maps: &[ObjectMap],
    names: &[String],
    real64: fn(u8) -> Mapped,
    what: &str,
) -> Result<Vec<Carrier>, String> {
    if let Some(stray) = maps.iter().find(|m| !names.contains(&m.signal)) {
        return Err(format!(
            "[drive] {what} `{}`: the rig has no such {what} (it has {})",
            stray.signal,
            names.join(", ")
        ));
    }
    names
        .iter()
        .enumerate()
        .map(|(i, name)| match maps.iter().find(|m| &m.signal == name) {
            Some(m) => {
                let (index, sub) = m.address()?;
                Ok(Carrier {
                    object: Mapped {
                        index,
                        sub,
                        bits: m.kind.bits(),
                    },
                    kind: m.kind,
                    scale: m.scale,
                })
            }
            None => Ok(Carrier::real64(real64(i as u8 + 1))),
        })
        .collect()
}

/// Where an object lies in a process image, and its size in bytes.
pub fn offset_of(image: &[Mapped], index: u16, sub: u8) -> Option<(usize, usize)> {
    let mut at = 0;
    for m in image {
        let n = usize::from(m.bits) / 8;
        if m.index == index && m.sub == sub {
            return Some((at, n));
        }
        at += n;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::{image_bytes, process_image};

    #[test]
    fn the_default_mapping_is_valid_in_the_dictionary() {
        let od = dictionary(EMULATED, "drive", 3, 1);
        let rx = process_image(&od, RXPDO_ASSIGN, RXPDO, Mapping::Rx).unwrap();
        let tx = process_image(&od, TXPDO_ASSIGN, TXPDO, Mapping::Tx).unwrap();
        assert_eq!((rx.clone(), tx.clone()), default_mapping(3, 1));
        assert_eq!(image_bytes(&rx), 2 + 4 + 8);
        assert_eq!(image_bytes(&tx), 2 + 2 + 4 + 4 + 3 * 8);
        assert_eq!(offset_of(&tx, SENSOR_SIGNALS, 2), Some((12 + 8, 8)));
        assert_eq!(offset_of(&rx, TARGET_TORQUE, 0), None);
        assert_eq!(od.u32(DEVICE_TYPE, 0), 0x0002_0192);
    }

    #[test]
    fn a_rig_file_puts_a_signal_in_a_standard_object() {
        let maps = vec![hil_drive_link::ObjectMap {
            signal: "b".into(),
            object: "0x6064:00".into(),
            kind: ObjectType::I32,
            scale: 1e-7,
        }];
        let names = vec!["a".to_string(), "b".to_string()];
        let c = carriers(&maps, &names, sensor_real64, "sensor signal").unwrap();
        assert_eq!(c[0], Carrier::real64(sensor_real64(1)));
        assert_eq!(c[1].object, Mapped::from_word(0x6064_0020));
        assert_eq!(c[1].scale, 1e-7);
        let (_, tx) = mapping(&[c[0].object, c[1].object], &[]);
        let od = dictionary(EMULATED, "drive", 2, 1);
        let mut od = od;
        od.set(TXPDO, 0, &[tx.len() as u8]);
        for (i, m) in tx.iter().enumerate() {
            od.set(TXPDO, i as u8 + 1, &m.word().to_le_bytes());
        }
        assert!(process_image(&od, TXPDO_ASSIGN, TXPDO, Mapping::Tx).is_ok());
        let stray = carriers(&maps, &["a".to_string()], sensor_real64, "sensor signal");
        assert!(
            stray
                .unwrap_err()
                .contains("sensor signal `b`: the rig has no such")
        );
    }
}
