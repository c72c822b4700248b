//! `hil ident`: identification (`hil-ident`) from the command line: from a measured record
//! (`--data`), or the load simulator's simulated friction bench (`friction`).

use std::path::PathBuf;

use hil_ident::friction::{BenchProgress, FrictionOptions};
use hil_ident::record::InputHold;
use hil_ident::{IdentError, IdentOptions, Progress};
use hil_runtime::cli::BadInput;
use indicatif::{ProgressBar, ProgressStyle};

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct IdentArgs {
    #[command(subcommand)]
    command: Option<IdentCommand>,
    #[command(flatten)]
    data: DataArgs,
}

#[derive(clap::Subcommand, Debug)]
pub enum IdentCommand {
    /// The load simulator's friction identification (seed 000 §3) on its simulated bench:
    /// static parameters per direction and the pre-slip parameters, by differential evolution.
    Friction(FrictionArgs),
    /// A calibration study: `--n` simulated records per family (every library effect, effects
    /// outside it, combinations of three, clean records) with random parameters and
    /// excitation from `--seed`, each identified; prints what was found, misnamed, missed
    /// (traced to its variable or not) and the false alarms.
    Study(StudyArgs),
}

#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Records per family.
    #[arg(long, default_value_t = 3)]
    n: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the counts as JSON here (per family: `records`, `found`, `misnamed`, `missed`,
    /// `traced`, `false_alarms`).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Only these families (comma-separated names, as the table prints them).
    #[arg(long, value_delimiter = ',')]
    families: Vec<String>,
    /// Where the records are written while they are identified.
    #[arg(long, value_name = "DIR", default_value = "ident-study")]
    dir: PathBuf,
}

