//! `hil`: the command of the product. Thin glue over the library crates: each subcommand
//! parses, validates, and hands over.

mod drive_emu;
mod mcap_cmd;
mod replay;
mod set;
mod status;
mod stop;
mod summary;
mod up;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use std::ffi::OsString;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use hil_loop::LoopModels;
use hil_plan::Plan;
use hil_plan::settings::{LoopArgs, LoopFile};
use hil_runtime::cli::{BadInput, exit_with, parse_cli, require_loopback};

#[derive(Parser, Debug)]
#[command(
    name = "hil",
    version,
    about = "Zero-copy multi-process hardware-in-the-loop middleware"
)]
struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Subcommand, Debug)]
enum Commands {
    /// Start a loop of separate processes (plant, controller, reference generator, logger).
    Up(UpArgs),
    /// The running loops of this user; with --loop, its processes, streams and clock.
    Status(status::StatusArgs),
    /// Quick stop of a running loop: it stops at the next tick and a drive is sent the CiA 402
    /// quick stop (as a second Ctrl-C at `hil up` does).
    Stop(stop::StopArgs),
    /// Change a controller parameter of a running loop at a tick boundary (`ctrl.kp_1_s=150`).
    Set(set::SetArgs),
    /// Run the same loop in this one process, without IPC: the reference implementation.
    Run(RunArgs),
    /// Inspect MCAP recordings.
    Mcap {
        #[command(subcommand)]
        command: McapCommands,
    },
    /// Convert a recording into a Rerun file with the live bridge's entity paths and blueprint.
    Convert {
        /// The MCAP recording.
        mcap: PathBuf,
        /// The Rerun file to write.
        rrd: PathBuf,
    },
    /// Latency and throughput benchmarks, each beside its baseline in the same run (`hil-bench`;
    /// `hil bench --help` lists its options).
    #[command(disable_help_flag = true)]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// A drive emulator behind a real socket (UDP drive link, or an EtherCAT SubDevice on an
    /// interface): the rig's plant model, the CiA 402 state machine, a command watchdog and
    /// fault injection (the stand-in for a real drive).
    DriveEmu(drive_emu::DriveEmuArgs),
    /// What is on an EtherCAT bus before a loop runs on it: `hil drive scan IFACE` lists each
    /// SubDevice (identity, state, mailbox, modes, PDOs), `hil drive check IFACE --config F`
    /// says whether the loop's rig can run on its drive and with which mapping.
    #[command(disable_help_flag = true)]
    Drive {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Run a rig's study: every controller on every scenario, metrics, tables and figures.
    #[command(disable_help_flag = true)]
    Experiment {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Identify a model: from a measured record (`--data`), or a rig's simulated bench.
    #[command(disable_help_flag = true)]
    Ident {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Feed a recording's sensor and reference streams into a controller process and compare
    /// its commands with the recorded ones (regression of a controller change).
    Replay(replay::ReplayArgs),
    /// Write the plant of a rig as a co-simulation FMU (FMI 3.0 or 2.0), its parameters the
    /// rig's (e.g. identified by `hil ident --write-plant`).
    #[command(disable_help_flag = true)]
    ExportFmu {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Draw the standard views of a recording as PNG files.
    #[command(disable_help_flag = true)]
    Plot {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PlantKind {
    /// The rig's simulated plant.
    Sim,
    /// A real drive behind a hardware bridge.
    Bridge,
    /// The program of the user's that the loop file's `[plant] kind = "process"` names.
    Process,
    /// A model of the user's as an FMU: `--fmu FILE`, or the loop file's `[plant] kind =
    /// "fmu"`.
    Fmu,
}

#[derive(clap::Args, Debug)]
struct RecordArgs {
    /// Directory for the run's config, reports, summary and recording (default runs/<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The MCAP recording (default <out>/run.mcap).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Also write the summary JSON here (it is always written to <out>/summary.json).
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Print only errors.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Args, Debug)]
struct UpArgs {
    #[command(flatten)]
    loop_args: LoopArgs,
    #[command(flatten)]
    record: RecordArgs,
    /// What stands in for the plant (default: the loop file's `[plant]` program if it has
    /// one, else the rig's simulated plant).
    #[arg(long, value_enum)]
    plant: Option<PlantKind>,
    /// The drive behind the bridge, e.g. udp://192.168.1.50:7700 or ethercat://eth1 (sets
    /// [drive] url).
    #[arg(long, value_name = "URL")]
    drive: Option<String>,
    /// What the bridge does when the drive faults (sets [drive] on_fault).
    #[arg(long, value_name = "stop|recover")]
    on_fault: Option<String>,
    /// The EtherCAT drive's ESI file, from its vendor: the bridge chooses its PDOs from it
    /// (sets [drive] esi).
    #[arg(long, value_name = "FILE")]
    esi: Option<PathBuf>,
    /// The FMU in the plant's place (sets [plant] kind = "fmu", path): the rig's signals bind
    /// to its variables of the same names unless the file's [plant] says otherwise.
    #[arg(long, value_name = "FILE")]
    fmu: Option<PathBuf>,
    /// Run without the logger process (no recording).
    #[arg(long)]
    no_logger: bool,
    /// Also stream every signal to this Rerun file (through the viewer bridge).
    #[arg(long, value_name = "FILE")]
    rrd: Option<PathBuf>,
    /// Also stream to a running Rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    viewer: Option<String>,
    /// Allow a viewer URL that is not on this machine.
    #[arg(long)]
    allow_remote: bool,
    /// Real-time mode: do not ask for SCHED_FIFO (normal scheduling).
    #[arg(long)]
    no_rt_priority: bool,
    /// Plant and controller spin without yielding this long before they yield (see
    /// docs/performance.md, "The wait strategy").
    #[arg(long, default_value_t = 0, value_name = "US")]
    hot_spin_us: u64,
    /// Pin the critical path (plant, controller) to the last core and everything else to the
    /// others, so that the loop's wake-ups do not cross cores.
    #[arg(long)]
    pin: bool,
    /// This host, when the loop's file places its processes on several ([hosts.<name>]):
    /// starts the processes placed here and the gateway to the others.
    #[arg(long, value_name = "NAME")]
    host: Option<String>,
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    #[command(flatten)]
    loop_args: LoopArgs,
    #[command(flatten)]
    record: RecordArgs,
}

#[derive(Subcommand, Debug)]
enum McapCommands {
    /// Channels, message counts, tick ranges and gaps of a recording.
    Info {
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild the summary and index of a recording whose writer died (every complete message
    /// is kept).
    Recover {
        file: PathBuf,
        /// Where to write the recovered file (default FILE with `.recovered.mcap`).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Join a recording's parts (its logger died and another continued in `run.1.mcap`, ...)
    /// into one file, as a logger that never died would have written it.
    Join {
        /// The first part, then its continuations in order; the first alone: it and every
        /// `<name>.N.mcap` beside it.
        #[arg(required = true, value_name = "PART")]
        parts: Vec<PathBuf>,
        /// The joined recording.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => exit_with("hil", Some(e.as_ref())),
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Commands::Up(args) => cmd_up(args),
        Commands::Status(args) => status::status(&args).map(|()| ExitCode::SUCCESS),
        Commands::Run(args) => cmd_run(args),
        Commands::Mcap {
            command: McapCommands::Info { file, json },
        } => mcap_cmd::info(&file, json),
        Commands::Mcap {
            command: McapCommands::Recover { file, out },
        } => mcap_cmd::recover(&file, out.as_deref()),
        Commands::Mcap {
            command: McapCommands::Join { parts, out },
        } => mcap_cmd::join(&parts, &out),
        Commands::Convert { mcap, rrd } => cmd_convert(&mcap, &rrd),
        Commands::Ident { args } => run_product("hil-lab", "hil ident", Some("ident"), &args),
        Commands::Experiment { args } => {
            run_product("hil-lab", "hil experiment", Some("experiment"), &args)
        }
        Commands::Plot { args } => run_product("hil-lab", "hil plot", Some("plot"), &args),
        Commands::ExportFmu { args } => {
            run_product("hil-lab", "hil export-fmu", Some("export-fmu"), &args)
        }
        Commands::Replay(args) => replay::replay(&args),
        Commands::Set(args) => set::set(&args),
        Commands::Stop(args) => stop::stop(&args),
        Commands::DriveEmu(args) => drive_emu::drive_emu(&args).map(|()| ExitCode::SUCCESS),
        Commands::Bench { args } => run_product("hil-bench", "hil bench", None, &args),
        Commands::Drive { args } => {
            run_product("hil-drive-bridge", "hil drive", Some("drive"), &args)
        }
    }
}

/// Plans a loop after `adjust` has applied flags that only one command has.
fn plan_with(
    loop_args: &LoopArgs,
    adjust: impl FnOnce(&mut LoopFile) -> Result<(), BadInput>,
) -> anyhow::Result<Plan> {
    let mut file = loop_args.load().map_err(BadInput::from_display)?;
    adjust(&mut file)?;
    Ok(Plan::of_file(&file).map_err(BadInput::from_display)?)
}

/// Creates the run directory and writes the loop's full configuration into it.
fn prepare_run(plan: &Plan, record: &RecordArgs) -> anyhow::Result<(PathBuf, PathBuf)> {
    let dir = record
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(utc_stamp()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let config_path = dir.join("loop.toml");
    std::fs::write(&config_path, plan.config.to_toml())
        .with_context(|| format!("writing {}", config_path.display()))?;
    Ok((dir, config_path))
}

fn finish(summary: &summary::Summary, dir: &Path, record: &RecordArgs) -> anyhow::Result<()> {
    let json = serde_json::to_vec_pretty(summary)?;
    std::fs::write(dir.join("summary.json"), &json)?;
    if let Some(path) = &record.summary {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    if !record.quiet {
        summary.print();
        println!("  run directory {}", dir.display());
    }
    Ok(())
}

fn cmd_up(args: UpArgs) -> anyhow::Result<ExitCode> {
    if let Some(url) = &args.viewer {
        // The bridge checks too; checking here refuses before any process starts.
        require_loopback("--viewer", url, args.allow_remote)?;
    }
    let plan = plan_with(&args.loop_args, |file| choose_plant(&args, file))?;
    let (dir, config_path) = prepare_run(&plan, &args.record)?;
    let mcap = args
        .record
        .mcap
        .clone()
        .unwrap_or_else(|| dir.join("run.mcap"));
    let summary = up::up(
        &plan,
        &config_path,
        &up::UpOptions {
            run_dir: dir.clone(),
            mcap,
            quiet: args.record.quiet,
            logger: !args.no_logger,
            rrd: args.rrd.clone(),
            viewer: args.viewer.clone(),
            allow_remote: args.allow_remote,
            rt_priority: !args.no_rt_priority,
            hot_spin_us: args.hot_spin_us,
            pin: args.pin,
            host: args.host.clone(),
        },
    )?;
    finish(&summary, &dir, &args.record)?;
    Ok(if summary.lost > 0 {
        eprintln!("hil: {} samples lost", summary.lost);
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `--plant` decides whether the loop has a `[drive]` or a `[plant]` program: a bridge needs
/// a drive, a program its section; the others are then ignored, so that one file serves all
/// three (without the flag a file's `[plant]` program runs, and its `[drive]` waits for
/// `--plant bridge`).
fn choose_plant(args: &UpArgs, file: &mut LoopFile) -> Result<(), BadInput> {
    let file_fmu = file.plant.get("kind").and_then(|k| k.as_str()) == Some("fmu");
    let kind = args.plant.unwrap_or(if args.fmu.is_some() || file_fmu {
        PlantKind::Fmu
    } else if file.plant.is_empty() {
        PlantKind::Sim
    } else {
        PlantKind::Process
    });
    if kind != PlantKind::Fmu && args.fmu.is_some() {
        return Err(BadInput("--fmu needs --plant fmu".to_string()));
    }
    if kind != PlantKind::Bridge
        && (args.drive.is_some() || args.on_fault.is_some() || args.esi.is_some())
    {
        return Err(BadInput(
            "--drive, --on-fault and --esi need --plant bridge".to_string(),
        ));
    }
    match kind {
        PlantKind::Sim => {
            // The model of a bench whose drive is on a bus sees what the bus carries.
            let on_a_bus = file
                .drive
                .get("url")
                .and_then(|u| u.as_str())
                .is_some_and(|u| {
                    matches!(
                        hil_drive_link::DriveUrl::parse(u),
                        Ok(hil_drive_link::DriveUrl::Ethercat { .. })
                    )
                });
            let drive = std::mem::take(&mut file.drive);
            if on_a_bus {
                file.simulated_drive = drive;
            }
            file.plant.clear();
        }
        PlantKind::Fmu => {
            if let Some(path) = &args.fmu {
                // The plant process may run elsewhere than this directory: the whole path.
                let path = std::fs::canonicalize(path)
                    .map_err(|e| BadInput(format!("--fmu {}: {e}", path.display())))?;
                if !file_fmu {
                    file.plant.clear();
                    file.plant
                        .insert("kind".into(), toml::Value::String("fmu".into()));
                }
                file.plant.insert(
                    "path".into(),
                    toml::Value::String(path.display().to_string()),
                );
            } else if !file_fmu {
                return Err(BadInput(
                    "--plant fmu needs --fmu FILE, or a [plant] section with kind = \"fmu\" in the loop file"
                        .to_string(),
                ));
            }
            file.drive.clear();
        }
        PlantKind::Process => {
            if file.plant.is_empty() {
                return Err(BadInput(
                    "--plant process needs a [plant] section (kind = \"process\", command = [...]) in the loop file"
                        .to_string(),
                ));
            }
            file.drive.clear();
        }
        PlantKind::Bridge => {
            file.plant.clear();
            if let Some(url) = &args.drive {
                file.drive
                    .insert("url".into(), toml::Value::String(url.clone()));
            }
            if let Some(policy) = &args.on_fault {
                file.drive
                    .insert("on_fault".into(), toml::Value::String(policy.clone()));
            }
            if let Some(esi) = &args.esi {
                // The bridge runs elsewhere than this directory may be: it gets the whole path.
                let path = std::fs::canonicalize(esi)
                    .map_err(|e| BadInput(format!("--esi {}: {e}", esi.display())))?;
                file.drive.insert(
                    "esi".into(),
                    toml::Value::String(path.display().to_string()),
                );
            }
            let Some(url) = file.drive.get("url").and_then(|u| u.as_str()) else {
                return Err(BadInput(
                    "--plant bridge needs --drive udp://HOST:PORT or ethercat://IFACE, or a [drive] url".to_string(),
                ));
            };
            // The bus is on the machine where `hil up` starts the bridge: a missing interface
            // there is bad input, not a failure of the loop. Another host of the layout only
            // needs the same plan.
            let bridge_here = args.host.is_none() || bridge_on(file, args.host.as_deref());
            if let Ok(hil_drive_link::DriveUrl::Ethercat { interface }) =
                hil_drive_link::DriveUrl::parse(url)
                && bridge_here
                && !std::path::Path::new("/sys/class/net")
                    .join(&interface)
                    .exists()
            {
                return Err(BadInput(format!(
                    "--drive {url}: no network interface `{interface}` on this machine"
                )));
            }
        }
    }
    Ok(())
}

/// Whether the layout of `file` runs the plant (the bridge) on `host`.
fn bridge_on(file: &LoopFile, host: Option<&str>) -> bool {
    let Some(host) = host else { return true };
    match hil_plan::hosts::HostLayout::from_tables(&file.hosts, &file.gateway) {
        Ok(Some(layout)) => layout
            .host(host)
            .is_ok_and(|h| layout.runs_on(h, hil_contract::Role::Plant)),
        _ => true,
    }
}

fn cmd_convert(mcap: &Path, rrd: &Path) -> anyhow::Result<ExitCode> {
    // Rerun lives in the viewer bridge alone, so `hil` itself stays quick to build.
    up::require_installed("hil-viewer-bridge", "hil convert")?;
    let bridge = hil_runtime::cli::product_binary("hil-viewer-bridge");
    let status = std::process::Command::new(&bridge)
        .arg("--from-mcap")
        .arg(mcap)
        .arg("--rrd")
        .arg(rrd)
        .status()
        .with_context(|| format!("cannot start {}", bridge.display()))?;
    Ok(match status.code() {
        Some(0) => ExitCode::SUCCESS,
        Some(code) => ExitCode::from(code as u8),
        None => ExitCode::from(1),
    })
}

fn cmd_run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let plan = plan_with(&args.loop_args, |_| Ok(()))?;
    let (dir, _) = prepare_run(&plan, &args.record)?;
    let mcap = args
        .record
        .mcap
        .clone()
        .unwrap_or_else(|| dir.join("run.mcap"));
    let mut summary = summary::Summary::for_plan("hil run", &plan);
    let models = LoopModels::build(plan).map_err(BadInput::from_display)?;
    let outcome = hil_loop::run_in_process(models, Some(&mcap))?;
    summary.record_in_process(&outcome, &mcap);
    finish(&summary, &dir, &args.record)?;
    Ok(ExitCode::SUCCESS)
}

/// `YYYYMMDD-HHMMSS` in UTC, for run directories that sort by time.
pub(crate) fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// A command whose work is another binary of the product, installed beside `hil` by the
/// install's background part (`hil bench`: hil-bench; `hil ident`, `hil experiment`,
/// `hil plot`: hil-lab), so that their builds (plots, fonts, statistics, the EtherCAT
/// MainDevice) stay out of the loop's first build. Its arguments and exit code pass through.
fn run_product(
    binary: &str,
    needed_by: &str,
    subcommand: Option<&str>,
    args: &[OsString],
) -> anyhow::Result<ExitCode> {
    up::require_installed(binary, needed_by)?;
    let status = std::process::Command::new(hil_runtime::cli::product_binary(binary))
        .args(subcommand)
        .args(args)
        .status()
        .with_context(|| format!("starting {binary}"))?;
    Ok(match status.code() {
        Some(0) => ExitCode::SUCCESS,
        Some(code) => ExitCode::from(u8::try_from(code).unwrap_or(1)),
        None => ExitCode::from(1),
    })
}
