//! `hil ident --data`: from a measured record to the effect the declared model lacks.
//!
//! The equation-error residual of inverse dynamics, as the EMPS benchmark's IDIM-LS computes
//! it: position and force low-passed without phase (4th-order Butterworth, forward and
//! backward), central differences, decimation, samples near zero speed excluded, least squares
//! of the declared model. Candidate effects are then tried one at a time, greedily; one is
//! accepted only if it explains a significant share of the residual and lowers the error on
//! held-out blocks of the record (5-fold cross-validation over contiguous blocks). Effects
//! whose regressors the model already spans on the data are reported as equivalent, not as
//! found.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hil_control::Mat;
use hil_refgen::table::Table;
use hil_services::settings::BadInput;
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
    /// The measured position.
    #[arg(long, default_value = "qm_m")]
    pub output: String,
    /// A measured external force on the axis (its friction may grow with it).
    #[arg(long)]
    pub load: Option<String>,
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
        let mut out = Vec::new();
        for name in names {
            let column = if *name == "time_s" || *name == "t_s" {
                rec.channels.first().map(|c| c.columns[0].clone())
            } else {
                let (stream, field) = name.split_once('.').ok_or_else(|| {
                    BadInput(format!(
                        "{shown}: column `{name}`: expected <stream>.<field>"
                    ))
                })?;
                rec.channel(stream)
                    .and_then(|c| c.column(field))
                    .map(|c| c.to_vec())
            };
            out.push(column.ok_or_else(|| {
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
        load: optional[0].map(|i| columns[i].clone()),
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
    /// Decimated: the force and the motion (for the effects' search ranges).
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

pub fn samples(r: &Record, args: &DataArgs) -> Samples {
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
    let index: Vec<usize> = picked
        .into_iter()
        .filter(|&k| qd[k].abs() > args.min_speed_share * top)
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
        force: Vec::new(),
    };
    s.force = s.column(|k| r.force[k]);
    s
}

const DECLARABLE: [&str; 4] = ["inertia", "viscous", "coulomb", "offset"];

/// Where the axis is: what a term's regressors depend on.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    pub q: f64,
    pub qd: f64,
    pub qdd: f64,
    pub load: f64,
}

/// A term's parameter names and its regressors at a point (up to two), for the value `p` of
/// its searched parameter. The one definition of every term: the identification builds its
/// columns from it and the simulation its forces. `None`: not a term this tool knows.
pub fn regressors(term: &str, p: f64, x: Point) -> Option<(&'static [&'static str], [f64; 2])> {
    let sign = x.qd.signum();
    let pos = if x.qd > 0.0 { 1.0 } else { 0.0 };
    let neg = if x.qd < 0.0 { 1.0 } else { 0.0 };
    let phase = std::f64::consts::TAU * x.q / p;
    Some(match term {
        "inertia" => (&["mass"], [x.qdd, 0.0]),
        "viscous" => (&["viscous"], [x.qd, 0.0]),
        "coulomb" => (&["coulomb"], [sign, 0.0]),
        "offset" => (&["offset"], [1.0, 0.0]),
        "asymmetric_viscous" => (&["viscous_difference"], [x.qd * (pos - neg), 0.0]),
        "asymmetric_coulomb" => (&["coulomb_positive", "coulomb_negative"], [pos, -neg]),
        "stribeck" => (
            &["stribeck_peak_minus_coulomb"],
            [sign * (-(x.qd / p).powi(2)).exp(), 0.0],
        ),
        "position_ripple" => (&["ripple_sin", "ripple_cos"], [phase.sin(), phase.cos()]),
        "position_spring" => (&["stiffness"], [x.q, 0.0]),
        "quadratic_drag" => (&["quadratic"], [x.qd * x.qd.abs(), 0.0]),
        "load_coulomb" => (&["coulomb_per_load"], [x.load.abs() * sign, 0.0]),
        _ => return None,
    })
}

/// A term's columns on the samples: its regressors at the record's rate, decimated.
fn term_columns(s: &Samples, term: &str, p: f64) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    if term == "load_coulomb" && !s.has_load {
        return None;
    }
    let at = |k: usize| Point {
        q: s.full_q[k],
        qd: s.full_qd[k],
        qdd: s.full_qdd[k],
        load: s.full_load.as_ref().map_or(0.0, |l| l[k]),
    };
    let (names, _) = regressors(term, p, at(0))?;
    let columns = (0..names.len())
        .map(|i| {
            if term == "offset" {
                vec![1.0; s.index.len()]
            } else {
                s.column(|k| regressors(term, p, at(k)).map_or(0.0, |r| r.1[i]))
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
    Ok(term_columns(s, name, 1.0).unwrap_or_default())
}

/// A candidate effect's columns for one value of its searched parameter.
fn candidate_columns(s: &Samples, effect: &str, p: f64) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    if DECLARABLE.contains(&effect) {
        return None;
    }
    term_columns(s, effect, p)
}

pub const CANDIDATES: [&str; 7] = [
    "asymmetric_viscous",
    "asymmetric_coulomb",
    "stribeck",
    "position_ripple",
    "position_spring",
    "quadratic_drag",
    "load_coulomb",
];

/// The searched parameter of an effect: name and the grid it is searched over.
fn search_grid(effect: &str, s: &Samples) -> Option<(&'static str, Vec<f64>)> {
    let top_speed = s.qd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let span =
        s.q.iter().fold(f64::MIN, |m, v| m.max(*v)) - s.q.iter().fold(f64::MAX, |m, v| m.min(*v));
    let log_grid = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
            .collect()
    };
    match effect {
        // A low-speed effect: beyond a fifth of the top speed the curve would only bend the
        // viscous line, which quadratic drag and asymmetric viscosity describe.
        "stribeck" => Some((
            "stribeck_speed",
            log_grid(1e-3 * top_speed, 0.2 * top_speed, 60),
        )),
        // Periods from 0.2 mm (on a metre-scale axis) to a tenth of the travel.
        "position_ripple" => Some(("period", log_grid(span * 2e-4, span / 10.0, 400))),
        _ => None,
    }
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
    pub found: Vec<Found>,
    pub equivalent: Vec<Equivalent>,
    pub before: Errors,
    pub after: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<Validation>,
    /// Effects of the library not yet tried by this tool.
    pub not_tried: Vec<&'static str>,
}

/// A model: its terms and the regressors they make on given samples.
#[derive(Debug, Clone)]
struct Model {
    terms: Vec<(String, Option<f64>)>,
}

impl Model {
    fn columns(&self, s: &Samples) -> anyhow::Result<(Vec<String>, Vec<Vec<f64>>)> {
        let mut names = Vec::new();
        let mut cols = Vec::new();
        for (term, p) in &self.terms {
            let (n, c) = if DECLARABLE.contains(&term.as_str()) {
                declared_columns(s, term)?
            } else {
                candidate_columns(s, term, p.unwrap_or(1.0)).ok_or_else(|| {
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
}

fn errors(cols: &[Vec<f64>], theta: &[f64], y: &[f64]) -> Errors {
    let mut rss = 0.0;
    let mut norm = 0.0;
    for i in 0..y.len() {
        let pred: f64 = cols.iter().zip(theta).map(|(c, t)| c[i] * t).sum();
        rss += (y[i] - pred).powi(2);
        norm += y[i] * y[i];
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

/// The best value of a candidate's searched parameter, by residual, on the grid then refined
/// by golden section between the grid's neighbours.
fn search(model: &Model, s: &Samples, effect: &str) -> anyhow::Result<Option<f64>> {
    let Some((_, grid)) = search_grid(effect, s) else {
        return Ok(None);
    };
    let (_, base) = model.columns(s)?;
    let all: Vec<usize> = (0..s.force.len()).collect();
    let rss = |p: f64| -> f64 {
        let Some((_, extra)) = candidate_columns(s, effect, p) else {
            return f64::INFINITY;
        };
        let mut cols = base.clone();
        cols.extend(extra);
        lstsq(&cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss)
    };
    let values: Vec<f64> = grid.iter().map(|p| rss(*p)).collect();
    let best = values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let (mut lo, mut hi) = (
        grid[best.saturating_sub(1)].ln(),
        grid[(best + 1).min(grid.len() - 1)].ln(),
    );
    let g = 0.618_033_988_749_894_9;
    for _ in 0..40 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if rss(a.exp()) < rss(b.exp()) {
            hi = b;
        } else {
            lo = a;
        }
    }
    Ok(Some((0.5 * (lo + hi)).exp()))
}

/// The identified axis, `M·q̈ = τ − F(q, q̇, load)`, with F the sum of every term but inertia.
struct Axis {
    mass: f64,
    terms: Vec<(String, f64, [f64; 2])>,
}

impl Axis {
    fn of(model: &Model, theta: &[f64], s: &Samples) -> Option<Axis> {
        let mut mass = None;
        let mut terms = Vec::new();
        let mut at = 0;
        let point = Point {
            q: 0.0,
            qd: 1.0,
            qdd: 0.0,
            load: 0.0,
        };
        for (term, p) in &model.terms {
            if term == "load_coulomb" && !s.has_load {
                continue;
            }
            let p = p.unwrap_or(1.0);
            let (names, _) = regressors(term, p, point)?;
            let n = names.len();
            let mut t = [0.0; 2];
            t[..n].copy_from_slice(theta.get(at..at + n)?);
            at += n;
            if term == "inertia" {
                mass = Some(t[0]);
            } else {
                terms.push((term.clone(), p, t));
            }
        }
        mass.filter(|m| *m > 0.0).map(|mass| Axis { mass, terms })
    }

    fn force(&self, q: f64, qd: f64, load: f64) -> f64 {
        let x = Point {
            q,
            qd,
            qdd: 0.0,
            load,
        };
        self.terms
            .iter()
            .map(|(term, p, t)| {
                regressors(term, *p, x).map_or(0.0, |(_, r)| r[0] * t[0] + r[1] * t[1])
            })
            .sum()
    }

    /// One sample with the drive force held, in sub-steps; at standstill the axis sticks
    /// while the drive force stays between the friction of the two directions.
    fn step(&self, q: &mut f64, v: &mut f64, drive: f64, load: f64, dt: f64) {
        let sub = 20;
        let h = dt / sub as f64;
        for _ in 0..sub {
            if *v == 0.0 {
                let up = self.force(*q, f64::MIN_POSITIVE, load);
                let down = self.force(*q, -f64::MIN_POSITIVE, load);
                if drive > up {
                    *v = h * (drive - up) / self.mass;
                } else if drive < down {
                    *v = h * (drive - down) / self.mass;
                }
            } else {
                let next = *v + h * (drive - self.force(*q, *v, load)) / self.mass;
                *v = if next * *v < 0.0 { 0.0 } else { next };
            }
            *q += *v * h;
        }
    }

    fn open_loop_rms(&self, r: &Record) -> f64 {
        let (mut q, mut v) = (r.position[0], 0.0);
        let mut sum = 0.0;
        let mut n = 0;
        for k in 0..r.position.len() {
            if k >= 20 {
                sum += (r.position[k] - q).powi(2);
                n += 1;
            }
            let load = r.load.as_ref().map_or(0.0, |l| l[k]);
            self.step(&mut q, &mut v, r.force[k], load, r.dt_s);
        }
        (sum / n.max(1) as f64).sqrt()
    }

    /// Closed loop with the EMPS benchmark's cascade (gains, delay and saturation of
    /// `hil-ctrl`), from the recorded reference: relative errors of position and force.
    fn closed_loop(&self, r: &Record, reference: &[f64]) -> (f64, f64) {
        let gains = hil_ctrl::cascade::CascadeGains::default();
        let mut state = hil_ctrl::cascade::CascadeState::default();
        let (mut q, mut v) = (r.position[0], 0.0);
        let (mut eq, mut nq, mut ef, mut nf) = (0.0, 0.0, 0.0, 0.0);
        for k in 0..r.position.len() {
            let (next, out) = hil_ctrl::cascade::update(&gains, &state, q, reference[k], r.dt_s);
            state = next;
            let u = out.vir_v + r.input_disturbance.as_ref().map_or(0.0, |d| d[k]);
            let drive = r.input_gain * u;
            eq += (r.position[k] - q).powi(2);
            nq += r.position[k].powi(2);
            ef += (r.force[k] - drive).powi(2);
            nf += r.force[k].powi(2);
            let load = r.load.as_ref().map_or(0.0, |l| l[k]);
            self.step(&mut q, &mut v, drive, load, r.dt_s);
        }
        (
            100.0 * (eq / nq.max(1e-300)).sqrt(),
            100.0 * (ef / nf.max(1e-300)).sqrt(),
        )
    }
}

/// Adds the simulation measures of `model` to `e`.
fn simulate(e: &mut Errors, model: &Model, theta: &[f64], s: &Samples, r: &Record) {
    let Some(axis) = Axis::of(model, theta, s) else {
        e.sim_position_rms_m = f64::NAN;
        return;
    };
    e.sim_position_rms_m = axis.open_loop_rms(r);
    if let Some(reference) = &r.reference {
        let (p, f) = axis.closed_loop(r, reference);
        e.closed_loop_position_relerr_pct = Some(p);
        e.closed_loop_force_relerr_pct = Some(f);
    }
}

pub fn identify(args: &DataArgs) -> anyhow::Result<IdentReport> {
    let path = args
        .data
        .as_ref()
        .ok_or_else(|| BadInput("--data FILE is required".to_string()))?;
    if !(args.cutoff_hz > 0.0 && args.input_gain.is_finite() && args.decimate >= 1) {
        return Err(BadInput(
            "--cutoff-hz must be positive, --input-gain finite, --decimate at least 1".into(),
        )
        .into());
    }
    let record = read_record(path, args, None)?;
    if args.cutoff_hz >= 0.5 / record.dt_s {
        return Err(BadInput(format!(
            "--cutoff-hz {}: must be below the record's Nyquist frequency {:.1} Hz",
            args.cutoff_hz,
            0.5 / record.dt_s
        ))
        .into());
    }
    let s = samples(&record, args);
    let mut model = Model { terms: Vec::new() };
    for d in &args.declared {
        declared_columns(&s, d)?;
        model.terms.push((d.clone(), None));
    }
    let declared_model = model.clone();
    let (names, theta, mut before) = fit(&model, &s)?;
    simulate(&mut before, &declared_model, &theta, &s, &record);
    let declared_params = names.iter().cloned().zip(theta.iter().copied()).collect();

    // Hidden when stderr is not a terminal.
    let progress = indicatif::ProgressBar::new_spinner();
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} ({pos} candidates, {elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let mut found = Vec::new();
    let mut equivalent = Vec::new();
    let mut tried: Vec<&str> = Vec::new();
    loop {
        let (_, base_cols) = model.columns(&s)?;
        let base_cv = cv_rms(&base_cols, &s.force);
        let all: Vec<usize> = (0..s.force.len()).collect();
        let base_rss = lstsq(&base_cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss);
        let mut scored: Vec<(f64, &str, Option<f64>, f64)> = Vec::new();
        for effect in CANDIDATES {
            if tried.contains(&effect) || model.terms.iter().any(|t| t.0 == effect) {
                continue;
            }
            progress.set_message(format!("round {}: {effect}", found.len() + 1));
            progress.inc(1);
            if effect == "load_coulomb" && !s.has_load {
                continue;
            }
            let p = search(&model, &s, effect)?;
            let Some((_, extra)) = candidate_columns(&s, effect, p.unwrap_or(1.0)) else {
                continue;
            };
            if spanned(&base_cols, &extra) {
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
                continue;
            }
            let mut cols = base_cols.clone();
            cols.extend(extra);
            let cv = cv_rms(&cols, &s.force);
            let rss = lstsq(&cols, &s.force, &all).map_or(f64::INFINITY, |f| f.rss);
            let share = 1.0 - rss / base_rss;
            scored.push((cv, effect, p, share));
        }
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let Some(&(cv, effect, p, share)) = scored.first() else {
            break;
        };
        // Others that the data supports almost as well (90 % of the best's held-out gain)
        // are named beside it: the record cannot tell them apart.
        let alternatives: Vec<String> = scored[1..]
            .iter()
            .filter(|c| base_cv - c.0 >= 0.9 * (base_cv - cv))
            .map(|c| c.1.to_string())
            .collect();
        let improvement = 1.0 - cv / base_cv;
        // Evidence, not fit alone: a significant share of the residual, and held-out error
        // that falls by more than noise would.
        if share < 0.05 || improvement < 0.02 {
            break;
        }
        model.terms.push((effect.to_string(), p));
        tried.push(effect);
        let (names, theta, _) = fit(&model, &s)?;
        let (extra_names, _) = candidate_columns(&s, effect, p.unwrap_or(1.0)).unwrap_or_default();
        let mut params: std::collections::BTreeMap<String, f64> = names
            .iter()
            .zip(&theta)
            .filter(|(n, _)| extra_names.contains(n))
            .map(|(n, t)| (n.clone(), *t))
            .collect();
        if let (Some(v), Some((name, _))) = (p, search_grid(effect, &s)) {
            params.insert(name.to_string(), v);
        }
        if effect == "position_ripple" {
            let (a, b) = (params["ripple_sin"], params["ripple_cos"]);
            params.insert("amplitude".into(), a.hypot(b));
        }
        found.push(Found {
            effect: effect.to_string(),
            params,
            share_of_residual: share,
            alternatives,
            evidence: format!(
                "explains {:.0} % of the remaining equation-error residual; 5-fold held-out rms \
                 {:.3} → {:.3} ({:.1} % lower)",
                share * 100.0,
                base_cv,
                cv,
                improvement * 100.0
            ),
        });
    }
    progress.finish_and_clear();
    let (_, theta_after, mut after) = fit(&model, &s)?;
    simulate(&mut after, &model, &theta_after, &s, &record);

    let validation = match &args.validate {
        Some(v) => {
            let r = read_record(v, args, args.validate_input_disturbance.as_ref())?;
            let sv = samples(&r, args);
            let (_, cols_b) = declared_model.columns(&sv)?;
            let (_, cols_a) = model.columns(&sv)?;
            let mut before = errors(&cols_b, &theta, &sv.force);
            let mut after = errors(&cols_a, &theta_after, &sv.force);
            simulate(&mut before, &declared_model, &theta, &sv, &r);
            simulate(&mut after, &model, &theta_after, &sv, &r);
            Some(Validation { before, after })
        }
        None => None,
    };
    Ok(IdentReport {
        data: record.name,
        declared: args.declared.clone(),
        declared_params,
        found,
        equivalent,
        before,
        after,
        validation,
        not_tried: vec!["backlash", "compliance", "lugre"],
    })
}

pub fn ident_data(args: &DataArgs) -> anyhow::Result<()> {
    let report = identify(args)?;
    let json = serde_json::to_string_pretty(&report)?;
    println!("{json}");
    if let Some(path) = &args.json {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
