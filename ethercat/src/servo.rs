//! The object dictionary of a CiA 402 servo drive (IEC 61800-7-201) in cyclic synchronous
//! torque, velocity or position mode, as the emulated drive holds it and as the bridge maps it: standard objects
//! only (0x1000–0x1FFF communication, 0x6000–0x6FFF drive profile), so that any vendor's
//! drive can stand where the emulated one does. Each of a rig's signals travels in one
//! standard object ([`Carrier`]: its type and scale to SI units), and both ends of the link,
//! and the simulated plant of the same loop, quantise it the same way.

use hil_drive_link::cia402::{TARGET_POSITION_SIGNAL, TARGET_VELOCITY_SIGNAL};
use hil_drive_link::{ObjectMap, ObjectType};
use hil_rig::RigConfig;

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
pub const RATED_TORQUE: u16 = 0x6076;
pub const TARGET_POSITION: u16 = 0x607A;
pub const DIGITAL_INPUTS: u16 = 0x60FD;
pub const TARGET_VELOCITY: u16 = 0x60FF;
pub const SUPPORTED_MODES: u16 = 0x6502;
/// The tick a command answers (RxPDO), UNSIGNED32.
/// 0x6060: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;
/// 0x1C32:01: synchronous with the SM2 event (each new output image is a cycle).
pub const SYNC_SM2: u16 = 0x0001;
/// 0x1C32:01: synchronous with SYNC0 (distributed clocks).
pub const SYNC_DC: u16 = 0x0002;
/// Mapping entries a PDO object offers.
pub const PDO_ENTRIES: u8 = 32;
/// 0x6502 bit of cyclic synchronous torque.
pub const SUPPORTS_CST: u32 = 1 << 9;
/// What the emulated drive offers: cyclic synchronous position, velocity and torque.
pub const SUPPORTS_CYCLIC: u32 = (1 << 7) | (1 << 8) | SUPPORTS_CST;

/// The emulated drive's identity: vendor 0x0000_0F1E is not assigned by ETG; it marks a
/// device that is software.
pub const EMULATED: Identity = Identity {
    vendor: 0x0000_0F1E,
    product: 0x0000_0402,
    revision: 0x0001_0000,
    serial: 1,
};

