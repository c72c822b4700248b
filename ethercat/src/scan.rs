//! What is on a bus, before a loop runs on it (feature `maindevice`): [`scan`] lists each
//! SubDevice — identity, name, state, mailbox, distributed clocks, the CiA 402 modes it offers
//! (0x6502) and the PDOs assigned to its sync managers with what they map — and [`check`]
//! says whether a rig's loop can run on the first one, with which mapping, by configuring it
//! in PRE-OP as the bridge would and taking the bus back to INIT. Both read standard objects
//! only; an object a drive does not have is said, not fatal.

use std::time::Duration;

use ethercrab::{MainDevice, MainDeviceConfig, RetryBehaviour};
use serde::Serialize;

use crate::maindevice::{BusError, BusOptions, configure, open_frames};
use crate::od::Mapped;
use crate::servo;

const MAX_SUBDEVICES: usize = 16;
const MAX_PDI: usize = 1024;

/// One PDO as the drive has it assigned: its index and the entries it maps.
#[derive(Debug, Clone, Serialize)]
pub struct Pdo {
    pub index: u16,
    pub entries: Vec<Entry>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Entry {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
    pub name: &'static str,
}

impl From<Mapped> for Entry {
    fn from(m: Mapped) -> Entry {
        Entry {
            index: m.index,
            sub: m.sub,
            bits: m.bits,
            name: servo::object_name(m.index),
        }
    }
}

/// One SubDevice as a scan finds it.
#[derive(Debug, Clone, Serialize)]
pub struct Found {
    pub position: usize,
    pub name: String,
    pub vendor: u32,
    pub product: u32,
    pub revision: u32,
    pub serial: u32,
    pub state: String,
    /// Mailbox protocols from the SII (CoE, FoE, EoE, SoE, AoE).
    pub mailbox: Vec<&'static str>,
    pub distributed_clocks: String,
    /// 0x6502, where the drive has it.
    pub supported_modes: Option<u32>,
    /// The CiA 402 modes that word names.
    pub modes: Vec<&'static str>,
    /// Assigned to SM2 (0x1C12) and SM3 (0x1C13).
    pub rx_pdos: Vec<Pdo>,
    pub tx_pdos: Vec<Pdo>,
    /// What could not be read, and why.
    pub notes: Vec<String>,
}

/// What [`check`] found: the drive, and the PDO mapping the loop would use on it.
#[derive(Debug, Clone, Serialize)]
pub struct Checked {
    pub drive: Found,
    pub rx: Vec<Entry>,
    pub tx: Vec<Entry>,
}

/// The CiA 402 modes of a 0x6502 word (IEC 61800-7-201 §6.2.3).
pub fn mode_names(word: u32) -> Vec<&'static str> {
    let names = [
        (0, "pp"),
        (1, "vl"),
        (2, "pv"),
        (3, "tq"),
        (5, "hm"),
        (6, "ip"),
        (7, "csp"),
        (8, "csv"),
        (9, "cst"),
        (10, "cstca"),
    ];
    names
        .iter()
        .filter(|(bit, _)| word & (1 << bit) != 0)
        .map(|(_, n)| *n)
        .collect()
}

fn mailbox_names(word: u16) -> Vec<&'static str> {
    [(0, "AoE"), (1, "EoE"), (2, "CoE"), (3, "FoE"), (4, "SoE")]
        .iter()
        .filter(|(bit, _)| word & (1 << bit) != 0)
        .map(|(_, n)| *n)
        .collect()
}

fn main_device(interface: &str) -> Result<&'static MainDevice<'static>, BusError> {
    let (pdu_loop, timeouts, _frames) = open_frames(
        interface,
        Duration::from_millis(100),
        Duration::from_secs(5),
        None,
    )?;
    let config = MainDeviceConfig {
        dc_static_sync_iterations: 0,
        retry_behaviour: RetryBehaviour::Count(2),
    };
    // One MainDevice for the process's one PDU storage: it lives as long as the process.
    Ok(Box::leak(Box::new(MainDevice::new(
        pdu_loop, timeouts, config,
    ))))
}

/// Every SubDevice on the bus at `interface`, in bus order; the bus is left in INIT.
pub fn scan(interface: &str) -> Result<Vec<Found>, BusError> {
    on_the_bus(interface, async |md, group| {
        let mut found = Vec::new();
        for (position, sd) in group.iter(md).enumerate() {
            found.push(describe(md, &sd, position).await);
        }
        Ok(found)
    })
}

