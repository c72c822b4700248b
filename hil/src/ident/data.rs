//! `hil ident --data`: from a measured record to the effect the declared model lacks.
//!
//! The equation-error residual of inverse dynamics, as the EMPS benchmark's IDIM-LS computes
//! it — the position low-passed without phase (4th-order Butterworth, forward and backward),
//! central differences, every regressor and the force decimated through one zero-phase
//! anti-alias filter, samples near standstill left out — with the drive's hold and delay
//! accounted for; then least squares of the declared model. Candidate effects are tried one
//! at a time, greedily, each with its shape searched; one is accepted only on evidence (a share
//! of the residual and of the force, held-out error over contiguous blocks, an information
//! criterion, physical coefficients). Effects whose regressors the model already spans on the
//! data are reported as equivalent, not as found. Both models are then simulated with
//! `hil-plant`'s `Axis`, open loop and in closed loop.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hil_control::Mat;
use hil_rig::effects::{self, Effect, Point};
use hil_scenarios::table::Table;
use hil_services::settings::BadInput;
use hil_sim::axis::{Axis, AxisState};
use metaheuristics_nature as mh;
use serde::Serialize;

#[derive(clap::Args, Debug, Clone)]
pub struct DataArgs {
    /// The record: a CSV (header of column names, `#` comments) or an MCAP from `hil up`
    /// (columns `<stream>.<field>`).
    #[arg(long, value_name = "FILE")]
    pub data: Option<PathBuf>,
    /// A second record to validate on (the fit is not repeated on it).
    #[arg(long, value_name = "FILE")]
    pub validate: Option<PathBuf>,
    #[arg(long, default_value = "t_s")]
    pub time: String,
    /// The drive command; times `--input-gain` it is the force or torque on the axis.
    #[arg(long, default_value = "vir_V")]
    pub input: String,
    #[arg(long, default_value_t = 1.0)]
    pub input_gain: f64,
    /// How the recorded input acts between samples.
    #[arg(long, value_enum, default_value = "zoh")]
    pub input_hold: InputHold,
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
pub enum InputHold {
    /// Held from its sample to the next (a drive's zero-order hold; the loop's contract).
    Zoh,
    /// Taken at its sample alone, as the EMPS benchmark's IDIM-LS does.
    None,
}

/// A record reduced to what identification needs, at its own sample rate.
#[derive(Debug, Clone)]
pub struct Record {
    pub name: String,
    pub dt_s: f64,
    pub position: Vec<f64>,
    pub force: Vec<f64>,
    pub load: Option<Vec<f64>>,
    pub reference: Option<Vec<f64>>,
    pub input_disturbance: Option<Vec<f64>>,
    pub input_gain: f64,
}

fn read_columns(path: &Path, names: &[&str]) -> anyhow::Result<(Vec<Vec<f64>>, String)> {
    let shown = path.display().to_string();
    if path.extension().is_some_and(|e| e == "mcap") {
        let rec = hil_logger::Recording::read(path).map_err(BadInput::from_display)?;
        // Each column with the ticks of its stream's messages.
        let mut picked: Vec<(&str, &[u64], &[f64])> = Vec::new();
        for name in names {
            let found = if *name == "time_s" || *name == "t_s" {
                rec.channels
                    .first()
                    .map(|c| (c.stream(), c.ticks.as_slice(), c.columns[0].as_slice()))
            } else {
                let (stream, field) = name.split_once('.').ok_or_else(|| {
                    BadInput(format!(
                        "{shown}: column `{name}`: expected <stream>.<field>"
                    ))
                })?;
                rec.channel(stream)
                    .and_then(|c| c.column(field).map(|v| (c.stream(), c.ticks.as_slice(), v)))
            };
            picked.push(found.ok_or_else(|| {
                let available: Vec<String> = rec
                    .channels
                    .iter()
                    .flat_map(|c| c.fields.iter().map(move |f| format!("{}.{f}", c.stream())))
                    .collect();
                BadInput(format!(
                    "{shown}: no column `{name}` (available: {})",
                    available.join(", ")
                ))
            })?);
        }
        // The streams are joined on the tick: every one must hold ticks 0, 1, 2, … without a
        // gap; a stream that ends early (a writer that died) shortens the record to it.
        for (stream, ticks, _) in &picked {
            if let Some(i) = ticks.iter().enumerate().position(|(i, t)| *t != i as u64) {
                return Err(BadInput(format!(
                    "{shown}: stream `{stream}` has tick {} where tick {i} belongs: a gap or a \
                     repeat, the streams cannot be joined",
                    ticks[i]
                ))
                .into());
            }
        }
        let common = picked.iter().map(|p| p.1.len()).min().unwrap_or(0);
        let out = picked
            .iter()
            .map(|(_, _, values)| values[..common].to_vec())
            .collect();
        Ok((out, shown))
    } else {
        let table = Table::read(path).map_err(BadInput::from_display)?;
        let mut out = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let column = if i == 0 {
                table.time_column(name)
            } else {
                table.column(name)
            }
            .map_err(BadInput::from_display)?;
            out.push(column.to_vec());
        }
        Ok((out, shown))
    }
}

impl Record {
    /// The external force at sample `k` (zero without `--load`).
    pub fn load_at(&self, k: usize) -> f64 {
        self.load.as_ref().map_or(0.0, |l| l[k])
    }
}

/// Reads a record; `disturbance`: the column added to the controller's output, if any.
pub fn read_record(
    path: &Path,
    args: &DataArgs,
    disturbance: Option<&String>,
) -> anyhow::Result<Record> {
    let mut names = vec![
        args.time.as_str(),
        args.input.as_str(),
        args.output.as_str(),
    ];
    let mut optional = Vec::new();
    for column in [args.load.as_ref(), args.reference.as_ref(), disturbance] {
        optional.push(column.map(|c| {
            names.push(c);
            names.len() - 1
        }));
    }
    let (columns, shown) = read_columns(path, &names)?;
    let t = &columns[0];
    if t.len() < 200 {
        return Err(BadInput(format!("{shown}: {} samples: need at least 200", t.len())).into());
    }
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(BadInput(format!("{shown}: `{}` does not increase", args.time)).into());
    }
    // Identification differentiates at a fixed sample time: a record with gaps or a changing
    // rate must be resampled first.
    if let Some(k) = t
        .windows(2)
        .position(|w| ((w[1] - w[0]) - dt).abs() > 0.01 * dt)
    {
        return Err(BadInput(format!(
            "{shown}: `{}` row {}: step {:.6e} s where the record's sample time is {dt:.6e} s",
            args.time,
            k + 2,
            t[k + 1] - t[k]
        ))
        .into());
    }
    for (name, c) in names.iter().zip(&columns) {
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(BadInput(format!("{shown}: `{name}` row {}: not a number", i + 1)).into());
        }
    }
    Ok(Record {
        name: shown,
        dt_s: dt,
        position: columns[2].clone(),
        force: columns[1].iter().map(|v| v * args.input_gain).collect(),
        load: optional[0].map(|i| columns[i].iter().map(|v| v * args.load_gain).collect()),
        reference: optional[1].map(|i| columns[i].clone()),
        input_disturbance: optional[2].map(|i| columns[i].clone()),
        input_gain: args.input_gain,
    })
}