/// The dictionary of a drive whose PDOs map what `sensors` and `inputs` carry (the rig's
/// signals, in its layout's order), as [`mapping`] lays them out.
pub fn dictionary(
    identity: Identity,
    name: &str,
    sensors: &[Carrier],
    inputs: &[Carrier],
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
    insert_identity(&mut od, identity);
    insert_sync_manager_types(&mut od);
    let objects = |c: &[Carrier]| c.iter().map(|c| c.object).collect::<Vec<_>>();
    let (rx, tx) = mapping(&objects(sensors), &objects(inputs));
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
    insert_sync_manager_parameters(&mut od);
    let profile: [(u16, &'static str, DataType, Access, Mapping); 14] = [
        (ERROR_CODE, "error code", U16, ReadOnly, Tx),
        (CONTROLWORD, "controlword", U16, ReadWrite, Rx),
        (STATUSWORD, "statusword", U16, ReadOnly, Tx),
        (MODES_OF_OPERATION, "modes of operation", I8, ReadWrite, Rx),
        (
            MODES_DISPLAY,
            "modes of operation display",
            I8,
            ReadOnly,
            Tx,
        ),
        (POSITION_ACTUAL, "position actual value", I32, ReadOnly, Tx),
        (VELOCITY_ACTUAL, "velocity actual value", I32, ReadOnly, Tx),
        (TARGET_TORQUE, "target torque", I16, ReadWrite, Rx),
        (TORQUE_ACTUAL, "torque actual value", I16, ReadOnly, Tx),
        (CURRENT_ACTUAL, "current actual value", I16, ReadOnly, Tx),
        (TARGET_POSITION, "target position", I32, ReadWrite, Rx),
        (TARGET_VELOCITY, "target velocity", I32, ReadWrite, Rx),
        (DIGITAL_INPUTS, "digital inputs", U32, ReadOnly, Tx),
        (
            RATED_TORQUE,
            "motor rated torque [mN·m]",
            U32,
            ReadOnly,
            Unmapped,
        ),
    ];
    for (index, name, data_type, access, mapping) in profile {
        od.insert(index, 0, Object::new(name, data_type, access, mapping), &[]);
    }
    od.set(MODES_OF_OPERATION, 0, &[MODE_CST as u8]);
    od.set(MODES_DISPLAY, 0, &[MODE_CST as u8]);
    od.set(RATED_TORQUE, 0, &1000u32.to_le_bytes());
    od.insert(
        SUPPORTED_MODES,
        0,
        Object::new("supported drive modes", U32, ReadOnly, Unmapped),
        &SUPPORTS_CYCLIC.to_le_bytes(),
    );
    od
}

/// The identity object (0x1018): vendor, product code, revision, serial number.
pub fn insert_identity(od: &mut ObjectDictionary, identity: Identity) {
    use Access::ReadOnly;
    use DataType::{U8, U32};
    od.insert(
        IDENTITY,
        0,
        Object::new("identity entries", U8, ReadOnly, Mapping::None),
        &[4],
    );
    let values = [
        identity.vendor,
        identity.product,
        identity.revision,
        identity.serial,
    ];
    for (sub, v) in (1u8..).zip(values) {
        od.insert(
            IDENTITY,
            sub,
            Object::new("identity", U32, ReadOnly, Mapping::None),
            &v.to_le_bytes(),
        );
    }
}

/// The sync manager types (0x1C00): mailbox out, mailbox in, outputs, inputs.
pub fn insert_sync_manager_types(od: &mut ObjectDictionary) {
    use Access::ReadOnly;
    use DataType::U8;
    od.insert(
        SM_TYPES,
        0,
        Object::new("sync manager types", U8, ReadOnly, Mapping::None),
        &[4],
    );
    for (sub, kind) in (1u8..).zip([1u8, 2, 3, 4]) {
        od.insert(
            SM_TYPES,
            sub,
            Object::new("sync manager type", U8, ReadOnly, Mapping::None),
            &[kind],
        );
    }
}

/// The outputs' and inputs' sync manager parameters (0x1C32, 0x1C33: synchronisation type
/// and cycle time), both synchronised to the SM2 event at 1 ms until the MainDevice sets them.
pub fn insert_sync_manager_parameters(od: &mut ObjectDictionary) {
    use Access::{ReadOnly, ReadWrite};
    use DataType::{U8, U16, U32};
    for parameters in [SM2_PARAMETERS, SM3_PARAMETERS] {
        od.insert(
            parameters,
            0,
            Object::new("entries", U8, ReadOnly, Mapping::None),
            &[2],
        );
        od.insert(
            parameters,
            1,
            Object::new("synchronisation type", U16, ReadWrite, Mapping::None),
            &SYNC_SM2.to_le_bytes(),
        );
        od.insert(
            parameters,
            2,
            Object::new("cycle time [ns]", U32, ReadWrite, Mapping::None),
            &1_000_000u32.to_le_bytes(),
        );
    }
}

/// The name CiA 301 and CiA 402 give a standard object, for what a refusal says.
pub fn object_name(index: u16) -> &'static str {
    match index {
        DEVICE_TYPE => "device type",
        ERROR_REGISTER => "error register",
        IDENTITY => "identity",
        ERROR_CODE => "error code",
        CONTROLWORD => "controlword",
        STATUSWORD => "statusword",
        MODES_OF_OPERATION => "modes of operation",
        MODES_DISPLAY => "modes of operation display",
        POSITION_ACTUAL => "position actual value",
        VELOCITY_ACTUAL => "velocity actual value",
        TARGET_TORQUE => "target torque",
        RATED_TORQUE => "motor rated torque",
        TORQUE_ACTUAL => "torque actual value",
        CURRENT_ACTUAL => "current actual value",
        TARGET_POSITION => "target position",
        DIGITAL_INPUTS => "digital inputs",
        TARGET_VELOCITY => "target velocity",
        SUPPORTED_MODES => "supported drive modes",
        0x6000..=0x6FFF => "a drive profile object",
        _ => "not a standard object",
    }
}

