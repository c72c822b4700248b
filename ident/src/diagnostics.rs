//! What the residual still holds after the search, by the classical tests of a
//! system-identification engineer (MATLAB's `resid`, Ljung's textbook): whiteness, correlation
//! with the input, parameters stable across the record, lines in its spectrum in time and in
//! position, and dependence on every measured variable. What is significant and large enough
//! to matter is `unexplained`, most important first.
//!
//! Every test allows for the residual's correlation from sample to sample (the filters and the
//! decimation leave some): its variances are scaled by the correlation time, estimated from
//! the first lags of the residual's autocorrelation; a line in a spectrum is judged against the
//! spectrum around it, whatever its colour. The p-values are Bonferroni's over all tests.

use std::collections::BTreeMap;

use hil_rig::effects::EffectKind;
use serde::Serialize;
use serde_json::{Value, json};
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal};

use crate::IdentResult;
use crate::model::{Model, predicted};
use crate::record::Record;
use crate::regression::lstsq;
use crate::signal::{Samples, amplitude_spectrum, range};

/// The family-wise false-alarm rate of all tests together.
pub const ALPHA: f64 = 0.01;
/// What a structure must explain of the residual (its variance) to be worth a user's look.
pub const MIN_SHARE: f64 = 0.02;
/// And of the drive force (rms): below a thousandth of it, a structure matters to no loop, and
/// on a clean record it is the encoder's quantisation seen through the filters (significant,
/// and a large share of a residual that is itself a thousandth of the force).
pub const MIN_FORCE_SHARE: f64 = 0.001;
/// Bins of the binned means: enough to draw a curve, few enough for each mean to be sure.
const BINS: usize = 16;
/// Consecutive windows of the parameter-stability re-fits.
const WINDOWS: usize = 5;
/// Lags of the whiteness and cross-correlation tests.
const LAGS: usize = 25;
/// Lags whose autocorrelation sets the correlation time: the filters' reach in kept samples.
const CORRELATION_LAGS: usize = 3;

/// The variable a structure of the residual is found against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Against {
    Time,
    TimeFrequency,
    Position,
    PositionFrequency,
    Velocity,
    Acceleration,
    Input,
    Load,
}

impl Against {
    pub fn name(self) -> &'static str {
        match self {
            Against::Time => "time",
            Against::TimeFrequency => "time_frequency",
            Against::Position => "position",
            Against::PositionFrequency => "position_frequency",
            Against::Velocity => "velocity",
            Against::Acceleration => "acceleration",
            Against::Input => "input",
            Against::Load => "load",
        }
    }

    /// The variable and its unit as a figure's axis names them.
    pub fn axis(self) -> String {
        let (quantity, unit) = self.quantity();
        let unit = match unit {
            "hz" => "Hz",
            "per_m" => "1/m",
            "m_s" => "m/s",
            "m_s2" => "m/s²",
            "n" => "N",
            other => other,
        };
        format!("{} [{unit}]", quantity.replace('_', " "))
    }

    /// The variable's name with its unit, for a detail's key.
    pub fn quantity(self) -> (&'static str, &'static str) {
        match self {
            Against::Time => ("time", "s"),
            Against::TimeFrequency => ("frequency", "hz"),
            Against::Position => ("position", "m"),
            Against::PositionFrequency => ("spatial_frequency", "per_m"),
            Against::Velocity => ("velocity", "m_s"),
            Against::Acceleration => ("acceleration", "m_s2"),
            Against::Input => ("drive_force", "n"),
            Against::Load => ("load", "n"),
        }
    }
}

/// The test a finding comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Test {
    /// Means of the residual in 16 equal-count bins of the variable, F-test of their spread.
    BinnedMeansF,
    /// The same of the residual times the sign of the velocity: friction that depends on
    /// where the axis is (a rough spot of the guide) or when (warming up) changes sign with
    /// the motion, and its plain means over both directions cancel.
    BinnedFrictionMeansF,
    /// Every coefficient of the model allowed a linear trend over the record, F-test.
    ParameterTrendF,
    /// The highest line of the residual's spectrum against the spectrum around it.
    MaxSpectralLine,
    /// The largest cross-correlation of the residual with the input at lags 0–25.
    CrossCorrelation,
}

impl Test {
    pub fn name(self) -> &'static str {
        match self {
            Test::BinnedMeansF => "binned_means_f",
            Test::BinnedFrictionMeansF => "binned_friction_means_f",
            Test::ParameterTrendF => "parameter_trend_f",
            Test::MaxSpectralLine => "max_spectral_line",
            Test::CrossCorrelation => "cross_correlation",
        }
    }
}