/// A 4th-order Butterworth low-pass as two biquads (bilinear transform with pre-warping),
/// run forward and backward (zero phase), with the signal reflected at both ends so that the
/// edges do not ring.
pub fn filtfilt(x: &[f64], cutoff_hz: f64, dt_s: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * cutoff_hz * dt_s).tan();
    // 1/Q of the two pole pairs of a 4th-order Butterworth: 2·cos(π/8), 2·cos(3π/8).
    let sections: Vec<[f64; 5]> = [1.847_759_065_022_573_5, 0.765_366_864_730_179_8]
        .iter()
        .map(|&q_inv| {
            // H(s) = 1/(s² + s/Q + 1) with s = (1 − z⁻¹)/(k(1 + z⁻¹)).
            let norm = 1.0 / (1.0 + q_inv * k + k * k);
            let b0 = k * k * norm;
            [
                b0,
                2.0 * b0,
                b0,
                2.0 * (k * k - 1.0) * norm,
                (1.0 - q_inv * k + k * k) * norm,
            ]
        })
        .collect();
    let pad = (3.0 / (cutoff_hz * dt_s)).ceil() as usize;
    let pad = pad.min(x.len() - 1);
    let n = x.len();
    let mut y: Vec<f64> = (0..pad)
        .rev()
        .map(|i| 2.0 * x[0] - x[i + 1])
        .chain(x.iter().copied())
        .chain((0..pad).map(|i| 2.0 * x[n - 1] - x[n - 2 - i]))
        .collect();
    let run = |y: &mut Vec<f64>| {
        for s in &sections {
            let (mut x1, mut x2, mut y1, mut y2) = (y[0], y[0], y[0], y[0]);
            for v in y.iter_mut() {
                let x0 = *v;
                let out = s[0] * x0 + s[1] * x1 + s[2] * x2 - s[3] * y1 - s[4] * y2;
                x2 = x1;
                x1 = x0;
                y2 = y1;
                y1 = out;
                *v = out;
            }
        }
    };
    run(&mut y);
    y.reverse();
    run(&mut y);
    y.reverse();
    y[pad..pad + n].to_vec()
}

/// The samples of inverse dynamics. Regressors are built at the record's rate from the
/// filtered position and its central differences, then decimated as the force is (parallel
/// filtering, as the benchmark's IDIM-LS does with MATLAB's `decimate`): a zero-phase low-pass
/// below the new Nyquist frequency, then every r-th sample; samples near zero speed are left
/// out.
#[derive(Debug, Clone)]
pub struct Samples {
    full_q: Vec<f64>,
    full_qd: Vec<f64>,
    full_qdd: Vec<f64>,
    full_load: Option<Vec<f64>>,
    /// The kept samples' indices at the record's rate.
    index: Vec<usize>,
    anti_alias_hz: Option<f64>,
    dt_s: f64,
    /// The band the kept samples carry: the anti-alias cut-off, or the position filter's.
    band_hz: f64,
    /// Whole samples between the input and its force, besides the hold.
    delay: usize,
    /// The position filter's cut-off [Hz].
    cutoff_hz: f64,
    /// The slowest speed kept [m/s].
    min_speed: f64,
    /// At the kept samples: the force (anti-aliased like every regressor), and the filtered
    /// position and speed picked there (for the effects' search ranges and the report).
    pub force: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub has_load: bool,
}

impl Samples {
    /// A regressor: `f(k)` at every sample of the record, decimated like the force.
    fn column(&self, f: impl Fn(usize) -> f64) -> Vec<f64> {
        let full: Vec<f64> = (0..self.full_q.len()).map(f).collect();
        let filtered = match self.anti_alias_hz {
            Some(hz) => filtfilt(&full, hz, self.dt_s),
            None => full,
        };
        self.index.iter().map(|&k| filtered[k]).collect()
    }
}

pub fn samples(r: &Record, args: &DataArgs, delay: usize) -> Samples {
    let dt = r.dt_s;
    let q = filtfilt(&r.position, args.cutoff_hz, dt);
    let n = q.len();
    let mut qd = vec![0.0; n];
    let mut qdd = vec![0.0; n];
    for k in 1..n - 1 {
        qd[k] = (q[k + 1] - q[k - 1]) / (2.0 * dt);
        qdd[k] = (q[k + 1] - 2.0 * q[k] + q[k - 1]) / (dt * dt);
    }
    let r_dec = args.decimate.max(1);
    let anti_alias_hz = (r_dec > 1).then(|| 0.8 * 0.5 / (r_dec as f64 * dt));
    let load = r.load.as_ref().map(|l| filtfilt(l, args.cutoff_hz, dt));
    // The filters' edges are trimmed (about one period of the cut-off).
    let trim = ((1.0 / (args.cutoff_hz * dt)).ceil() as usize).max(2);
    let picked: Vec<usize> = (trim..n.saturating_sub(trim)).step_by(r_dec).collect();
    let top = picked.iter().fold(0.0_f64, |m, &k| m.max(qd[k].abs()));
    let slow: Vec<bool> = qd
        .iter()
        .map(|v| v.abs() <= args.min_speed_share * top)
        .collect();
    // Around a standstill the filters spread the stick phase, where friction is not
    // `Fc·sign(q̇)`, over their impulse response: those samples carry the processing's smear,
    // not the axis. One period of the position filter's cut-off is enough on the product's
    // own simulated axis (a clean record then shows no effect; without the guard, a Stribeck
    // curve at the speed threshold fits the smear).
    let guard_s = args
        .standstill_guard_ms
        .map_or(1.0 / args.cutoff_hz, |ms| ms * 1e-3);
    let guard = (guard_s / dt).round() as usize;
    // Distance in samples to the nearest slow sample, both ways.
    let mut reach = vec![usize::MAX; n];
    let mut last = None;
    for k in 0..n {
        if slow[k] {
            last = Some(k);
        }
        if let Some(l) = last {
            reach[k] = k - l;
        }
    }
    last = None;
    for k in (0..n).rev() {
        if slow[k] {
            last = Some(k);
        }
        if let Some(l) = last {
            reach[k] = reach[k].min(l - k);
        }
    }
    let index: Vec<usize> = picked
        .into_iter()
        .filter(|&k| !slow[k] && reach[k] > guard)
        .collect();
    let mut s = Samples {
        q: index.iter().map(|&k| q[k]).collect(),
        qd: index.iter().map(|&k| qd[k]).collect(),
        full_q: q,
        full_qd: qd,
        full_qdd: qdd,
        has_load: load.is_some(),
        full_load: load,
        index,
        anti_alias_hz,
        dt_s: dt,
        band_hz: anti_alias_hz.map_or(args.cutoff_hz, |a| a.min(args.cutoff_hz)),
        cutoff_hz: args.cutoff_hz,
        delay,
        min_speed: args.min_speed_share * top,
        force: Vec::new(),
    };
    // The external load acts on the axis beside the drive.
    // The drive holds its force over a sample (the loop's contract: command k acts over
    // [t_k, t_k+1)), after the rig's own delay of `--input-delay-samples`. Central differences
    // at k see the mean acceleration over [t_k−1, t_k+1], so the force they balance is the mean
    // of the two held values; taking the force at k alone leaves a residual of half a sample
    // times its rate of change, which a clean record shows as a phantom effect.
    let held = |k: usize| -> f64 {
        let i = k.saturating_sub(delay);
        r.force[i] + r.load_at(k)
    };
    s.force = match args.input_hold {
        InputHold::Zoh => s.column(|k| 0.5 * (held(k.saturating_sub(1)) + held(k))),
        InputHold::None => s.column(held),
    };
    s
}

const DECLARABLE: [&str; 4] = ["inertia", "viscous", "coulomb", "offset"];

/// The effects this tool looks for, in the order they are named when equally good.
pub const CANDIDATES: [&str; 10] = [
    "asymmetric_viscous",
    "asymmetric_coulomb",
    "stribeck",
    "position_ripple",
    "position_spring",
    "quadratic_drag",
    "load_coulomb",
    "compliance",
    "backlash",
    "lugre",
];