/// The mapping a loop uses: outputs the controlword, then the objects carrying the rig's
/// inputs (in its layout's order); inputs the statusword, the error code, then the objects
/// carrying the rig's sensor signals. An object that carries two signals is mapped once.
pub fn mapping(sensor_objects: &[Mapped], input_objects: &[Mapped]) -> (Vec<Mapped>, Vec<Mapped>) {
    let m = |index, sub, bits| Mapped { index, sub, bits };
    let mut rx = vec![m(CONTROLWORD, 0, 16)];
    let mut tx = vec![m(STATUSWORD, 0, 16), m(ERROR_CODE, 0, 16)];
    for (image, objects) in [(&mut rx, input_objects), (&mut tx, sensor_objects)] {
        for o in objects {
            if !image.iter().any(|m| m.index == o.index && m.sub == o.sub) {
                image.push(*o);
            }
        }
    }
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
    pub fn new(index: u16, kind: ObjectType, scale: f64) -> Carrier {
        Carrier {
            object: Mapped {
                index,
                sub: 0,
                bits: kind.bits(),
            },
            kind,
            scale,
        }
    }

    /// The value as it arrives at the far end: rounded to the object's raw steps and
    /// saturated to its range, as the drive's link carries it.
    pub fn quantise(&self, value: f64) -> f64 {
        self.kind
            .decode(&self.kind.encode(value, self.scale), self.scale)
    }
}

/// The standard object that carries a built-in rig's signal unless the loop's `[drive]`
/// names another: positions in the position actual value (0x6064) in the rig's encoder
/// counts, a tachometer in the velocity actual value (0x606C) in µV, speeds in it in
/// µrad/s, voltage or current commands in the target torque (0x6071) in thousandths, and the
/// set points of CSP and CSV in the target position (0x607A) and target velocity (0x60FF) in
/// the position's counts (per second).
pub fn standard_carrier(rig: &RigConfig, signal: &str) -> Option<Carrier> {
    use ObjectType::{I16, I32};
    let encoder_step = match rig {
        RigConfig::Emps(r) => Some(r.nominal.encoder_step_m),
        RigConfig::EmpsLqg(r) => Some(r.nominal.encoder_step_m()),
        _ => None,
    };
    match signal {
        "position_m" => Some(Carrier::new(
            POSITION_ACTUAL,
            I32,
            encoder_step.filter(|s| *s > 0.0).unwrap_or(1e-7),
        )),
        "motor_angle_rad" => Some(Carrier::new(POSITION_ACTUAL, I32, 1e-6)),
        "tacho_v" | "motor_speed_rad_s" => Some(Carrier::new(VELOCITY_ACTUAL, I32, 1e-6)),
        "vir_v" | "u_servo_v" | "current_a" => Some(Carrier::new(TARGET_TORQUE, I16, 1e-3)),
        // Set points in the position's counts (and counts per second), as drives count them.
        TARGET_POSITION_SIGNAL | TARGET_VELOCITY_SIGNAL => {
            let position = standard_carrier(rig, "position_m")?;
            let index = if signal == TARGET_POSITION_SIGNAL {
                TARGET_POSITION
            } else {
                TARGET_VELOCITY
            };
            Some(Carrier::new(index, I32, position.scale))
        }
        _ => None,
    }
}