impl Serialize for Against {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl Serialize for Test {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// One test's result: a structure of the residual against a variable.
#[derive(Debug, Clone, Serialize)]
pub struct Finding {
    pub against: Against,
    pub detail: BTreeMap<String, Value>,
    /// The share of the residual's variance the structure accounts for.
    pub share_of_residual: f64,
    pub test: Test,
    /// Bonferroni's p-value over all tests (the test's own times their number, at most 1).
    pub p_value: f64,
}

/// The residual's autocorrelation and its 99 % bound.
#[derive(Debug, Clone, Serialize)]
pub struct Whiteness {
    pub lags: usize,
    /// 2.58/√N: where the autocorrelation of a white residual stays 99 % of the time.
    pub bound: f64,
    pub max_abs_autocorrelation: f64,
    pub at_lag_s: f64,
    /// Ljung–Box over the lags beyond the filters' reach (a processed residual is never white
    /// at the first lags).
    pub ljung_box_p: f64,
    pub white: bool,
}

/// One coefficient re-fitted on consecutive windows of the record.
#[derive(Debug, Clone, Serialize)]
pub struct Stability {
    pub parameter: String,
    pub whole_record: f64,
    pub windows: Vec<Window>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Window {
    pub from_s: f64,
    pub to_s: f64,
    pub value: f64,
    /// Its standard error, with the residual's correlation time.
    pub std_error: f64,
}

/// What the report draws of the diagnostics, each curve with its bound.
#[derive(Debug, Clone, Default)]
pub struct Curves {
    /// Lag [s], autocorrelation.
    pub autocorrelation: Vec<(f64, f64)>,
    pub cross_correlation: Vec<(f64, f64)>,
    pub correlation_bound: f64,
    pub cross_correlation_bound: f64,
    pub binned: Vec<(Against, Vec<Bin>)>,
    pub spectra: Vec<(Against, Vec<Ordinate>)>,
}

/// The residual's mean in one bin of a variable.
#[derive(Debug, Clone, Copy)]
pub struct Bin {
    pub centre: f64,
    pub mean: f64,
    /// The mean of all bins, and how far a bin's mean strays from it 99 % of the time.
    pub grand: f64,
    pub spread: f64,
}

/// One frequency of a residual's spectrum.
#[derive(Debug, Clone, Copy)]
pub struct Ordinate {
    pub frequency: f64,
    pub amplitude: f64,
    /// The local mean power while testing; the amplitude a line must pass once drawn.
    pub level: f64,
}

/// The diagnostics of the final residual.
#[derive(Debug, Clone, Serialize)]
pub struct Diagnostics {
    pub residual_rms_n: f64,
    pub samples: usize,
    /// Samples over which the residual stays correlated (1: none), as the tests allow for.
    pub correlation_time_samples: f64,
    pub whiteness: Whiteness,
    /// Every test, significant or not.
    pub tests: Vec<Finding>,
    pub stability: Vec<Stability>,
    #[serde(skip)]
    pub curves: Curves,
}

impl Diagnostics {
    /// What is significant and matters, most important first: at most one finding per
    /// variable (its largest), with Bonferroni's p below [`ALPHA`], at least [`MIN_SHARE`] of
    /// the residual and [`MIN_FORCE_SHARE`] of the drive force (rms, `force_rms_n`).
    pub fn unexplained(&self, force_rms_n: f64) -> Vec<Finding> {
        let mut best: BTreeMap<Against, &Finding> = BTreeMap::new();
        for f in &self.tests {
            let force_share = (f.share_of_residual).sqrt() * self.residual_rms_n / force_rms_n;
            if f.p_value < ALPHA
                && f.share_of_residual >= MIN_SHARE
                && force_share >= MIN_FORCE_SHARE
            {
                let entry = best.entry(f.against).or_insert(f);
                if f.share_of_residual > entry.share_of_residual {
                    *entry = f;
                }
            }
        }
        let mut out: Vec<Finding> = best.into_values().cloned().collect();
        out.sort_by(|a, b| b.share_of_residual.total_cmp(&a.share_of_residual));
        out
    }
}

/// The measured variables at the kept samples, beside the residual.
struct Variables {
    residual: Vec<f64>,
    force: Vec<f64>,
    columns: Vec<Vec<f64>>,
    names: Vec<String>,
    by: Vec<(Against, Vec<f64>)>,
    t: Vec<f64>,
    q: Vec<f64>,
    drive: Vec<f64>,
    /// Kept samples' spacing in time [s] (the decimated sample time).
    spacing_s: f64,
}

/// Runs every test on the residual `model` (fitted on `s`, coefficients `theta`) leaves.
pub fn diagnose(model: &Model, theta: &[f64], s: &Samples, r: &Record) -> IdentResult<Diagnostics> {
    let (_, columns) = model.columns(s)?;
    let names = model.qualified_names();
    let residual: Vec<f64> = (0..s.force.len())
        .map(|i| s.force[i] - predicted(&columns, theta, i))
        .collect();
    let drive = s.column(|k| r.force[k.saturating_sub(s.delay)]);
    let mut by = vec![
        (Against::Time, s.t.clone()),
        (Against::Position, s.q.clone()),
        (Against::Velocity, s.qd.clone()),
        (Against::Acceleration, s.column(|k| s.full_qdd[k])),
        (Against::Input, drive.clone()),
    ];
    if let Some(load) = &s.full_load {
        by.push((Against::Load, s.column(|k| load[k])));
    }
    let spacing_s =
        s.t.windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 0.0)
            .fold(f64::INFINITY, f64::min);
    let v = Variables {
        residual,
        force: s.force.clone(),
        columns,
        names,
        by,
        t: s.t.clone(),
        q: s.q.clone(),
        drive,
        spacing_s: if spacing_s.is_finite() {
            spacing_s
        } else {
            s.dt_s
        },
    };
    let n = v.residual.len();
    let acf = autocorrelation(&v.residual, LAGS);
    let tau = correlation_time(&acf);
    let mut tests: Vec<Finding> = Vec::new();
    let mut curves = Curves::default();
    for (against, x) in &v.by {
        let (mut finding, bins) = binned_means(*against, x, &v.residual, tau);
        if *against == Against::Load
            && let Some(f) = finding.as_mut()
            && let Some(factor) = load_gain_factor(&v, x)
        {
            f.detail
                .insert("load_gain_factor".to_string(), json!(factor));
        }
        tests.extend(finding);
        curves.binned.push((*against, bins));
    }
    let friction: Vec<f64> = v
        .residual
        .iter()
        .zip(&s.qd)
        .map(|(r, v)| r * v.signum())
        .collect();
    for against in [Against::Position, Against::Time] {
        let x = if against == Against::Position {
            &v.q
        } else {
            &v.t
        };
        let (finding, _) = binned_means(against, x, &friction, tau);
        tests.extend(finding.map(|f| Finding {
            test: Test::BinnedFrictionMeansF,
            ..f
        }));
    }
    tests.extend(parameter_trend(&v, tau));
    let extents = s.extents();
    let mut spectra = Vec::new();
    for (against, x, effect) in [
        (
            Against::TimeFrequency,
            &v.t,
            EffectKind::PeriodicDisturbance,
        ),
        (Against::PositionFrequency, &v.q, EffectKind::PositionRipple),
    ] {
        let Some(dims) = effect.shape_ranges(&extents) else {
            continue;
        };
        let band = match against {
            Against::PositionFrequency => (1.0 / dims[0].hi, 1.0 / dims[0].lo),
            _ => (dims[0].lo, dims[0].hi),
        };
        let motion = (against == Against::TimeFrequency).then_some((&v.q[..], &s.qd[..]));
        if let Some((finding, spectrum, independent)) =
            spectral_line(against, x, &v.residual, band, motion)
        {
            tests.push(finding);
            spectra.push((against, spectrum, independent));
        }
    }
    let (finding, xcorr, xbound) = cross_correlation(&v, tau);
    tests.extend(finding);
    curves.cross_correlation = xcorr;
    curves.cross_correlation_bound = xbound;
    let whiteness = whiteness(&acf, n, v.spacing_s);
    curves.correlation_bound = whiteness.bound;
    curves.autocorrelation = acf
        .iter()
        .enumerate()
        .map(|(k, a)| (k as f64 * v.spacing_s, *a))
        .collect();
    let m = tests.len().max(1) as f64;
    for t in &mut tests {
        t.p_value = (t.p_value * m).min(1.0);
    }
    // The amplitude a line must pass: its local mean power times the ratio whose Bonferroni
    // p-value is ALPHA, P(max of M exponentials > z) = ALPHA / m.
    for (against, spectrum, independent) in spectra {
        let z = -(-((-ALPHA / m).ln_1p() / independent).exp_m1()).ln();
        let curve = spectrum
            .into_iter()
            .map(|o| Ordinate {
                level: (2.0 * z * o.level).sqrt(),
                ..o
            })
            .collect();
        curves.spectra.push((against, curve));
    }
    Ok(Diagnostics {
        residual_rms_n: rms(&v.residual),
        samples: n,
        correlation_time_samples: tau,
        whiteness,
        tests,
        stability: stability(&v, tau),
        curves,
    })
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

/// The sample autocorrelation at lags 0..=`lags`.
pub(crate) fn autocorrelation(x: &[f64], lags: usize) -> Vec<f64> {
    let m = mean(x);
    let d: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum();
    (0..=lags)
        .map(|k| {
            if k >= d.len() || c0 <= 0.0 {
                return 0.0;
            }
            d[k..].iter().zip(&d).map(|(a, b)| a * b).sum::<f64>() / c0
        })
        .collect()
}

/// The integrated correlation time over the filters' reach, `1 + 2 Σ ρ(k)` for k = 1–3, at
/// least one sample: how many samples the residual's variance of a mean is worth one of.
pub(crate) fn correlation_time(acf: &[f64]) -> f64 {
    (1.0 + 2.0 * acf.iter().skip(1).take(CORRELATION_LAGS).sum::<f64>()).max(1.0)
}

/// P(F > f) of an F distribution with `d1`, `d2` degrees of freedom.
pub(crate) fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    if !(f.is_finite() && d1 > 0.0 && d2 > 0.0) {
        return 1.0;
    }
    FisherSnedecor::new(d1, d2).map_or(1.0, |d| d.sf(f.max(0.0)))
}

fn chi2_sf(x: f64, k: f64) -> f64 {
    ChiSquared::new(k).map_or(1.0, |d| d.sf(x.max(0.0)))
}

/// P(max of `m` independent |N(0,1)| > z).
fn max_normal_sf(z: f64, m: f64) -> f64 {
    let single = 2.0 * Normal::standard().sf(z.abs());
    -(m * (-single).ln_1p()).exp_m1()
}

/// P(max of `m` independent Exp(1) > z): the highest of `m` periodogram ordinates.
pub(crate) fn max_exponential_sf(z: f64, m: f64) -> f64 {
    -(m * (-(-z).exp()).ln_1p()).exp_m1()
}

/// The share of `y`'s variance that is a function of the motion's state: the means of `y` in
/// 8 × 8 cells (equal-count bins of position, and of velocity within each).
pub(crate) fn share_by_state(q: &[f64], qd: &[f64], y: &[f64]) -> f64 {
    const PER_AXIS: usize = 8;
    let n = y.len();
    if n < 4 * PER_AXIS * PER_AXIS {
        return 0.0;
    }
    let grand = mean(y);
    let total: f64 = y.iter().map(|v| (v - grand).powi(2)).sum();
    let mut by_position: Vec<usize> = (0..n).collect();
    by_position.sort_by(|a, b| q[*a].total_cmp(&q[*b]));
    let mut between = 0.0;
    for a in 0..PER_AXIS {
        let mut slab = by_position[a * n / PER_AXIS..(a + 1) * n / PER_AXIS].to_vec();
        slab.sort_by(|i, j| qd[*i].total_cmp(&qd[*j]));
        let m = slab.len();
        for b in 0..PER_AXIS {
            let cell = &slab[b * m / PER_AXIS..(b + 1) * m / PER_AXIS];
            let count = cell.len() as f64;
            let cell_mean = cell.iter().map(|&i| y[i]).sum::<f64>() / count.max(1.0);
            between += count * (cell_mean - grand).powi(2);
        }
    }
    between / total.max(1e-300)
}

/// The factor the load's gain wants: the force balanced holds the load as given, so the
/// model with the load as one more regressor, of coefficient `c`, says the true load is
/// `(1 − c)` times it (−1: its sign is wrong).
fn load_gain_factor(v: &Variables, load: &[f64]) -> Option<f64> {
    let all: Vec<usize> = (0..load.len()).collect();
    let mut columns = v.columns.clone();
    columns.push(load.to_vec());
    lstsq(&columns, &v.force, &all).map(|fit| 1.0 - fit.theta[v.columns.len()])
}

/// The share of `y`'s variance that is a function of `x`: the means of 16 equal-count bins.
pub(crate) fn share_by(x: &[f64], y: &[f64]) -> f64 {
    binned_means(Against::Load, x, y, 1.0)
        .0
        .map_or(0.0, |f| f.share_of_residual)
}

/// Equal-count bins of `x`: the residual's mean in each, and the F-test of their spread.
fn binned_means(
    against: Against,
    x: &[f64],
    residual: &[f64],
    tau: f64,
) -> (Option<Finding>, Vec<Bin>) {
    let n = x.len();
    if n < 4 * BINS || range(x) <= 0.0 {
        return (None, Vec::new());
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|a, b| x[*a].total_cmp(&x[*b]));
    let grand = mean(residual);
    let total: f64 = residual.iter().map(|r| (r - grand).powi(2)).sum();
    let sigma2 = total / (n - 1) as f64;
    let z99 = 2.576;
    let mut between = 0.0;
    let mut bins = Vec::with_capacity(BINS);
    for b in 0..BINS {
        let members = &order[b * n / BINS..(b + 1) * n / BINS];
        let count = members.len() as f64;
        let centre = members.iter().map(|&i| x[i]).sum::<f64>() / count;
        let m = members.iter().map(|&i| residual[i]).sum::<f64>() / count;
        between += count * (m - grand).powi(2);
        bins.push(Bin {
            centre,
            mean: m,
            grand,
            spread: z99 * (sigma2 * tau / count).sqrt(),
        });
    }
    let within = (total - between).max(1e-300);
    let d1 = (BINS - 1) as f64;
    let d2 = n as f64 / tau - BINS as f64;
    let f = (between / d1) / (within / (n - BINS) as f64) / tau;
    let Some(peak) = bins
        .iter()
        .max_by(|a, b| (a.mean - grand).abs().total_cmp(&(b.mean - grand).abs()))
        .copied()
    else {
        return (None, bins);
    };
    let (quantity, unit) = against.quantity();
    let mut detail = BTreeMap::new();
    detail.insert(format!("peak_at_{quantity}_{unit}"), json!(peak.centre));
    detail.insert("peak_mean_n".to_string(), json!(peak.mean - grand));
    let finding = Finding {
        against,
        detail,
        share_of_residual: between / total.max(1e-300),
        test: Test::BinnedMeansF,
        p_value: f_sf(f, d1, d2),
    };
    (Some(finding), bins)
}

/// Each of the model's coefficients allowed a linear trend in time: the F-test of the trends
/// together, and the coefficient whose trend explains most.
fn parameter_trend(v: &Variables, tau: f64) -> Option<Finding> {
    let n = v.residual.len();
    let t0 = mean(&v.t);
    let span = range(&v.t).max(1e-12);
    let trend = |c: &[f64]| -> Vec<f64> {
        c.iter()
            .zip(&v.t)
            .map(|(c, t)| c * (t - t0) / span)
            .collect()
    };
    let all: Vec<usize> = (0..n).collect();
    let y = &v.force;
    // The residual is what the model's least squares leaves: the model with trends beside it
    // is the nested test of drifting coefficients.
    let rss0: f64 = v.residual.iter().map(|r| r * r).sum();
    let mut with = v.columns.clone();
    with.extend(v.columns.iter().map(|c| trend(c)));
    let both = lstsq(&with, y, &all)?;
    let p = v.columns.len();
    let d2 = n as f64 / tau - (2 * p) as f64;
    let f = ((rss0 - both.rss).max(0.0) / p as f64) / (both.rss / (n - 2 * p) as f64) / tau;
    let one = |j: usize| -> Option<(f64, f64)> {
        let mut cols = v.columns.clone();
        cols.push(trend(&v.columns[j]));
        let fit = lstsq(&cols, y, &all)?;
        Some((fit.rss, fit.theta[p]))
    };
    let (j, (_, slope)) = (0..p)
        .filter_map(|j| one(j).map(|o| (j, o)))
        .min_by(|a, b| a.1.0.total_cmp(&b.1.0))?;
    let theta = lstsq(&v.columns, y, &all)?.theta;
    let half = 0.5 * span;
    let per_s = slope / span;
    let mut detail = BTreeMap::new();
    detail.insert("parameter".to_string(), json!(v.names[j]));
    detail.insert("trend_per_s".to_string(), json!(per_s));
    detail.insert("at_start".to_string(), json!(theta[j] - per_s * half));
    detail.insert("at_end".to_string(), json!(theta[j] + per_s * half));
    Some(Finding {
        against: Against::Time,
        detail,
        share_of_residual: (rss0 - both.rss).max(0.0) / rss0.max(1e-300),
        test: Test::ParameterTrendF,
        p_value: f_sf(f, p as f64, d2),
    })
}

/// The highest line of the residual's spectrum against `x` within `band`, judged against the
/// spectrum around it (the median of its neighbours: a coloured residual raises both): under
/// no line the ratio of a periodogram ordinate to its local mean is exponential, and the
/// highest of the band's independent frequencies is tested. In time, with `motion` (position
/// and velocity), a line that is half a function of the motion's state is passed over: a
/// motion-dependent effect under a periodic reference puts lines at the motion's harmonics,
/// and the binned means against position and velocity are the tests that place it. The
/// spectrum with its local mean power, and the number of independent frequencies.
fn spectral_line(
    against: Against,
    x: &[f64],
    residual: &[f64],
    (lo, hi): (f64, f64),
    motion: Option<(&[f64], &[f64])>,
) -> Option<(Finding, Vec<Ordinate>, f64)> {
    let span = range(x);
    if span <= 0.0 || lo >= hi {
        return None;
    }
    let width = 1.0 / span;
    let per_width = 4;
    let n = (((hi - lo) / width) as usize * per_width).clamp(8, 200_000);
    let step = (hi - lo) / (n - 1) as f64;
    let amplitude = amplitude_spectrum(x, residual, lo, step, n);
    let samples = residual.len() as f64;
    // The variance a sinusoid of amplitude a takes from the residual: a²/2 per sample.
    let power: Vec<f64> = amplitude.iter().map(|a| 0.5 * a * a).collect();
    let total = residual.iter().map(|r| r * r).sum::<f64>() / samples;
    // Wide enough that the median is sure (±64 widths gave twice the false alarms its p-value
    // promised), narrow enough to follow the colour the filters give.
    let reach = 256 * per_width;
    let gap = 3 * per_width;
    let local: Vec<f64> = (0..n)
        .map(|i| {
            let mut around: Vec<f64> = (i.saturating_sub(reach)..(i + reach + 1).min(n))
                .filter(|j| j.abs_diff(i) > gap)
                .map(|j| power[j])
                .collect();
            if around.is_empty() {
                return 0.0;
            }
            let middle = around.len() / 2;
            let (_, median, _) = around.select_nth_unstable_by(middle, f64::total_cmp);
            // The median of an exponential is ln 2 times its mean.
            *median / std::f64::consts::LN_2
        })
        .collect();
    // The highest ordinate of a spectrum sampled four times per line width is that of about
    // 2.5 times as many independent frequencies as the band holds (white noise, 300 draws; the
    // test below checks the calibration): three, to err on the side of no false alarm.
    let independent = (3.0 * (hi - lo) / width).max(1.0);
    let ratio = |i: usize| power[i] / local[i].max(1e-300);
    let mut peaks: Vec<usize> = (0..n)
        .filter(|&i| {
            (i == 0 || power[i] >= power[i - 1]) && (i + 1 == n || power[i] >= power[i + 1])
        })
        .collect();
    peaks.sort_by(|a, b| ratio(*b).total_cmp(&ratio(*a)));
    let of_the_motion = |i: usize| -> bool {
        let Some((q, qd)) = motion else {
            return false;
        };
        let w = std::f64::consts::TAU * (lo + step * i as f64);
        let columns = vec![
            x.iter().map(|x| (w * x).sin()).collect::<Vec<f64>>(),
            x.iter().map(|x| (w * x).cos()).collect::<Vec<f64>>(),
        ];
        let all: Vec<usize> = (0..x.len()).collect();
        lstsq(&columns, residual, &all).is_some_and(|fit| {
            let line: Vec<f64> = (0..x.len())
                .map(|k| predicted(&columns, &fit.theta, k))
                .collect();
            share_by_state(q, qd, &line) > 0.5
        })
    };
    let passed_over = peaks
        .iter()
        .take(8)
        .take_while(|&&i| of_the_motion(i))
        .count();
    let peak = *peaks.get(passed_over)?;
    let ratio = ratio(peak);
    let frequency = lo + step * peak as f64;
    let (quantity, unit) = against.quantity();
    let mut detail = BTreeMap::new();
    if passed_over > 0 {
        detail.insert("motion_lines_passed_over".to_string(), json!(passed_over));
    }
    detail.insert(format!("{quantity}_{unit}"), json!(frequency));
    if against == Against::PositionFrequency {
        detail.insert("period_m".to_string(), json!(1.0 / frequency));
    }
    detail.insert("amplitude_n".to_string(), json!(amplitude[peak]));
    let finding = Finding {
        against,
        detail,
        share_of_residual: (power[peak] / total.max(1e-300)).min(1.0),
        test: Test::MaxSpectralLine,
        p_value: max_exponential_sf(ratio, independent),
    };
    let curve = (0..n)
        .map(|i| Ordinate {
            frequency: lo + step * i as f64,
            amplitude: amplitude[i],
            level: local[i],
        })
        .collect();
    Some((finding, curve, independent))
}

/// The residual's cross-correlation with the drive force at lags 0..=25 (the force leading),
/// its bound for a residual with the correlation time `tau`, and the test of its largest.
fn cross_correlation(v: &Variables, tau: f64) -> (Option<Finding>, Vec<(f64, f64)>, f64) {
    let n = v.residual.len();
    let (mr, mu) = (mean(&v.residual), mean(&v.drive));
    let r: Vec<f64> = v.residual.iter().map(|x| x - mr).collect();
    let u: Vec<f64> = v.drive.iter().map(|x| x - mu).collect();
    let norm = (r.iter().map(|x| x * x).sum::<f64>() * u.iter().map(|x| x * x).sum::<f64>()).sqrt();
    if norm <= 0.0 || n <= LAGS {
        return (None, Vec::new(), 0.0);
    }
    let rho: Vec<f64> = (0..=LAGS)
        .map(|k| r[k..].iter().zip(&u).map(|(a, b)| a * b).sum::<f64>() / norm)
        .collect();
    let scale = (n as f64 / tau).sqrt();
    let (lag, peak) = rho
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap_or_default();
    let mut detail = BTreeMap::new();
    detail.insert("lag_s".to_string(), json!(lag as f64 * v.spacing_s));
    detail.insert("correlation".to_string(), json!(peak));
    let finding = Finding {
        against: Against::Input,
        detail,
        share_of_residual: peak * peak,
        test: Test::CrossCorrelation,
        p_value: max_normal_sf(peak * scale, (LAGS + 1) as f64),
    };
    let curve = rho
        .iter()
        .enumerate()
        .map(|(k, c)| (k as f64 * v.spacing_s, *c))
        .collect();
    (Some(finding), curve, 2.576 / scale)
}

/// The autocorrelation against its 99 % bound; Ljung–Box over the lags beyond the filters'
/// reach.
fn whiteness(acf: &[f64], n: usize, spacing_s: f64) -> Whiteness {
    let bound = 2.576 / (n as f64).sqrt();
    let (lag, max) = acf
        .iter()
        .enumerate()
        .skip(1)
        .map(|(k, a)| (k, a.abs()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or_default();
    let nf = n as f64;
    let beyond = acf.iter().enumerate().skip(CORRELATION_LAGS + 1);
    let q: f64 = nf
        * (nf + 2.0)
        * beyond
            .clone()
            .map(|(k, a)| a * a / (nf - k as f64))
            .sum::<f64>();
    let dof = beyond.count() as f64;
    let ljung_box_p = chi2_sf(q, dof);
    Whiteness {
        lags: acf.len().saturating_sub(1),
        bound,
        max_abs_autocorrelation: max,
        at_lag_s: lag as f64 * spacing_s,
        ljung_box_p,
        white: ljung_box_p >= ALPHA,
    }
}

/// Every coefficient re-fitted on consecutive windows of equal length in samples.
fn stability(v: &Variables, tau: f64) -> Vec<Stability> {
    let n = v.residual.len();
    let y = &v.force;
    let all: Vec<usize> = (0..n).collect();
    let Some(whole) = lstsq(&v.columns, y, &all) else {
        return Vec::new();
    };
    let fits: Vec<(f64, f64, Vec<f64>, Vec<f64>)> = (0..WINDOWS)
        .filter_map(|w| {
            let rows: Vec<usize> = (w * n / WINDOWS..(w + 1) * n / WINDOWS).collect();
            let fit = lstsq(&v.columns, y, &rows)?;
            let errors = standard_errors(&v.columns, &rows, fit.rss, tau)?;
            Some((v.t[rows[0]], v.t[rows[rows.len() - 1]], fit.theta, errors))
        })
        .collect();
    v.names
        .iter()
        .enumerate()
        .map(|(j, name)| Stability {
            parameter: name.clone(),
            whole_record: whole.theta[j],
            windows: fits
                .iter()
                .map(|(from, to, theta, errors)| Window {
                    from_s: *from,
                    to_s: *to,
                    value: theta[j],
                    std_error: errors[j],
                })
                .collect(),
        })
        .collect()
}

/// Standard errors of least squares on `rows`: √(σ² τ diag (XᵀX)⁻¹).
fn standard_errors(columns: &[Vec<f64>], rows: &[usize], rss: f64, tau: f64) -> Option<Vec<f64>> {
    let p = columns.len();
    let dof = rows.len().checked_sub(p).filter(|d| *d > 0)? as f64;
    let sigma2 = rss / dof * tau;
    let gram = hil_control::Mat::from_fn(p, p, |a, b| {
        rows.iter().map(|&i| columns[a][i] * columns[b][i]).sum()
    });
    let inverse = gram.try_inverse()?;
    Some(
        (0..p)
            .map(|j| (sigma2 * inverse[(j, j)]).max(0.0).sqrt())
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` draws uniform in [−0.5, 0.5) from a xorshift generator.
    fn uniform(state: &mut u64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                *state ^= *state << 13;
                *state ^= *state >> 7;
                *state ^= *state << 17;
                (*state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    /// `scipy.stats.f.sf` and `chi2.sf`.
    #[test]
    fn distribution_tails_are_scipys() {
        for (got, want) in [
            (f_sf(2.5, 15.0, 300.0), 0.0017160218805766173),
            (f_sf(1.1, 3.0, 40.5), 0.36022999218660634),
            (f_sf(30.0, 2.0, 1000.0), 2.2236547964886953e-13),
            (chi2_sf(30.0, 21.0), 0.09198800722379412),
        ] {
            assert!(
                (got - want).abs() < 1e-9 * want.max(1e-300) + 1e-15,
                "{got} vs {want}"
            );
        }
        // The highest of m exponentials: 1 − (1 − e^−z)^m, exact where it is not small.
        let (z, m) = (3.0_f64, 20.0);
        let exact = 1.0 - (1.0 - (-z).exp()).powf(m);
        assert!((max_exponential_sf(z, m) - exact).abs() < 1e-14);
        // And accurate where it is: m e^−z to first order.
        let far = max_exponential_sf(60.0, 1000.0);
        assert!(
            (far / (1000.0 * (-60.0_f64).exp()) - 1.0).abs() < 1e-9,
            "{far}"
        );
    }

    /// numpy: Σ (x_t − x̄)(x_t+k − x̄) / Σ (x_t − x̄)².
    #[test]
    fn autocorrelation_is_numpys() {
        let x: Vec<f64> = (0..64)
            .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.5 + 0.3 * (i as f64 * 0.37).sin())
            .collect();
        let acf = autocorrelation(&x, 3);
        for (got, want) in acf.iter().zip([
            1.0,
            -0.013988060557272555,
            0.23925976334059074,
            0.1107730973155528,
        ]) {
            assert!((got - want).abs() < 1e-12, "{acf:?}");
        }
        assert_eq!(correlation_time(&[1.0, -0.4, -0.1, 0.0]), 1.0);
        assert!((correlation_time(&acf) - (1.0 + 2.0 * (acf[1] + acf[2] + acf[3]))).abs() < 1e-12);
    }

    /// With an uncorrelated residual the binned means' test is the one-way analysis of variance
    /// of the 16 bins: `scipy.stats.f_oneway` of the same groups.
    #[test]
    fn binned_means_are_scipys_one_way_anova() {
        let n = 160;
        let key: Vec<f64> = (0..n).map(|i| ((i * 37) % n) as f64).collect();
        let residual: Vec<f64> = (0..n)
            .map(|j| ((j * 7919) % 101) as f64 / 101.0 - 0.5 + 0.2 * (key[j] / 25.0).sin())
            .collect();
        let (finding, bins) = binned_means(Against::Velocity, &key, &residual, 1.0);
        let finding = finding.expect("a test");
        assert_eq!(bins.len(), BINS);
        assert!(
            (finding.p_value - 0.007032943691325147).abs() < 1e-10,
            "{finding:?}"
        );
        assert!((finding.share_of_residual - 0.19022016802045064).abs() < 1e-12);
        // Correlated samples are worth fewer: the same spread is less significant.
        let (correlated, _) = binned_means(Against::Velocity, &key, &residual, 3.0);
        assert!(correlated.expect("a test").p_value > 0.3);
    }

    /// A sinusoid in noise is the highest line at its frequency and significant; noise alone
    /// is not.
    #[test]
    fn a_line_is_found_at_its_frequency_and_noise_has_none() {
        let n = 3000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let noise = uniform(&mut 0x9E37_79B9_7F4A_7C15_u64, n);
        let band = (0.2, 40.0);
        let (quiet, _, independent) =
            spectral_line(Against::TimeFrequency, &t, &noise, band, None).expect("a spectrum");
        assert!(quiet.p_value > 0.01, "{quiet:?}");
        assert!((independent - 3.0 * 39.8 * 29.99).abs() < 1.0);
        let with_line: Vec<f64> = t
            .iter()
            .zip(&noise)
            .map(|(t, e)| e + 0.1 * (std::f64::consts::TAU * 7.3 * t + 0.4).sin())
            .collect();
        let (line, _, _) =
            spectral_line(Against::TimeFrequency, &t, &with_line, band, None).expect("a spectrum");
        let frequency = line.detail["frequency_hz"].as_f64().expect("frequency");
        assert!((frequency - 7.3).abs() < 0.01, "{line:?}");
        assert!(line.p_value < 1e-6, "{line:?}");
        // 0.1²/2 of a variance of 1/12 + 0.1²/2.
        assert!((line.share_of_residual - 0.005 / (1.0 / 12.0 + 0.005)).abs() < 0.01);
    }

    /// On white noise the highest line's p-value is uniform: about 5 % of draws below 0.05.
    #[test]
    fn the_highest_line_of_noise_is_a_false_alarm_as_often_as_its_p_value_says() {
        let n = 1000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let mut state = 0x2545_F491_4F6C_DD1D_u64;
        let draws = 200;
        let alarms = (0..draws)
            .filter(|_| {
                let noise = uniform(&mut state, n);
                let (line, _, _) =
                    spectral_line(Against::TimeFrequency, &t, &noise, (0.2, 20.0), None)
                        .expect("a spectrum");
                line.p_value < 0.05
            })
            .count();
        assert!((2..=20).contains(&alarms), "{alarms} of {draws}");
    }

    /// A force that is a function of position and velocity is found so; one periodic in time
    /// at a frequency the motion does not have averages out.
    #[test]
    fn the_state_explains_a_function_of_it_and_not_an_incommensurate_line() {
        let n = 4000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let q: Vec<f64> = t.iter().map(|t| (0.5 * t).sin()).collect();
        let qd: Vec<f64> = t.iter().map(|t| 0.5 * (0.5 * t).cos()).collect();
        let of_state: Vec<f64> = q.iter().zip(&qd).map(|(q, v)| q * q + v.signum()).collect();
        assert!(share_by_state(&q, &qd, &of_state) > 0.9);
        let line: Vec<f64> = t
            .iter()
            .map(|t| (std::f64::consts::TAU * 7.3 * t).sin())
            .collect();
        assert!(share_by_state(&q, &qd, &line) < 0.1);
    }
}