/// A term's columns on the samples: its regressors at the record's rate, decimated.
fn term_columns(s: &Samples, term: &str, shape: &[f64]) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    if term == "load_coulomb" && !s.has_load {
        return None;
    }
    if effects::DYNAMIC.contains(&term) {
        let (names, full) =
            effects::dynamic_regressors(term, shape, &s.full_q, &s.full_qd, &s.full_qdd, s.dt_s)?;
        let columns = full.iter().map(|c| s.column(|k| c[k])).collect();
        return Some((names.iter().map(|n| n.to_string()).collect(), columns));
    }
    let p = shape.first().copied().unwrap_or(1.0);
    let at = |k: usize| Point {
        q: s.full_q[k],
        qd: s.full_qd[k],
        qdd: s.full_qdd[k],
        load: s.full_load.as_ref().map_or(0.0, |l| l[k]),
    };
    let (names, _) = effects::regressors(term, p, at(0))?;
    let columns = (0..names.len())
        .map(|i| {
            if term == "offset" {
                vec![1.0; s.index.len()]
            } else {
                s.column(|k| effects::regressors(term, p, at(k)).map_or(0.0, |r| r.1[i]))
            }
        })
        .collect();
    Some((names.iter().map(|n| n.to_string()).collect(), columns))
}

/// Regressor columns of a declared term.
fn declared_columns(s: &Samples, name: &str) -> anyhow::Result<(Vec<String>, Vec<Vec<f64>>)> {
    if !DECLARABLE.contains(&name) {
        return Err(BadInput(format!(
            "--declared {name}: known terms are inertia, viscous, coulomb, offset"
        ))
        .into());
    }
    Ok(term_columns(s, name, &[]).unwrap_or_default())
}

/// A shape parameter of an effect and the range it is searched over.
struct Dim {
    name: &'static str,
    lo: f64,
    hi: f64,
    /// Points of the coarse grid, spaced evenly in the logarithm.
    points: usize,
}

/// The shape parameters of an effect (none for the ones linear in their coefficients);
/// `None` when the record cannot show the effect at all.
fn shape_space(effect: &str, s: &Samples) -> Option<Vec<Dim>> {
    let top_speed = s.qd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let span = range(&s.q);
    let dim = |name, lo: f64, hi: f64, points| Dim {
        name,
        lo,
        hi,
        points,
    };
    let dims = match effect {
        // Below the excluded speeds only a curve's tail would be seen, and that tail fits the
        // smear of the filters around every reversal instead of a friction curve. Beyond a
        // fifth of the top speed the curve would only bend the viscous line, which quadratic
        // drag and asymmetric viscosity describe.
        "stribeck" => vec![dim("stribeck_speed", s.min_speed, 0.2 * top_speed, 60)],
        // A ripple is seen only where it passes the filters, at speeds below period × band:
        // the shortest period searched is seen on at least a tenth of the samples. Shorter
        // ones survive only near standstill and fit the filters' smear there (a clean record
        // from the product's own simulated axis showed one at 0.23 mm without this bound).
        "position_ripple" => {
            let mut speeds: Vec<f64> = s.qd.iter().map(|v| v.abs()).collect();
            speeds.sort_by(f64::total_cmp);
            let slow = speeds.get(speeds.len() / 10).copied().unwrap_or(0.0);
            let shortest = (slow / s.band_hz).max(span * 2e-4);
            let longest = span / 10.0;
            if shortest >= longest {
                return None;
            }
            vec![dim("period", shortest, longest, 400)]
        }
        // A resonance the filtered position can show: from a tenth of the kept band up to the
        // position filter's cut-off (above the band it still bends the response to the
        // accelerations the band holds).
        "compliance" => vec![
            dim("frequency_hz", 0.1 * s.band_hz, s.cutoff_hz, 24),
            dim("damping_ratio", 0.01, 0.7, 4),
        ],
        "backlash" => vec![
            dim("gap", span * 1e-5, span * 1e-2, 20),
            dim("contact_frequency_hz", 0.1 * s.band_hz, s.cutoff_hz, 5),
        ],
        "lugre" => vec![dim("presliding", span * 1e-6, span * 1e-2, 40)],
        _ => Vec::new(),
    };
    // A range the record cannot fill (no motion, a cut-off below the band's tenth) holds no
    // shape to search.
    dims.iter()
        .all(|d| d.lo.is_finite() && d.hi.is_finite() && 0.0 < d.lo && d.lo < d.hi)
        .then_some(dims)
}

struct Fit {
    theta: Vec<f64>,
    rss: f64,
}

fn lstsq(columns: &[Vec<f64>], y: &[f64], rows: &[usize]) -> Option<Fit> {
    let n = rows.len();
    let p = columns.len();
    if n <= p {
        return None;
    }
    let a = Mat::from_fn(n, p, |i, j| columns[j][rows[i]]);
    let b = Mat::from_fn(n, 1, |i, _| y[rows[i]]);
    let svd = a.clone().svd(true, true);
    let theta = svd.solve(&b, 1e-12).ok()?;
    let r = &b - &a * &theta;
    Some(Fit {
        theta: theta.column(0).iter().copied().collect(),
        rss: r.norm_squared(),
    })
}

/// Least squares of a fixed model plus a few extra columns, fast: the model's column space is
/// factored once, and each trial of extra columns is solved in what the model leaves.
struct Projector {
    /// An orthonormal basis of the model's columns (n × rank).
    basis: Mat,
    /// The part of the force the model does not explain.
    residual: Mat,
}

impl Projector {
    fn new(columns: &[Vec<f64>], y: &[f64]) -> Projector {
        let n = y.len();
        let y = Mat::from_column_slice(n, 1, y);
        if columns.is_empty() {
            return Projector {
                basis: Mat::zeros(n, 0),
                residual: y,
            };
        }
        let a = Mat::from_fn(n, columns.len(), |i, j| columns[j][i]);
        let svd = a.svd(true, false);
        let top = svd.singular_values.max();
        let u = svd.u.unwrap_or_else(|| Mat::zeros(n, 0));
        let kept: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&i| svd.singular_values[i] > 1e-12 * top)
            .collect();
        let basis = Mat::from_fn(n, kept.len(), |i, j| u[(i, kept[j])]);
        let residual = &y - &basis * (basis.transpose() * &y);
        Projector { basis, residual }
    }

    /// The residual sum of squares of the model with `extra` columns.
    fn rss(&self, extra: &[Vec<f64>]) -> f64 {
        let n = self.residual.len();
        let e = Mat::from_fn(n, extra.len(), |i, j| extra[j][i]);
        let e = &e - &self.basis * (self.basis.transpose() * &e);
        let svd = e.clone().svd(true, true);
        let Ok(beta) = svd.solve(&self.residual, 1e-12) else {
            return f64::INFINITY;
        };
        (&self.residual - &e * beta).norm_squared()
    }
}

/// 5-fold cross-validation over contiguous blocks: the rms of the held-out residuals.
fn cv_rms(columns: &[Vec<f64>], y: &[f64]) -> f64 {
    let n = y.len();
    let folds = 5;
    let mut sum = 0.0;
    for f in 0..folds {
        let (lo, hi) = (f * n / folds, (f + 1) * n / folds);
        let train: Vec<usize> = (0..n).filter(|i| *i < lo || *i >= hi).collect();
        let Some(fit) = lstsq(columns, y, &train) else {
            return f64::INFINITY;
        };
        for i in lo..hi {
            let pred: f64 = columns.iter().zip(&fit.theta).map(|(c, t)| c[i] * t).sum();
            sum += (y[i] - pred).powi(2);
        }
    }
    (sum / n as f64).sqrt()
}