/// What carries each of `names` (a rig's sensor signals or inputs, in order): the object
/// `maps` gives it (`[[drive.sensor]]`, `[[drive.inputs]]`), else its [`standard_carrier`].
/// A map naming no signal of `names`, a signal nothing carries and two signals in one
/// object are errors.
pub fn carriers(
    rig: &RigConfig,
    maps: &[ObjectMap],
    names: &[String],
    what: &str,
) -> Result<Vec<Carrier>, String> {
    if let Some(stray) = maps.iter().find(|m| !names.contains(&m.signal)) {
        return Err(format!(
            "[drive] {what} `{}`: the rig has no such {what} (it has {})",
            stray.signal,
            names.join(", ")
        ));
    }
    let mut carriers: Vec<Carrier> = Vec::with_capacity(names.len());
    for name in names {
        let carrier = match maps.iter().find(|m| &m.signal == name) {
            Some(m) => {
                let (index, sub) = m.address()?;
                Carrier {
                    object: Mapped {
                        index,
                        sub,
                        bits: m.kind.bits(),
                    },
                    kind: m.kind,
                    scale: m.scale,
                }
            }
            None => standard_carrier(rig, name).ok_or_else(|| {
                format!(
                    "[drive] {what} `{name}` of rig `{}`: no standard object carries it by \
                     default; name one in [[drive.{}]] (signal, object, type, scale)",
                    rig.name(),
                    if what == "input" { "inputs" } else { "sensor" }
                )
            })?,
        };
        if let Some(twin) = names.iter().zip(&carriers).find(|(_, c)| {
            c.object.index == carrier.object.index && c.object.sub == carrier.object.sub
        }) {
            return Err(format!(
                "[drive] {what}s `{}` and `{name}` both travel in {:#06x}:{:02x}: one object \
                 carries one signal",
                twin.0, carrier.object.index, carrier.object.sub
            ));
        }
        if !(0x6000..=0x6FFF).contains(&carrier.object.index) {
            return Err(format!(
                "[drive] {what} `{name}`: object {:#06x} is outside the drive profile \
                 (0x6000–0x6FFF); the bridge maps standard objects only",
                carrier.object.index
            ));
        }
        carriers.push(carrier);
    }
    Ok(carriers)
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

    fn emps() -> RigConfig {
        RigConfig::Emps(Default::default())
    }

    fn emps_carriers() -> (Vec<Carrier>, Vec<Carrier>) {
        let rig = emps();
        let sensors = carriers(&rig, &[], &["position_m".into()], "sensor signal").unwrap();
        let inputs = carriers(&rig, &[], &["vir_v".into()], "input").unwrap();
        (sensors, inputs)
    }

    #[test]
    fn the_loops_mapping_is_valid_in_the_dictionary_and_standard_only() {
        let (sensors, inputs) = emps_carriers();
        let od = dictionary(EMULATED, "drive", &sensors, &inputs);
        let rx = process_image(&od, RXPDO_ASSIGN, Mapping::Rx).unwrap();
        let tx = process_image(&od, TXPDO_ASSIGN, Mapping::Tx).unwrap();
        let objects = |c: &[Carrier]| c.iter().map(|c| c.object).collect::<Vec<_>>();
        assert_eq!(
            (rx.clone(), tx.clone()),
            mapping(&objects(&sensors), &objects(&inputs))
        );
        // controlword + target torque; statusword + error code + position actual.
        assert_eq!(image_bytes(&rx), 2 + 2);
        assert_eq!(image_bytes(&tx), 2 + 2 + 4);
        assert_eq!(offset_of(&tx, POSITION_ACTUAL, 0), Some((4, 4)));
        assert_eq!(offset_of(&rx, TARGET_TORQUE, 0), Some((2, 2)));
        assert_eq!(od.u32(DEVICE_TYPE, 0), 0x0002_0192);
        for index in rx.iter().chain(&tx).map(|m| m.index) {
            assert!((0x6000..=0x6FFF).contains(&index), "{index:#06x}");
        }
    }

    #[test]
    fn a_signal_travels_in_the_rigs_encoder_counts() {
        let (sensors, inputs) = emps_carriers();
        assert_eq!(sensors[0].object, Mapped::from_word(0x6064_0020));
        assert_eq!(sensors[0].scale, 5e-8);
        // An encoder reading is a whole number of counts: it arrives bit for bit.
        let y = (1.234_567_89e-3_f64 / 5e-8).round() * 5e-8;
        assert_eq!(sensors[0].quantise(y).to_bits(), y.to_bits());
        // A voltage arrives in millivolts, saturated to the INTEGER16's range.
        assert_eq!(inputs[0].quantise(1.23456), 1.235);
        assert_eq!(inputs[0].quantise(40.0), 32.767);
    }

    #[test]
    fn a_loop_file_puts_a_signal_in_another_standard_object() {
        let rig = emps();
        let maps = vec![hil_drive_link::ObjectMap {
            signal: "position_m".into(),
            object: "0x6064:00".into(),
            kind: ObjectType::I32,
            scale: 1e-7,
        }];
        let names = vec!["position_m".to_string()];
        let c = carriers(&rig, &maps, &names, "sensor signal").unwrap();
        assert_eq!(c[0].scale, 1e-7);
        let stray = carriers(&rig, &maps, &["a".to_string()], "sensor signal");
        assert!(
            stray
                .unwrap_err()
                .contains("sensor signal `position_m`: the rig has no such")
        );
        let vendor = vec![hil_drive_link::ObjectMap {
            object: "0x2100:01".into(),
            ..maps[0].clone()
        }];
        let refused = carriers(&rig, &vendor, &names, "sensor signal").unwrap_err();
        assert!(refused.contains("outside the drive profile"), "{refused}");
        let unknown = carriers(&rig, &[], &["force_n".to_string()], "sensor signal").unwrap_err();
        assert!(
            unknown.contains("no standard object carries it"),
            "{unknown}"
        );
        let twice = carriers(
            &RigConfig::EmpsLqg(Default::default()),
            &[],
            &["position_m".to_string(), "position_m".to_string()],
            "sensor signal",
        )
        .unwrap_err();
        assert!(twice.contains("both travel in 0x6064:00"), "{twice}");
    }
}