/// Whether the loop `options` describes can run on the first SubDevice of its bus: the drive
/// is configured in PRE-OP as the bridge configures it (modes, objects, PDO mapping, cycle),
/// then the bus goes back to INIT. A refusal is the error the bridge would end with.
pub fn check(options: &BusOptions) -> Result<Checked, BusError> {
    let interface = options.interface.as_str();
    on_the_bus(interface, async |md, group| {
        let sd = group.subdevice(md, 0).map_err(|_| BusError::Drive {
            interface: interface.to_string(),
            reason: "no EtherCAT SubDevice answers on the bus".into(),
        })?;
        let id = sd.identity();
        let who = format!(
            "drive {:#x}:{:#x} (`{}`)",
            id.vendor_id,
            id.product_id,
            sd.name()
        );
        let outcome = configure(&sd, options, &who).await;
        let drive = describe(md, &sd, 0).await;
        let (rx, tx) = outcome.map_err(|e| e.into_bus_error(interface))?;
        Ok(Checked {
            drive,
            rx: rx.into_iter().map(Entry::from).collect(),
            tx: tx.into_iter().map(Entry::from).collect(),
        })
    })
}

type PreOpGroup = ethercrab::SubDeviceGroup<
    MAX_SUBDEVICES,
    MAX_PDI,
    ethercrab::DefaultLock,
    ethercrab::subdevice_group::PreOp,
>;

/// Scans the bus at `interface` to PRE-OP, runs `look` on it, and takes the bus back to INIT
/// whatever `look` found.
fn on_the_bus<T>(
    interface: &str,
    look: impl AsyncFnOnce(&MainDevice<'static>, &PreOpGroup) -> Result<T, BusError>,
) -> Result<T, BusError> {
    let md = main_device(interface)?;
    let bus = |what: &'static str| {
        move |e: ethercrab::error::Error| BusError::Bus {
            interface: interface.to_string(),
            what,
            detail: e.to_string(),
        }
    };
    smol::block_on(async {
        let group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .map_err(bus("scanning the bus"))?;
        let seen = look(md, &group).await;
        group
            .into_init(md)
            .await
            .map_err(bus("taking the bus back to INIT"))?;
        seen
    })
}

async fn describe<S>(
    md: &MainDevice<'_>,
    sd: &ethercrab::SubDeviceRef<'_, S>,
    position: usize,
) -> Found
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    let id = sd.identity();
    let mut notes = Vec::new();
    let state = match sd.status().await {
        Ok((state, _)) => format!("{state:?}"),
        Err(e) => {
            notes.push(format!("AL status: {e}"));
            "unknown".into()
        }
    };
    // The SII's mailbox protocol word (ETG.2010 word 0x1C).
    let mailbox = match sd.eeprom_read::<u16>(md, 0x1C).await {
        Ok(word) => mailbox_names(word),
        Err(e) => {
            notes.push(format!("SII mailbox protocols: {e}"));
            Vec::new()
        }
    };
    let coe = mailbox.contains(&"CoE");
    let supported_modes = if coe {
        match sd.sdo_read::<u32>(servo::SUPPORTED_MODES, 0).await {
            Ok(word) => Some(word),
            Err(e) => {
                notes.push(format!("0x6502 (supported drive modes): {e}"));
                None
            }
        }
    } else {
        None
    };
    let (mut rx_pdos, mut tx_pdos) = (Vec::new(), Vec::new());
    if coe {
        for (assign, pdos) in [
            (servo::RXPDO_ASSIGN, &mut rx_pdos),
            (servo::TXPDO_ASSIGN, &mut tx_pdos),
        ] {
            if let Err(note) = read_assignment(sd, assign, pdos).await {
                notes.push(note);
            }
        }
    }
    Found {
        position,
        name: sd.name().to_string(),
        vendor: id.vendor_id,
        product: id.product_id,
        revision: id.revision,
        serial: id.serial,
        state,
        mailbox,
        distributed_clocks: format!("{:?}", sd.dc_support()),
        modes: supported_modes.map(mode_names).unwrap_or_default(),
        supported_modes,
        rx_pdos,
        tx_pdos,
        notes,
    }
}

/// The PDOs `assign` (0x1C12 or 0x1C13) lists, with their entries.
async fn read_assignment<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    assign: u16,
    pdos: &mut Vec<Pdo>,
) -> Result<(), String>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    let n: u8 = sd
        .sdo_read(assign, 0)
        .await
        .map_err(|e| format!("{assign:#06x} (PDO assignment): {e}"))?;
    for i in 1..=n {
        let index: u16 = sd
            .sdo_read(assign, i)
            .await
            .map_err(|e| format!("{assign:#06x}:{i:02x}: {e}"))?;
        let count: u8 = sd
            .sdo_read(index, 0)
            .await
            .map_err(|e| format!("PDO {index:#06x}: {e}"))?;
        let mut entries = Vec::new();
        for j in 1..=count {
            let word: u32 = sd
                .sdo_read(index, j)
                .await
                .map_err(|e| format!("PDO {index:#06x}:{j:02x}: {e}"))?;
            entries.push(Entry::from(Mapped::from_word(word)));
        }
        pdos.push(Pdo { index, entries });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_modes_word_names_the_cia402_modes() {
        // Cyclic synchronous position, velocity and torque, and homing.
        assert_eq!(
            mode_names((1 << 7) | (1 << 8) | (1 << 9) | (1 << 5)),
            ["hm", "csp", "csv", "cst"]
        );
        assert_eq!(mailbox_names(0x0004), ["CoE"]);
        assert!(mode_names(0).is_empty());
    }
}