/// The Bayesian information criterion of a least-squares fit with `parameters` unknowns
/// (shape parameters count) on `n` samples of Gaussian residual.
fn bic(rss: f64, n: usize, parameters: usize) -> f64 {
    let n = n as f64;
    n * (rss / n).max(1e-300).ln() + parameters as f64 * n.ln()
}

/// Whether `extra` lies in the span of `base` on the data: its projection leaves less than
/// 1 % of it (rms). Not exactly zero: the decimation filter smears the instants of standstill,
/// where an asymmetric Coulomb pair and `sign + offset` differ.
fn spanned(base: &[Vec<f64>], extra: &[Vec<f64>]) -> bool {
    let all: Vec<usize> = (0..extra[0].len()).collect();
    extra.iter().all(|e| {
        let norm: f64 = e.iter().map(|v| v * v).sum();
        lstsq(base, e, &all).is_some_and(|f| f.rss <= 1e-4 * norm.max(1e-300))
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct Found {
    pub effect: String,
    pub params: std::collections::BTreeMap<String, f64>,
    pub share_of_residual: f64,
    /// Effects that explain the same residual about as well on this record.
    pub alternatives: Vec<String>,
    pub evidence: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Equivalent {
    pub effect: String,
    pub equivalent_to: String,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct Errors {
    /// 100·‖τ − τ̂‖/‖τ‖ over the used samples (equation error).
    pub force_relerr_pct: f64,
    pub force_rms_n: f64,
    pub samples: usize,
    /// Open-loop simulation from the recorded input, started at the first position: rms of
    /// the position error over samples 20.. (the `nonlinear_benchmarks` protocol) [m].
    pub sim_position_rms_m: f64,
    /// Closed-loop simulation with the rig's controller from the recorded reference (with
    /// `--reference`): 100·‖y − y_sim‖/‖y‖ of position and of force.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_position_relerr_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_force_relerr_pct: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Validation {
    pub before: Errors,
    pub after: Errors,
}

#[derive(Debug, Clone, Serialize)]
pub struct IdentReport {
    pub data: String,
    pub declared: Vec<String>,
    pub declared_params: std::collections::BTreeMap<String, f64>,
    /// Whole samples between the input and its force, besides the hold.
    pub input_delay_samples: usize,
    pub found: Vec<Found>,
    pub equivalent: Vec<Equivalent>,
    /// The candidates of the last round, turned down, with the numbers that decided it.
    pub rejected: Vec<Found>,
    pub before: Errors,
    pub after: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<Validation>,
}

/// A model: its terms with their shape parameters.
#[derive(Debug, Clone)]
struct Model {
    terms: Vec<(String, Vec<f64>)>,
}

impl Model {
    fn columns(&self, s: &Samples) -> anyhow::Result<(Vec<String>, Vec<Vec<f64>>)> {
        let mut names = Vec::new();
        let mut cols = Vec::new();
        for (term, shape) in &self.terms {
            let (n, c) = if DECLARABLE.contains(&term.as_str()) {
                declared_columns(s, term)?
            } else {
                term_columns(s, term, shape).ok_or_else(|| {
                    BadInput(format!(
                        "effect `{term}` needs a column this record does not have"
                    ))
                })?
            };
            names.extend(n);
            cols.extend(c);
        }
        Ok((names, cols))
    }

    /// The identified axis, or `None` without a positive mass (nothing to simulate).
    fn axis(&self, theta: &[f64], s: &Samples) -> Option<Axis> {
        let mut axis = Axis {
            mass_kg: 0.0,
            viscous_n_s_m: 0.0,
            coulomb_n: 0.0,
            offset_n: 0.0,
            effects: Vec::new(),
        };
        let mut at = 0;
        for (term, shape) in &self.terms {
            if term == "load_coulomb" && !s.has_load {
                continue;
            }
            let n = effects::coefficient_count(term)?;
            let c = theta.get(at..at + n)?;
            at += n;
            match term.as_str() {
                "inertia" => axis.mass_kg = c[0],
                "viscous" => axis.viscous_n_s_m = c[0],
                "coulomb" => axis.coulomb_n = c[0],
                "offset" => axis.offset_n = c[0],
                _ => axis.effects.push(Effect::from_term(term, shape, c)?),
            }
        }
        (axis.mass_kg > 0.0).then_some(axis)
    }
}

fn predicted(cols: &[Vec<f64>], theta: &[f64], i: usize) -> f64 {
    cols.iter().zip(theta).map(|(c, t)| c[i] * t).sum()
}

fn errors(cols: &[Vec<f64>], theta: &[f64], y: &[f64]) -> Errors {
    let mut rss = 0.0;
    let mut norm = 0.0;
    for (i, yi) in y.iter().enumerate() {
        rss += (yi - predicted(cols, theta, i)).powi(2);
        norm += yi * yi;
    }
    Errors {
        force_relerr_pct: 100.0 * (rss / norm.max(1e-300)).sqrt(),
        force_rms_n: (rss / y.len().max(1) as f64).sqrt(),
        samples: y.len(),
        ..Errors::default()
    }
}

/// Least squares of `model` on samples `s`: parameters by name and the errors.
fn fit(model: &Model, s: &Samples) -> anyhow::Result<(Vec<String>, Vec<f64>, Errors)> {
    let (names, cols) = model.columns(s)?;
    let all: Vec<usize> = (0..s.force.len()).collect();
    let f = lstsq(&cols, &s.force, &all)
        .ok_or_else(|| BadInput("too few samples for the model".to_string()))?;
    let e = errors(&cols, &f.theta, &s.force);
    Ok((names, f.theta, e))
}

/// Differential evolution over a box of shape parameters.
struct ShapeCost<'a> {
    bounds: Vec<[f64; 2]>,
    cost: &'a (dyn Fn(&[f64]) -> f64 + Sync + Send),
}

impl mh::Bounded for ShapeCost<'_> {
    fn bound(&self) -> &[[f64; 2]] {
        &self.bounds
    }
}

impl mh::ObjFunc for ShapeCost<'_> {
    type Ys = f64;
    fn fitness(&self, xs: &[f64]) -> f64 {
        (self.cost)(xs)
    }
}

/// The best shape of a candidate, by the residual of its least squares. Coarse starts over
/// the whole range find the basins — the best point of a grid, or, for a ripple, the highest
/// lines of the residual's spectrum in position (a ripple's basin is one line wide, 1/range of
/// positions in spatial frequency: a log grid over two decades of periods steps over it) —
/// then differential evolution refines around each start, in the logarithm of every
/// parameter.
fn search(model: &Model, s: &Samples, effect: &str) -> anyhow::Result<Option<Vec<f64>>> {
    let Some(dims) = shape_space(effect, s) else {
        return Ok(None);
    };
    if dims.is_empty() {
        return Ok(Some(Vec::new()));
    }
    let (_, base) = model.columns(s)?;
    let projector = Projector::new(&base, &s.force);
    let rss = |shape: &[f64]| -> f64 {
        term_columns(s, effect, shape).map_or(f64::INFINITY, |(_, extra)| projector.rss(&extra))
    };
    // Each start: a shape and the box (in logarithms) to refine it in.
    let starts: Vec<Vec<[f64; 2]>> = if effect == "position_ripple" {
        ripple_starts(&dims[0], s, &projector)
    } else {
        let at = |d: &Dim, i: usize| -> f64 {
            (d.lo.ln() + (d.hi / d.lo).ln() * i as f64 / (d.points - 1).max(1) as f64).exp()
        };
        let mut best: Option<(f64, Vec<usize>)> = None;
        let total: usize = dims.iter().map(|d| d.points).product();
        for flat in 0..total {
            let mut rest = flat;
            let index: Vec<usize> = dims
                .iter()
                .map(|d| {
                    let i = rest % d.points;
                    rest /= d.points;
                    i
                })
                .collect();
            let shape: Vec<f64> = dims.iter().zip(&index).map(|(d, &i)| at(d, i)).collect();
            let r = rss(&shape);
            if best.as_ref().is_none_or(|b| r < b.0) {
                best = Some((r, index));
            }
        }
        best.into_iter()
            .map(|(_, index)| {
                dims.iter()
                    .zip(&index)
                    .map(|(d, &i)| {
                        [
                            at(d, i.saturating_sub(1)).ln(),
                            at(d, (i + 1).min(d.points - 1)).ln(),
                        ]
                    })
                    .collect()
            })
            .collect()
    };
    let in_log = |xs: &[f64]| -> f64 {
        let shape: Vec<f64> = xs.iter().map(|x| x.exp()).collect();
        rss(&shape)
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    for bounds in starts {
        let centre: Vec<f64> = bounds.iter().map(|b| (0.5 * (b[0] + b[1])).exp()).collect();
        let solver = mh::Solver::build(
            mh::De::default(),
            ShapeCost {
                bounds,
                cost: &in_log,
            },
        )
        .seed(1)
        .pop_num(8)
        .task(|ctx| ctx.r#gen >= 12)
        .solve();
        let refined: Vec<f64> = solver.as_best_xs().iter().map(|x| x.exp()).collect();
        for shape in [centre, refined] {
            let r = rss(&shape);
            if best.as_ref().is_none_or(|b| r < b.0) {
                best = Some((r, shape));
            }
        }
    }
    Ok(best.map(|(_, shape)| shape))
}

/// The ripple periods worth refining: the five highest lines of the spectrum in position of
/// what the model leaves, each with a box of one line width around it.
fn ripple_starts(dim: &Dim, s: &Samples, projector: &Projector) -> Vec<Vec<[f64; 2]>> {
    // A function of position alone is resolved by the range of positions, not by how often it
    // is crossed: a line is 1/range wide in spatial frequency.
    let span = range(&s.q);
    if span <= 0.0 {
        return Vec::new();
    }
    let width = 1.0 / span;
    let (lo, hi) = (1.0 / dim.hi, 1.0 / dim.lo);
    let n = (((hi - lo) / (0.25 * width)).ceil() as usize).clamp(2, 200_000);
    let step = (hi - lo) / (n - 1) as f64;
    let frequencies: Vec<f64> = (0..n).map(|i| lo + step * i as f64).collect();
    let residual: Vec<f64> = projector.residual.iter().copied().collect();
    let amplitude = amplitude_spectrum(&s.q, &residual, lo, step, n);
    // Local maxima, highest first, at least two line widths apart.
    let mut peaks: Vec<usize> = (1..n - 1)
        .filter(|&i| amplitude[i] >= amplitude[i - 1] && amplitude[i] >= amplitude[i + 1])
        .collect();
    peaks.sort_by(|a, b| amplitude[*b].total_cmp(&amplitude[*a]));
    let mut chosen: Vec<f64> = Vec::new();
    for i in peaks {
        let f = frequencies[i];
        if chosen.iter().all(|c| (c - f).abs() > 2.0 * width) {
            chosen.push(f);
        }
        if chosen.len() == 5 {
            break;
        }
    }
    chosen
        .into_iter()
        .map(|f| {
            let (f_lo, f_hi) = ((f - width).max(lo), (f + width).min(hi));
            vec![[(1.0 / f_hi).ln(), (1.0 / f_lo).ln()]]
        })
        .collect()
}

/// The span of the values, max − min.
pub fn range(values: &[f64]) -> f64 {
    values.iter().fold(f64::MIN, |m, v| m.max(*v)) - values.iter().fold(f64::MAX, |m, v| m.min(*v))
}

/// Amplitude of the best sinusoid `a·sin(2πfx) + b·cos(2πfx)` through `y` at the evenly
/// spaced frequencies `f = lo + i·step`, `i < n` (least squares on the samples where they are:
/// the kept samples are not evenly spaced in time nor in position). Each sample's phasor turns
/// by a fixed angle from one frequency to the next, so no sine is evaluated in the loop.
pub fn amplitude_spectrum(x: &[f64], y: &[f64], lo: f64, step: f64, n: usize) -> Vec<f64> {
    let mut sums = vec![[0.0_f64; 5]; n];
    for (xi, yi) in x.iter().zip(y) {
        let (mut s, mut c) = (std::f64::consts::TAU * lo * xi).sin_cos();
        let (rs, rc) = (std::f64::consts::TAU * step * xi).sin_cos();
        for (k, sum) in sums.iter_mut().enumerate() {
            if k % 256 == 255 {
                // Exact again now and then, so rounding does not pile up.
                (s, c) = (std::f64::consts::TAU * (lo + k as f64 * step) * xi).sin_cos();
            }
            sum[0] += s * s;
            sum[1] += c * c;
            sum[2] += s * c;
            sum[3] += s * yi;
            sum[4] += c * yi;
            (s, c) = (s * rc + c * rs, c * rc - s * rs);
        }
    }
    sums.iter()
        .map(|&[ss, cc, sc, sy, cy]| {
            // Where the samples cannot tell sine from cosine (they sit near the same phase),
            // there is no amplitude to show.
            let det = ss * cc - sc * sc;
            if det <= 1e-6 * ss * cc {
                return 0.0;
            }
            let a = (cc * sy - sc * cy) / det;
            let b = (ss * cy - sc * sy) / det;
            let amplitude = a.hypot(b);
            if amplitude.is_finite() {
                amplitude
            } else {
                0.0
            }
        })
        .collect()
}

/// Open-loop simulation from the recorded force, `delay` samples late (the first value held
/// before it): the positions.
fn open_loop(axis: &Axis, r: &Record, delay: usize) -> Vec<f64> {
    let mut x = AxisState::at_rest(r.position[0]);
    (0..r.position.len())
        .map(|k| {
            let q = x.position_m;
            axis.step(
                &mut x,
                r.force[k.saturating_sub(delay)],
                r.load_at(k),
                r.dt_s,
            );
            q
        })
        .collect()
}

/// The rms position error over samples 20.. (the `nonlinear_benchmarks` protocol).
fn open_loop_rms(r: &Record, simulated: &[f64]) -> f64 {
    let n = r.position.len().saturating_sub(20).max(1);
    let sum: f64 = (20..r.position.len())
        .map(|k| (r.position[k] - simulated[k]).powi(2))
        .sum();
    (sum / n as f64).sqrt()
}

/// Closed loop with the EMPS benchmark's cascade (gains, delay and saturation of `hil-ctrl`),
/// from the recorded reference: the simulated positions and drive forces.
fn closed_loop(axis: &Axis, r: &Record, reference: &[f64], delay: usize) -> (Vec<f64>, Vec<f64>) {
    let gains = hil_controllers::cascade::CascadeGains::default();
    let mut state = hil_controllers::cascade::CascadeState::default();
    let mut x = AxisState::at_rest(r.position[0]);
    let mut positions = Vec::with_capacity(r.position.len());
    let mut forces = Vec::with_capacity(r.position.len());
    for k in 0..r.position.len() {
        let q = x.position_m;
        let (next, out) = hil_controllers::cascade::update(&gains, &state, q, reference[k], r.dt_s);
        state = next;
        let u = out.vir_v + r.input_disturbance.as_ref().map_or(0.0, |d| d[k]);
        let drive = r.input_gain * u;
        positions.push(q);
        forces.push(drive);
        // The drive acts `delay` samples after the controller's output.
        let acting = forces[k.saturating_sub(delay)];
        axis.step(&mut x, acting, r.load_at(k), r.dt_s);
    }
    (positions, forces)
}

fn relerr_pct(measured: &[f64], simulated: &[f64]) -> f64 {
    let e: f64 = measured
        .iter()
        .zip(simulated)
        .map(|(m, s)| (m - s).powi(2))
        .sum();
    let n: f64 = measured.iter().map(|m| m * m).sum();
    100.0 * (e / n.max(1e-300)).sqrt()
}

/// A model's simulations of a record.
#[derive(Debug, Clone, Default)]
pub struct Simulated {
    pub open_loop_position: Vec<f64>,
    pub closed_loop_position: Vec<f64>,
    pub closed_loop_force: Vec<f64>,
}

/// Adds the simulation measures of `model` to `e` and returns the simulations.
fn simulate(e: &mut Errors, model: &Model, theta: &[f64], s: &Samples, r: &Record) -> Simulated {
    let Some(axis) = model.axis(theta, s) else {
        e.sim_position_rms_m = f64::NAN;
        return Simulated::default();
    };
    let mut out = Simulated {
        open_loop_position: open_loop(&axis, r, s.delay),
        ..Simulated::default()
    };
    e.sim_position_rms_m = open_loop_rms(r, &out.open_loop_position);
    if let Some(reference) = &r.reference {
        let (p, f) = closed_loop(&axis, r, reference, s.delay);
        e.closed_loop_position_relerr_pct = Some(relerr_pct(&r.position, &p));
        e.closed_loop_force_relerr_pct = Some(relerr_pct(&r.force, &f));
        out.closed_loop_position = p;
        out.closed_loop_force = f;
    }
    out
}

/// One record's evidence for the report: the kept samples and the residual of both models
/// on them, and both models' simulations.
#[derive(Debug, Clone)]
pub struct RecordEvidence {
    pub record: Record,
    /// Times of the kept samples [s].
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub load: Option<Vec<f64>>,
    pub residual_before: Vec<f64>,
    pub residual_after: Vec<f64>,
    pub before: Simulated,
    pub after: Simulated,
}

/// What the report draws.
#[derive(Debug, Clone)]
pub struct Evidence {
    pub fit: RecordEvidence,
    pub validation: Option<RecordEvidence>,
    /// The improved axis, as `--write-plant` writes it.
    pub axis: Option<Axis>,
}

/// Both models on one record: the equation errors, the simulations, the residuals.
fn compare(
    declared: (&Model, &[f64]),
    improved: (&Model, &[f64]),
    s: &Samples,
    r: &Record,
) -> anyhow::Result<(Errors, Errors, RecordEvidence)> {
    let (_, cols_b) = declared.0.columns(s)?;
    let (_, cols_a) = improved.0.columns(s)?;
    let mut before = errors(&cols_b, declared.1, &s.force);
    let mut after = errors(&cols_a, improved.1, &s.force);
    let sim_before = simulate(&mut before, declared.0, declared.1, s, r);
    let sim_after = simulate(&mut after, improved.0, improved.1, s, r);
    let residual = |cols: &[Vec<f64>], theta: &[f64]| -> Vec<f64> {
        (0..s.force.len())
            .map(|i| s.force[i] - predicted(cols, theta, i))
            .collect()
    };
    let evidence = RecordEvidence {
        t: s.index.iter().map(|&k| k as f64 * r.dt_s).collect(),
        q: s.q.clone(),
        qd: s.qd.clone(),
        load: s
            .full_load
            .as_ref()
            .map(|l| s.index.iter().map(|&k| l[k]).collect()),
        residual_before: residual(&cols_b, declared.1),
        residual_after: residual(&cols_a, improved.1),
        before: sim_before,
        after: sim_after,
        record: r.clone(),
    };
    Ok((before, after, evidence))
}

pub fn identify(args: &DataArgs) -> anyhow::Result<(IdentReport, Evidence)> {
    let path = args
        .data
        .as_ref()
        .ok_or_else(|| BadInput("--data FILE is required".to_string()))?;
    if !(args.cutoff_hz > 0.0
        && args.input_gain.is_finite()
        && args.load_gain.is_finite()
        && args.decimate >= 1)
    {
        return Err(BadInput(
            "--cutoff-hz must be positive, --input-gain and --load-gain finite, --decimate at \
             least 1"
                .into(),
        )
        .into());
    }
    if args
        .standstill_guard_ms
        .is_some_and(|g| !(g.is_finite() && g >= 0.0))
    {
        return Err(BadInput("--standstill-guard-ms must be zero or positive".into()).into());
    }
    // A Stribeck curve is searched between the slowest kept speed and a fifth of the top.
    if !(args.min_speed_share > 0.0 && args.min_speed_share < 0.2) {
        return Err(BadInput(format!(
            "--min-speed-share {}: must be above 0 and below 0.2",
            args.min_speed_share
        ))
        .into());
    }
    if !(args.min_force_share.is_finite() && args.min_force_share >= 0.0) {
        return Err(BadInput("--min-force-share must be zero or positive".into()).into());
    }
    for (i, term) in args.declared.iter().enumerate() {
        if args.declared[..i].contains(term) {
            return Err(BadInput(format!("--declared: `{term}` is named twice")).into());
        }
    }
    let record = read_record(path, args, None)?;
    check_rate(&record, args)?;
    let mut model = Model { terms: Vec::new() };
    for d in &args.declared {
        model.terms.push((d.clone(), Vec::new()));
    }
    let delays = match args.input_delay_samples {
        Some(d) => d..=d,
        None => 0..=3,
    };
    let mut best: Option<(f64, usize, Samples)> = None;
    for delay in delays {
        let s = samples(&record, args, delay);
        enough_motion(&s, &record)?;
        let (_, _, e) = fit(&model, &s)?;
        if best.as_ref().is_none_or(|b| e.force_relerr_pct < b.0) {
            best = Some((e.force_relerr_pct, delay, s));
        }
    }
    let Some((_, delay, s)) = best else {
        return Err(BadInput("no input delay to try".into()).into());
    };
    enough_motion(&s, &record)?;
    let declared_model = model.clone();
    let (names, theta, _) = fit(&model, &s)?;
    let declared_params = names.iter().cloned().zip(theta.iter().copied()).collect();

    // Hidden when stderr is not a terminal.
    let progress = indicatif::ProgressBar::new_spinner();
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} ({pos} candidates, {elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let mut found = Vec::new();
    let mut rejected = Vec::new();
    let mut equivalent = Vec::new();
    let mut tried: Vec<&str> = Vec::new();
    let all: Vec<usize> = (0..s.force.len()).collect();
    let force_norm: f64 = s.force.iter().map(|f| f * f).sum();
    loop {
        let (_, base_cols) = model.columns(&s)?;
        let base = Score {
            cv: cv_rms(&base_cols, &s.force),
            rss: lstsq(&base_cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss),
            bic: 0.0,
        };
        let base = Score {
            bic: bic(base.rss, all.len(), base_cols.len() + shape_count(&model)),
            ..base
        };
        let pending: Vec<&'static str> = CANDIDATES
            .into_iter()
            .filter(|e| !tried.contains(e) && !model.terms.iter().any(|t| t.0 == *e))
            .filter(|e| *e != "load_coulomb" || s.has_load)
            .collect();
        progress.set_message(format!("round {}", found.len() + 1));
        // The candidates are independent: searched on every core, merged in their order.
        let outcomes = in_parallel(&pending, |effect| {
            let outcome = evaluate(&model, &s, effect, &base_cols);
            progress.inc(1);
            outcome
        });
        let mut scored: Vec<Candidate> = Vec::new();
        for (effect, outcome) in pending.iter().zip(outcomes) {
            match outcome? {
                Outcome::NotOnThisRecord => {}
                Outcome::Equivalent => {
                    equivalent.push(Equivalent {
                        effect: effect.to_string(),
                        equivalent_to: format!(
                            "{} on the moving samples (the model already spans it)",
                            model
                                .terms
                                .iter()
                                .map(|t| t.0.as_str())
                                .collect::<Vec<_>>()
                                .join(" + ")
                        ),
                    });
                    tried.push(effect);
                }
                Outcome::Scored(c) => scored.push(*c),
            }
        }
        scored.sort_by(|a, b| a.score.cv.total_cmp(&b.score.cv));
        let share = |c: &Candidate| 1.0 - c.score.rss / base.rss;
        let force_share = |c: &Candidate| ((base.rss - c.score.rss).max(0.0) / force_norm).sqrt();
        // Evidence, not fit alone: coefficients a physical axis can have, a significant share
        // of the residual, a force that matters beside the drive's, held-out error that falls
        // by more than noise would, and an information criterion that pays for the
        // parameters. The first rule a candidate fails, if any.
        let fails = |c: &Candidate| -> Option<String> {
            if let Some(why) = &c.unphysical {
                return Some(why.clone());
            }
            let held_out_gain = 1.0 - c.score.cv / base.cv;
            if share(c) < 0.05 {
                Some("explains less than 5 % of the residual".into())
            } else if force_share(c) < args.min_force_share {
                Some(format!(
                    "explains less than {:.2} % of the drive force (--min-force-share)",
                    args.min_force_share * 100.0
                ))
            } else if held_out_gain.is_nan() || held_out_gain < 0.02 {
                Some("lowers the held-out error by less than 2 %".into())
            } else if c.score.bic >= base.bic {
                Some("the information criterion does not fall".into())
            } else {
                None
            }
        };
        let evidence = |c: &Candidate, verdict: Option<&str>| {
            format!(
                "explains {:.1} % of the remaining equation-error residual ({:.2} % of the \
                 drive force, rms); 5-fold held-out rms {:.3} → {:.3} N ({:.1} % lower); BIC \
                 {:+.1}{}",
                share(c) * 100.0,
                force_share(c) * 100.0,
                base.cv,
                c.score.cv,
                (1.0 - c.score.cv / base.cv) * 100.0,
                c.score.bic - base.bic,
                verdict.map_or(String::new(), |why| format!("; turned down: {why}"))
            )
        };
        // The chosen one is the best by held-out error among the physical candidates; one that
        // fits better but is not physical is reported, not used, and a better physical one that
        // fails a rule blocks the round (the data's best explanation is not good enough).
        let first_physical = scored.iter().position(|c| c.unphysical.is_none());
        let Some(best) = first_physical.filter(|&i| fails(&scored[i]).is_none()) else {
            for c in &scored {
                let verdict = fails(c).unwrap_or_else(|| {
                    format!(
                        "`{}` explains the residual better on held-out data and fails",
                        first_physical.map_or("", |b| scored[b].effect)
                    )
                });
                rejected.push(found_entry(
                    c,
                    share(c),
                    evidence(c, Some(&verdict)),
                    Vec::new(),
                ));
            }
            break;
        };
        let chosen = &scored[best];
        // Others that the data supports almost as well (90 % of the best's held-out gain)
        // are named beside it: the record cannot tell them apart.
        let alternatives: Vec<String> = scored
            .iter()
            .enumerate()
            .filter(|(i, c)| {
                *i != best
                    && c.unphysical.is_none()
                    && base.cv - c.score.cv >= 0.9 * (base.cv - chosen.score.cv)
            })
            .map(|(_, c)| c.effect.to_string())
            .collect();
        found.push(found_entry(
            chosen,
            share(chosen),
            evidence(chosen, None),
            alternatives,
        ));
        tried.push(chosen.effect);
        model = chosen.trial.clone();
    }
    progress.finish_and_clear();
    let (_, theta_after, _) = fit(&model, &s)?;
    let (before, after, fit_evidence) = compare(
        (&declared_model, &theta),
        (&model, &theta_after),
        &s,
        &record,
    )?;

    let (validation, validation_evidence) = match &args.validate {
        Some(v) => {
            let r = read_record(v, args, args.validate_input_disturbance.as_ref())?;
            check_rate(&r, args)?;
            let sv = samples(&r, args, delay);
            enough_motion(&sv, &r)?;
            let (before, after, evidence) =
                compare((&declared_model, &theta), (&model, &theta_after), &sv, &r)?;
            (Some(Validation { before, after }), Some(evidence))
        }
        None => (None, None),
    };
    let report = IdentReport {
        data: record.name.clone(),
        declared: args.declared.clone(),
        declared_params,
        input_delay_samples: delay,
        found,
        equivalent,
        rejected,
        before,
        after,
        validation,
    };
    let evidence = Evidence {
        axis: model.axis(&theta_after, &s),
        fit: fit_evidence,
        validation: validation_evidence,
    };
    Ok((report, evidence))
}

enum Outcome {
    /// The record cannot show the effect (its shape's range is empty).
    NotOnThisRecord,
    /// The model already spans the effect's regressors.
    Equivalent,
    Scored(Box<Candidate>),
}

/// Runs `f` on every item, on as many threads as there are cores, last item first, and
/// returns the results in the items' order.
fn in_parallel<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        // From the end: the costliest candidates come last in the library.
                        let taken = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(i) = items.len().checked_sub(taken + 1) else {
                            break;
                        };
                        let item = &items[i];
                        mine.push((i, f(item)));
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// One candidate on top of `model`: its best shape, and what adding it does.
fn evaluate(
    model: &Model,
    s: &Samples,
    effect: &'static str,
    base_cols: &[Vec<f64>],
) -> anyhow::Result<Outcome> {
    let Some(shape) = search(model, s, effect)? else {
        return Ok(Outcome::NotOnThisRecord);
    };
    let Some((extra_names, extra)) = term_columns(s, effect, &shape) else {
        return Ok(Outcome::NotOnThisRecord);
    };
    if spanned(base_cols, &extra) {
        return Ok(Outcome::Equivalent);
    }
    let all: Vec<usize> = (0..s.force.len()).collect();
    let unknowns = base_cols.len() + extra.len() + shape_count(model) + shape.len();
    let mut trial = model.clone();
    trial.terms.push((effect.to_string(), shape.clone()));
    let (names, theta, _) = fit(&trial, s)?;
    let mut cols = base_cols.to_vec();
    cols.extend(extra);
    let rss = lstsq(&cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss);
    let score = Score {
        cv: cv_rms(&cols, &s.force),
        rss,
        bic: bic(rss, all.len(), unknowns),
    };
    let mut params: std::collections::BTreeMap<String, f64> = names
        .iter()
        .zip(&theta)
        .filter(|(n, _)| extra_names.contains(n))
        .map(|(n, t)| (n.clone(), *t))
        .collect();
    if let Some(dims) = shape_space(effect, s) {
        for (d, v) in dims.iter().zip(&shape) {
            params.insert(d.name.to_string(), *v);
        }
    }
    let declared = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .map_or(0.0, |i| theta[i])
    };
    derived_params(effect, &mut params, declared("coulomb"));
    let at_edge = shape_space(effect, s).and_then(|dims| {
        dims.iter().zip(&shape).find_map(|(d, v)| {
            let width = (d.hi / d.lo).ln();
            ((v / d.lo).ln() < 0.01 * width || (d.hi / v).ln() < 0.01 * width).then(|| {
                format!(
                    "{} = {v:.4e} at the edge of its range [{:.4e}, {:.4e}]: no optimum inside",
                    d.name, d.lo, d.hi
                )
            })
        })
    });
    Ok(Outcome::Scored(Box::new(Candidate {
        unphysical: unphysical(effect, &params, declared).or(at_edge),
        effect,
        params,
        trial,
        score,
    })))
}

/// A candidate's least squares, held-out error and information criterion.
#[derive(Debug, Clone, Copy)]
struct Score {
    cv: f64,
    rss: f64,
    bic: f64,
}

struct Candidate {
    effect: &'static str,
    params: std::collections::BTreeMap<String, f64>,
    trial: Model,
    score: Score,
    /// Why the fit cannot be the effect: coefficients no physical axis has, or a shape at
    /// the edge of its searched range.
    unphysical: Option<String>,
}

fn found_entry(c: &Candidate, share: f64, evidence: String, alternatives: Vec<String>) -> Found {
    Found {
        effect: c.effect.to_string(),
        params: c.params.clone(),
        share_of_residual: share,
        alternatives,
        evidence,
    }
}

/// Coefficients no axis can have: a load mass that is negative or more than the whole, bristles
/// that carry more Coulomb friction than there is, negative bristle damping, a viscous
/// coefficient negative in one direction, friction below zero at low speed. Such a fit describes
/// something else the record holds (a delay, the processing), not this effect.
fn unphysical(
    effect: &str,
    params: &std::collections::BTreeMap<String, f64>,
    declared: impl Fn(&str) -> f64,
) -> Option<String> {
    let p = |k: &str| params.get(k).copied().unwrap_or(0.0);
    let (mass, coulomb, viscous) = (declared("mass"), declared("coulomb"), declared("viscous"));
    match effect {
        "compliance" | "backlash" if !(p("load_mass") > 0.0 && p("load_mass") < mass) => Some(
            format!("load mass {:.3} kg outside (0, {mass:.3})", p("load_mass")),
        ),
        "lugre"
            if !(p("bristle_coulomb") > 0.0
                && p("bristle_coulomb") <= effects::BRISTLE_TOLERANCE * coulomb) =>
        {
            Some(format!(
                "bristles carry {:.3} N of a {coulomb:.3} N Coulomb level",
                p("bristle_coulomb")
            ))
        }
        "lugre" if p("bristle_damping") < 0.0 => Some(format!(
            "bristle damping {:.3} N·s/m is negative",
            p("bristle_damping")
        )),
        "asymmetric_viscous" if p("viscous_difference").abs() >= viscous => Some(format!(
            "a viscous difference of {:.3} makes the {viscous:.3} N·s/m viscous friction \
             negative in one direction",
            p("viscous_difference")
        )),
        "stribeck" if p("stribeck_peak_minus_coulomb") <= -coulomb => Some(format!(
            "{:.3} N below a {coulomb:.3} N Coulomb level: friction below zero at low speed",
            p("stribeck_peak_minus_coulomb")
        )),
        _ => None,
    }
}

/// Inverse dynamics needs motion: a hundred kept samples at least.
fn enough_motion(s: &Samples, r: &Record) -> anyhow::Result<()> {
    if s.force.len() < 100 {
        return Err(BadInput(format!(
            "{}: {} of {} samples move faster than {:.3e} m/s outside the standstill guard: \
             need 100",
            r.name,
            s.force.len(),
            r.position.len(),
            s.min_speed
        ))
        .into());
    }
    Ok(())
}

/// The position filter must pass below the record's Nyquist frequency.
fn check_rate(r: &Record, args: &DataArgs) -> anyhow::Result<()> {
    if args.cutoff_hz >= 0.5 / r.dt_s {
        return Err(BadInput(format!(
            "{}: --cutoff-hz {} must be below the record's Nyquist frequency {:.1} Hz",
            r.name,
            args.cutoff_hz,
            0.5 / r.dt_s
        ))
        .into());
    }
    Ok(())
}

fn shape_count(model: &Model) -> usize {
    model.terms.iter().map(|t| t.1.len()).sum()
}

/// Parameters a user reads more easily than the regressors' coefficients; `coulomb`: the
/// symmetric Coulomb coefficient of the same fit.
fn derived_params(
    effect: &str,
    params: &mut std::collections::BTreeMap<String, f64>,
    coulomb: f64,
) {
    match effect {
        // With a symmetric Coulomb term beside them the three columns span two directions, and
        // least squares splits the level between them: only the sums are the data's.
        "asymmetric_coulomb" => {
            let positive = coulomb + params["coulomb_positive"];
            let negative = coulomb + params["coulomb_negative"];
            params.insert("level_positive".into(), positive);
            params.insert("level_negative".into(), negative);
        }
        "position_ripple" => {
            let (a, b) = (params["ripple_sin"], params["ripple_cos"]);
            params.insert("amplitude".into(), a.hypot(b));
        }
        "lugre" => {
            let sigma0 = params["bristle_coulomb"] / params["presliding"];
            params.insert("sigma0".into(), sigma0);
        }
        "compliance" => {
            let w = std::f64::consts::TAU * params["frequency_hz"];
            params.insert("stiffness".into(), params["load_mass"] * w * w);
        }
        _ => {}
    }
}

pub fn ident_data(args: &DataArgs) -> anyhow::Result<()> {
    let (report, evidence) = identify(args)?;
    let json = serde_json::to_string_pretty(&report)?;
    println!("{json}");
    if let Some(path) = &args.json {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.write_plant {
        write_plant(path, args, &report, evidence.axis.as_ref())?;
    }
    if let Some(dir) = &args.report {
        super::report::write(dir, &report, &evidence)?;
    }
    Ok(())
}

/// Writes the improved model as a loop configuration's `[rig]`, for `hil up --config`.
fn write_plant(
    path: &Path,
    args: &DataArgs,
    report: &IdentReport,
    axis: Option<&Axis>,
) -> anyhow::Result<()> {
    let axis = axis.ok_or_else(|| {
        BadInput("--write-plant: the model has no positive mass (declare inertia)".to_string())
    })?;
    let mut emps = hil_rig::emps::EmpsRig::default();
    emps.nominal = hil_rig::emps::EmpsNominal {
        mass_kg: axis.mass_kg,
        viscous_n_s_m: axis.viscous_n_s_m,
        coulomb_n: axis.coulomb_n,
        offset_n: axis.offset_n,
        drive_gain_n_v: args.input_gain,
        input_delay_samples: report.input_delay_samples,
        ..emps.nominal
    };
    emps.simulated.effects = axis.effects.clone();
    let rig = hil_rig::RigConfig::Emps(emps);
    rig.validate().map_err(|e| {
        BadInput(format!(
            "--write-plant: the identified model is not a physical axis: {e}"
        ))
    })?;
    #[derive(Serialize)]
    struct File<'a> {
        rig: &'a hil_rig::RigConfig,
    }
    let body = toml::to_string(&File { rig: &rig })?;
    let found: Vec<&str> = report.found.iter().map(|f| f.effect.as_str()).collect();
    let text = format!(
        "# The axis identified by `hil ident --data {}`: declared {}, found [{}].\n\
         # Run it with: hil up --plant sim --config {}\n{body}",
        report.data,
        report.declared.join(","),
        found.join(", "),
        path.display()
    );
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