#[derive(clap::Args, Debug, Clone)]
pub struct DataArgs {
    /// The record: a CSV (header of column names, `#` comments) or an MCAP from `hil up`
    /// (columns `<stream>.<field>`).
    #[arg(long, value_name = "FILE")]
    pub data: Option<PathBuf>,
    /// A second record to validate on (the fit is not repeated on it).
    #[arg(long, value_name = "FILE")]
    pub validate: Option<PathBuf>,
    /// A benchmark's test record (repeat the flag for several): the model is only judged on
    /// it, before and after (and refined), and no choice is made with it.
    #[arg(long = "test", value_name = "FILE")]
    pub tests: Vec<PathBuf>,
    /// A test record that is one period of a periodic steady state (a multisine's): simulated
    /// over two periods from its measured start, judged on the second.
    #[arg(long = "test-periodic", value_name = "FILE")]
    pub periodic_tests: Vec<PathBuf>,
    #[arg(long, default_value = "t_s")]
    pub time: String,
    /// A record without a time column: its sample rate [Hz] (then `--time` is not read).
    #[arg(long, value_name = "HZ")]
    pub sample_rate_hz: Option<f64>,
    /// Only these rows of `--data`, `A..B` (0-based, B excluded, counted after the header):
    /// a benchmark's training split of its one file.
    #[arg(long, value_name = "A..B")]
    pub rows: Option<String>,
    /// Only these rows of `--validate`, as `--rows`.
    #[arg(long, value_name = "A..B")]
    pub validate_rows: Option<String>,
    /// Samples at the start of each record that the open-loop simulation's rms leaves out
    /// (a benchmark's state-initialisation window: EMPS 20, Silverbox 50).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub init_window: usize,
    /// The drive command; times `--input-gain` it is the force or torque on the axis.
    #[arg(long, default_value = "vir_V")]
    pub input: String,
    #[arg(long, default_value_t = 1.0)]
    pub input_gain: f64,
    /// How the recorded input acts between samples.
    #[arg(long, value_enum, default_value = "zoh")]
    pub input_hold: Hold,
    /// Whole samples between the recorded input and the force it makes (a drive's transport
    /// delay); the hold over one sample is always accounted for. Default: the one of 0–3 that
    /// leaves the declared model the smallest equation error.
    #[arg(long, value_name = "N")]
    pub input_delay_samples: Option<usize>,
    /// The measured position.
    #[arg(long, default_value = "qm_m")]
    pub output: String,
    /// A measured external force on the axis, positive along positive motion (its friction
    /// may grow with it).
    #[arg(long)]
    pub load: Option<String>,
    /// Times `--load` it is a force or torque on the axis (e.g. −lead/2π for a force on a
    /// screw's nut seen from its motor).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub load_gain: f64,
    /// The structure the user believes in.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "inertia,viscous,coulomb,offset"
    )]
    pub declared: Vec<String>,
    /// Cut-off of the zero-phase low-pass filter [Hz].
    #[arg(long, default_value_t = 100.0)]
    pub cutoff_hz: f64,
    /// Keep every n-th sample after filtering.
    #[arg(long, default_value_t = 10)]
    pub decimate: usize,
    /// Exclude samples slower than this share of the record's largest speed.
    #[arg(long, default_value_t = 0.02)]
    pub min_speed_share: f64,
    /// An effect must explain at least this share of the drive force (rms) to be reported:
    /// below it, it is too small to matter to the loop, and on a clean record it is the
    /// encoder's quantisation that such an effect would fit.
    #[arg(long, default_value_t = 0.005, value_name = "SHARE")]
    pub min_force_share: f64,
    /// Also exclude samples this close to a slow one [ms]; default one period of the
    /// cut-off.
    #[arg(long, value_name = "MS")]
    pub standstill_guard_ms: Option<f64>,
    /// The position reference of a closed-loop record: the declared and the improved models
    /// are then also simulated in closed loop with the rig's controller (the EMPS cascade).
    #[arg(long)]
    pub reference: Option<String>,
    /// A column of the validation record added to the controller's output after its
    /// saturation, in its unit, for its closed-loop simulation (the EMPS pulses).
    #[arg(long)]
    pub validate_input_disturbance: Option<String>,
    /// Candidates not to try, e.g. `--without viscous_drift,periodic_disturbance`: what the
    /// residual holds without them shows under `unexplained` (or is learned); `learned` leaves
    /// out the free-form terms.
    #[arg(long, value_delimiter = ',', value_name = "EFFECTS")]
    pub without: Vec<String>,
    /// With `--validate`: keep in the model (and in `--write-plant`) the effects that make the
    /// validation record worse; they are still listed under `not_generalising`.
    #[arg(long)]
    pub keep_all: bool,
    /// After the search, refine the model's coefficients (its shapes held) by simulation error
    /// on `--data` (Levenberg–Marquardt): `open-loop` the position simulated from the input,
    /// `closed-loop` the drive force simulated with the rig's controller from `--reference`
    /// (DIDIM). The report's `refined` gives every measure on both records, and
    /// `--write-plant` writes the refined model.
    #[arg(long, value_enum, default_value = "none")]
    pub refine: Refine,
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Writes Markdown and PNG plots of the evidence into this directory.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Writes the improved model as a loop configuration, for `hil up --plant sim --config`.
    #[arg(long, value_name = "FILE")]
    pub write_plant: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refine {
    /// The coefficients least squares gives on the equation error.
    None,
    /// Refined by the open-loop simulation error from the recorded input.
    OpenLoop,
    /// Refined by the closed-loop simulation's force error from the reference (DIDIM).
    ClosedLoop,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Held from its sample to the next (a drive's zero-order hold; the loop's contract).
    Zoh,
    /// Taken at its sample alone, as the EMPS benchmark's IDIM-LS does.
    None,
}

#[derive(clap::Args, Debug)]
pub struct FrictionArgs {
    /// The rig whose bench is simulated (only the load simulator has this study).
    #[arg(long, default_value = "ells")]
    rig: String,
    /// Write the identified and true parameters as JSON here.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Directory for the Markdown table and the figures.
    #[arg(long, value_name = "DIR", default_value = "ident-friction")]
    out: PathBuf,
    /// Seed of the sensors' noise and of the optimiser.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Generations of differential evolution per fit.
    #[arg(long, default_value_t = 400)]
    generations: u64,
}

pub fn ident(args: &IdentArgs) -> anyhow::Result<()> {
    match &args.command {
        Some(IdentCommand::Friction(f)) => friction(f),
        Some(IdentCommand::Study(s)) => study(s),
        None => data(&args.data),
    }
    .map_err(|e| match e {
        IdentError::Input(message) => BadInput(message).into(),
        other => other.into(),
    })
}

/// Spinners and bars on a terminal; nothing elsewhere.
struct Shown(ProgressBar);

impl Progress for Shown {
    fn round(&self, round: usize) {
        self.0.set_message(format!("round {round}"));
    }

    fn candidate(&self) {
        self.0.inc(1);
    }
}

impl BenchProgress for Shown {
    fn total(&self, steps: u64) {
        self.0.set_length(steps);
    }

    fn stage(&self, name: &'static str) {
        self.0.set_message(name);
    }

