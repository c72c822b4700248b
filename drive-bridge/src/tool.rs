//! `hil drive scan IFACE` and `hil drive check IFACE`: what is on a bus, and whether a loop's
//! rig can run on its drive, before a loop is started (`hil_ethercat::scan`). `hil` runs them
//! here, where the MainDevice is linked.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use hil_ethercat::maindevice::BusOptions;
use hil_ethercat::scan::{self, Entry, Found};
use hil_ethercat::servo;
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::BadInput;

#[derive(Parser, Debug)]
#[command(
    name = "hil drive",
    about = "What is on an EtherCAT bus, before a loop runs on it"
)]
pub struct DriveTool {
    #[command(subcommand)]
    command: DriveCommand,
}

// Parsed once per process: the size of the larger variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
enum DriveCommand {
    /// List each SubDevice on the bus: identity, name, state, mailbox, distributed clocks,
    /// the CiA 402 modes it offers (0x6502) and the PDOs assigned to it.
    Scan {
        /// The network interface of the bus.
        interface: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Whether the loop's rig can run on the bus's first drive, and with which mapping: the
    /// drive is configured in PRE-OP as the bridge would, then the bus goes back to INIT.
    Check {
        /// The network interface of the bus.
        interface: String,
        #[command(flatten)]
        loop_args: LoopArgs,
        /// The drive's ESI file: the PDOs are chosen from it (sets [drive] esi).
        #[arg(long, value_name = "FILE")]
        esi: Option<std::path::PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: &[std::ffi::OsString]) -> anyhow::Result<()> {
    // Its usage lines say `hil drive`, the command the user typed.
    let matches = DriveTool::command()
        .bin_name("hil drive")
        .try_get_matches_from(args)
        .unwrap_or_else(|e| e.exit());
    let tool = DriveTool::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    match tool.command {
        DriveCommand::Scan { interface, json } => {
            exists(&interface)?;
            let found = scan::scan(&interface).map_err(|e| anyhow::anyhow!("{e}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&found)?);
            } else if found.is_empty() {
                println!("ethercat://{interface}: no SubDevice answers");
            } else {
                for f in &found {
                    print!("{}", describe(f));
                }
            }
            Ok(())
        }
        DriveCommand::Check {
            interface,
            loop_args,
            esi,
            json,
        } => {
            exists(&interface)?;
            // The bus to check is the one named here, whatever the file's [drive] url says.
            let mut file = loop_args.load().map_err(BadInput::from_display)?;
            file.drive.insert(
                "url".into(),
                toml::Value::String(format!("ethercat://{interface}")),
            );
            if let Some(esi) = esi {
                file.drive
                    .insert("esi".into(), toml::Value::String(esi.display().to_string()));
            }
            let plan = Plan::of_file(&file).map_err(BadInput::from_display)?;
            let drive = plan.config.drive.clone().unwrap_or_default();
            let rig = &plan.config.rig;
            let inputs = plan.layouts.command.names()[..plan.inputs].to_vec();
            let sensors = plan.layouts.sensor.names().to_vec();
            let options = BusOptions {
                interface: interface.clone(),
                sensors: servo::carriers(rig, &drive.sensor, &sensors, "sensor signal")
                    .map_err(BadInput)?,
                inputs: servo::carriers(rig, &drive.inputs, &inputs, "input").map_err(BadInput)?,
                sensor_names: sensors,
                input_names: inputs,
                cycle_ns: plan.settings().dt_ns(),
                pdu_timeout: std::time::Duration::from_millis(100),
                state_timeout: std::time::Duration::from_secs(5),
                fifo_priority: None,
                dc: drive.sync == hil_drive_link::SyncMode::Dc,
                rig: rig.name().to_string(),
                mode: drive.mode,
                esi: crate::read_esi(&drive)?,
            };
            let checked = scan::check(&options).map_err(|e| anyhow::anyhow!("{e}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&checked)?);
            } else {
                print!("{}", describe(&checked.drive));
                println!(
                    "rig `{}` runs on it in {} at {} Hz with",
                    rig.name(),
                    drive.mode.name(),
                    plan.settings().rate_hz
                );
                println!("  RxPDO {:#06x}: {}", servo::RXPDO, entries(&checked.rx));
                println!("  TxPDO {:#06x}: {}", servo::TXPDO, entries(&checked.tx));
            }
            Ok(())
        }
    }
}

fn exists(interface: &str) -> Result<(), BadInput> {
    if std::path::Path::new("/sys/class/net")
        .join(interface)
        .exists()
    {
        Ok(())
    } else {
        Err(BadInput(format!(
            "no network interface `{interface}` on this machine"
        )))
    }
}

fn entries(list: &[Entry]) -> String {
    list.iter()
        .map(|e| {
            format!(
                "{:#06x}:{:02x} {} ({} bits)",
                e.index, e.sub, e.name, e.bits
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn describe(f: &Found) -> String {
    let mut out = format!(
        "{}: `{}` vendor {:#010x} product {:#010x} revision {:#010x} serial {}, {}, mailbox {}, \
         distributed clocks {}\n",
        f.position,
        f.name,
        f.vendor,
        f.product,
        f.revision,
        f.serial,
        f.state,
        if f.mailbox.is_empty() {
            "none".to_string()
        } else {
            f.mailbox.join(" ")
        },
        f.distributed_clocks
    );
    if let Some(word) = f.supported_modes {
        out += &format!("   modes (0x6502 = {word:#010x}): {}\n", f.modes.join(" "));
    }
    for (what, pdos) in [("RxPDO", &f.rx_pdos), ("TxPDO", &f.tx_pdos)] {
        for p in pdos {
            out += &format!("   {what} {:#06x}: {}\n", p.index, entries(&p.entries));
        }
    }
    for note in &f.notes {
        out += &format!("   could not read {note}\n");
    }
    out
}