    fn done(&self, steps: u64) {
        self.0.inc(steps);
    }
}

fn options(args: &DataArgs) -> Result<IdentOptions, IdentError> {
    let data = args
        .data
        .clone()
        .ok_or_else(|| IdentError::Input("--data FILE is required".to_string()))?;
    let (without, without_learned) = hil_ident::parse_effects(&args.without)?;
    Ok(IdentOptions {
        data,
        validate: args.validate.clone(),
        tests: args.tests.clone(),
        periodic_tests: args.periodic_tests.clone(),
        time: args.time.clone(),
        sample_rate_hz: args.sample_rate_hz,
        rows: args
            .rows
            .as_deref()
            .map(hil_ident::parse_rows)
            .transpose()?,
        validate_rows: args
            .validate_rows
            .as_deref()
            .map(hil_ident::parse_rows)
            .transpose()?,
        init_window: args.init_window,
        input: args.input.clone(),
        input_gain: args.input_gain,
        input_hold: match args.input_hold {
            Hold::Zoh => InputHold::Zoh,
            Hold::None => InputHold::None,
        },
        input_delay_samples: args.input_delay_samples,
        output: args.output.clone(),
        load: args.load.clone(),
        load_gain: args.load_gain,
        declared: hil_ident::parse_declared(&args.declared)?,
        cutoff_hz: args.cutoff_hz,
        decimate: args.decimate,
        min_speed_share: args.min_speed_share,
        min_force_share: args.min_force_share,
        standstill_guard_ms: args.standstill_guard_ms,
        reference: args.reference.clone(),
        validate_input_disturbance: args.validate_input_disturbance.clone(),
        without,
        without_learned,
        keep_all: args.keep_all,
        refine: match args.refine {
            Refine::None => None,
            Refine::OpenLoop => Some(hil_ident::refine::Criterion::OpenLoop),
            Refine::ClosedLoop => Some(hil_ident::refine::Criterion::ClosedLoop),
        },
    })
}

fn data(args: &DataArgs) -> Result<(), IdentError> {
    let options = options(args)?;
    // Hidden when stderr is not a terminal.
    let spinner = ProgressBar::new_spinner();
    spinner.set_style(
        ProgressStyle::with_template("{spinner} {msg} ({pos} candidates, {elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    let shown = Shown(spinner);
    let identified = hil_ident::identify(&options, &shown);
    shown.0.finish_and_clear();
    let (report, evidence) = identified?;
    let json = serde_json::to_string_pretty(&report)?;
    println!("{json}");
    if let Some(path) = &args.json {
        hil_ident::report::write(path, &json)?;
    }
    if let Some(path) = &args.write_plant {
        hil_ident::report::write_plant(path, &options, &report, evidence.axis.as_ref())?;
    }
    if let Some(dir) = &args.report {
        hil_ident::report::write_evidence(dir, &report, &evidence)?;
    }
    Ok(())
}

fn study(args: &StudyArgs) -> Result<(), IdentError> {
    if args.n == 0 {
        return Err(IdentError::Input("--n must be at least 1".into()));
    }
    let families = hil_ident::study::parse_families(&args.families)?;
    let bar = ProgressBar::new((families.len() * args.n) as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg:24} {bar:40} {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let shown = Shown(bar);
    let result = hil_ident::study::study(args.n, args.seed, &families, &args.dir, &shown);
    shown.0.finish_and_clear();
    let result = result?;
    print!("{}", result.table());
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&result)?).map_err(|source| {
            IdentError::Write {
                path: path.display().to_string(),
                source,
            }
        })?;
    }
    Ok(())
}

impl hil_ident::study::StudyProgress for Shown {
    fn record(&self, family: &str, _index: usize) {
        self.0.set_message(family.to_string());
        self.0.inc(1);
    }
}

fn friction(args: &FrictionArgs) -> Result<(), IdentError> {
    if args.rig != "ells" {
        return Err(IdentError::Input(format!(
            "--rig {}: friction identification is the load simulator's study (`ells`)",
            args.rig
        )));
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg:24} {bar:40} {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let shown = Shown(bar);
    let written = hil_ident::friction::friction(
        &FrictionOptions {
            json: args.json.clone(),
            out: args.out.clone(),
            seed: args.seed,
            generations: args.generations,
        },
        &shown,
    );
    shown.0.finish_and_clear();
    let written = written?;
    print!("{}", written.markdown);
    for path in &written.figures {
        println!("{}", path.display());
    }
    Ok(())
}
