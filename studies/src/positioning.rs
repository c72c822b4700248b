//! The friction compensation study of the positioning rig (seed 001): every scheme on tracks
//! I and II and the force step, robustness to the rig's inertia and stiffness, the LTR check
//! at the plant input, the break-away torque adaptation, and the paper's conclusions checked
//! against what the simulation gives.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hil_control::{bode, margin};
use hil_controllers::ControllerConfig;
use hil_controllers::lqg::{Gains, LqgDesign, Scheme, loops_at_input};
use hil_drive_link::DriveConfig;
use hil_figures::RGBColor;
use hil_plan::LoopConfig;
use hil_plan::settings::LoopSettings;
use hil_rig::RigConfig;
use hil_rig::positioning::{PositioningRig, RATE_HZ};
use hil_scenarios::{ForceStepConfig, ScenarioConfig, TrackConfig};
use serde::Serialize;

use crate::{StudyOptions, StudyResult, Trace, Written, trace};
use hil_figures::{Line, PALETTE, draw, sampled};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Track {
    #[serde(rename = "I")]
    One,
    #[serde(rename = "II")]
    Two,
    #[serde(rename = "force_step")]
    ForceStep,
}

impl Track {
    const ALL: [Track; 3] = [Track::One, Track::Two, Track::ForceStep];

    fn label(self) -> &'static str {
        match self {
            Track::One => "I",
            Track::Two => "II",
            Track::ForceStep => "force_step",
        }
    }

    fn scenario(self) -> ScenarioConfig {
        let track = TrackConfig::default();
        match self {
            Track::One => ScenarioConfig::Track1(track),
            Track::Two => ScenarioConfig::Track2(track),
            Track::ForceStep => ScenarioConfig::ForceStep(ForceStepConfig::default()),
        }
    }
}

/// How a run ended, judged on the standstill at its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Stable,
    LimitCycle,
    Unstable,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub scheme: &'static str,
    pub track: &'static str,
    /// Largest |reference − encoder position| over the run [m].
    pub peak_error_m: f64,
    pub peak_time_s: f64,
    /// From the peak to the error's first zero crossing; `null` if it never returns.
    pub fall_time_s: Option<f64>,
    /// Force step: from the step until the error last exceeds 20 % of its peak.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decay_time_s: Option<f64>,
    /// Integral of |error| over the run [m·s]: for the force step, size and speed of the
    /// rejection in one number.
    pub iae_m_s: f64,
    pub rms_error_m: f64,
    /// Share of ticks with the amplifier input at its bound.
    pub saturated_share: f64,
    pub stable: bool,
    pub outcome: Outcome,
    /// The measure behind `outcome`: peak-to-peak error over the final standstill window,
    /// and the number of times it crossed its mean there.
    pub window_ptp_m: f64,
    pub window_crossings: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct RobustnessResult {
    pub scheme: &'static str,
    pub variation: String,
    pub load_inertia_scale: f64,
    pub stiffness_scale: f64,
    pub residual_gain: f64,
    pub outcome: Outcome,
    pub peak_error_m: f64,
    pub window_ptp_m: f64,
    pub window_crossings: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct LoopMargins {
    pub gain_margin_db: f64,
    pub phase_margin_deg: f64,
    pub crossover_rad_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LtrResult {
    pub scheme: &'static str,
    pub lqr: LoopMargins,
    pub lqg: LoopMargins,
    /// Largest magnitude difference between the two loops within a factor 3 of the LQR's
    /// crossover [dB]: how far the loop transfer is recovered where robustness is decided.
    pub max_deviation_near_crossover_db: f64,
}

/// A scheme's design: its closed-loop poles as natural frequencies [Hz] and damping.
#[derive(Debug, Clone, Serialize)]
pub struct DesignResult {
    pub scheme: &'static str,
    pub regulator_poles: Vec<(f64, f64)>,
    pub observer_poles: Vec<(f64, f64)>,
    pub kd_v_per_nm: f64,
    pub residual_filter: [f64; 2],
}

fn natural(poles: &[hil_control::Complex<f64>], dt: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = poles
        .iter()
        .map(|z| {
            let s = z.ln() / dt;
            (s.norm() / std::f64::consts::TAU, -s.re / s.norm())
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

#[derive(Debug, Clone, Serialize)]
pub struct AdaptationResult {
    pub scheme: &'static str,
    pub repeats: u32,
    pub initial_ms_plus_nm: f64,
    pub initial_ms_minus_nm: f64,
    pub learned_ms_plus_nm: f64,
    pub learned_ms_minus_nm: f64,
    /// The rig's break-away (Stribeck peak) and Coulomb levels, for comparison.
    pub plant_breakaway_plus_nm: f64,
    pub plant_breakaway_minus_nm: f64,
    pub plant_coulomb_plus_nm: f64,
    pub plant_coulomb_minus_nm: f64,
    /// Change over the last batch of repetitions, relative to the learned value.
    pub last_batch_change_plus: f64,
    pub last_batch_change_minus: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Conclusion {
    pub claim: &'static str,
    pub holds: bool,
    pub evidence: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub rig: &'static str,
    pub rate_hz: f64,
    pub designs: Vec<DesignResult>,
    pub runs: Vec<RunResult>,
    pub robustness: Vec<RobustnessResult>,
    pub ltr: Vec<LtrResult>,
    pub adaptation: Vec<AdaptationResult>,
    /// Fig. 22: the disturbance observer two times slower.
    pub slower_observer: Vec<RunResult>,
    pub slower_observer_disturbance_noise_nm: f64,
    /// §2.1's trade-off: the integral weight against force rejection, noise and robustness.
    pub integral_sweep: Vec<IntegralWeight>,
    pub conclusions: Vec<Conclusion>,
}

#[derive(Debug, Clone, Serialize)]
pub struct IntegralWeight {
    pub integral_sd_m_s: f64,
    pub force_step_decay_s: Option<f64>,
    pub force_step_peak_m: f64,
    pub force_step_iae_m_s: f64,
    /// Standard deviation of the command over the final standstill of track II [V].
    pub standstill_command_sd_v: f64,
    /// The worst outcome over the ±20 % inertia and stiffness variations.
    pub worst_variation: Outcome,
    pub default: bool,
}

/// Standstill at the end of a track, where limit cycles and instability show: the tracks'
/// default, so that `hil up --scenario track2` runs exactly what the experiment runs [s].
fn settle_s() -> f64 {
    TrackConfig::default().settle_s
}
/// The learning phase of the break-away adaptation: batches of track II runs, until a batch
/// changes the torques by less than this share.
const LEARNING_BATCH: u32 = 20;
const MAX_LEARNING_REPEATS: u32 = 600;
const LEARNED_WITHIN: f64 = 0.005;
const HISTORY_DECIMATION: usize = 100;

fn config(
    scheme: Scheme,
    design: &LqgDesign,
    rig: &PositioningRig,
    scenario: ScenarioConfig,
) -> LoopConfig {
    LoopConfig {
        settings: LoopSettings {
            rate_hz: RATE_HZ,
            ..LoopSettings::default()
        },
        rig: RigConfig::EmpsLqg(rig.clone()),
        controller: ControllerConfig::of_scheme(scheme, design.clone()),
        scenario,
        drive: None::<DriveConfig>,
        plant: None,
        simulated_drive: None,
        hosts: None,
        schedule: Default::default(),
    }
}

/// The rig with its load inertia and coupling stiffness off the nominal values the
/// controllers are designed with.
fn varied(rig: &PositioningRig, inertia_scale: f64, stiffness_scale: f64) -> PositioningRig {
    let mut varied = rig.clone();
    varied.simulated.load_inertia_scale = inertia_scale;
    varied.simulated.stiffness_scale = stiffness_scale;
    varied
}

fn position_error(t: &Trace) -> Vec<f64> {
    t.reference("position_m")
        .iter()
        .zip(t.sensor("position_m"))
        .map(|(r, y)| r - y)
        .collect()
}

fn judge(t: &Trace, error: &[f64], step_m: f64) -> (Outcome, f64, usize) {
    let window = ((settle_s() * 0.75) / t.dt_s) as usize;
    let tail = &error[error.len().saturating_sub(window)..];
    let finite = error.iter().all(|e| e.is_finite());
    let ptp =
        tail.iter().fold(f64::MIN, |m, e| m.max(*e)) - tail.iter().fold(f64::MAX, |m, e| m.min(*e));
    let mean = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let crossings = tail
        .windows(2)
        .filter(|w| (w[0] - mean) * (w[1] - mean) < 0.0)
        .count();
    let half = tail.len() / 2;
    let rms = |s: &[f64]| {
        (s.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / s.len().max(1) as f64).sqrt()
    };
    let growing = rms(&tail[half..]) > 2.0 * rms(&tail[..half]) && ptp > 20.0 * step_m;
    let outcome = if !finite || ptp > 1e-3 || growing {
        Outcome::Unstable
    } else if ptp > 4.0 * step_m && crossings >= 4 {
        // More than ±2 counts of the encoder, back and forth at standstill: the quantisation
        // alone flickers one count.
        Outcome::LimitCycle
    } else {
        Outcome::Stable
    };
    (outcome, ptp, crossings)
}

fn metrics(scheme: Scheme, track: Track, t: &Trace, step_m: f64, limit_v: f64) -> RunResult {
    let error = position_error(t);
    let (peak_index, peak) = error
        .iter()
        .enumerate()
        .fold((0, 0.0_f64), |(i, m), (k, e)| {
            if e.abs() > m.abs() { (k, *e) } else { (i, m) }
        });
    let fall = error[peak_index..]
        .iter()
        .position(|e| e * peak <= 0.0)
        .map(|k| k as f64 * t.dt_s);
    let decay = (track == Track::ForceStep).then(|| {
        let step_at = ForceStepConfig::default().at_s;
        let last_above = error
            .iter()
            .rposition(|e| e.abs() > 0.2 * peak.abs())
            .unwrap_or(0);
        (last_above as f64 * t.dt_s - step_at).max(0.0)
    });
    let rms = (error.iter().map(|e| e * e).sum::<f64>() / error.len().max(1) as f64).sqrt();
    let iae = error.iter().map(|e| e.abs()).sum::<f64>() * t.dt_s;
    let u = t.command("u_servo_v");
    let saturated =
        u.iter().filter(|v| v.abs() >= limit_v * 0.9999).count() as f64 / u.len().max(1) as f64;
    let (outcome, ptp, crossings) = judge(t, &error, step_m);
    RunResult {
        scheme: scheme.name(),
        track: track.label(),
        peak_error_m: peak.abs(),
        peak_time_s: peak_index as f64 * t.dt_s,
        fall_time_s: fall,
        decay_time_s: decay,
        rms_error_m: rms,
        iae_m_s: iae,
        saturated_share: saturated,
        stable: outcome == Outcome::Stable,
        outcome,
        window_ptp_m: ptp,
        window_crossings: crossings,
    }
}

/// The break-away adaptation's learning phase: track II again and again, in batches that
/// each start from what the previous one learned, until a batch changes neither torque by more
/// than `LEARNED_WITHIN` (or `MAX_LEARNING_REPEATS` have run).
fn learn(
    scheme: Scheme,
    design: &LqgDesign,
    rig: &PositioningRig,
) -> StudyResult<(AdaptationResult, History)> {
    let scenario = ScenarioConfig::Track2(TrackConfig {
        repeat: LEARNING_BATCH,
        settle_s: 0.1,
        ..TrackConfig::default()
    });
    let mut d = design.clone();
    let mut history = History::default();
    let mut repeats = 0;
    let mut change = (f64::INFINITY, f64::INFINITY);
    while repeats < MAX_LEARNING_REPEATS && (change.0 > LEARNED_WITHIN || change.1 > LEARNED_WITHIN)
    {
        let t = trace(config(scheme, &d, rig, scenario.clone()))?;
        let plus = t.command("ms_plus_nm");
        let minus = t.command("ms_minus_nm");
        let n = plus.len();
        for k in (0..n).step_by(HISTORY_DECIMATION) {
            history.time_s.push(history.offset_s + k as f64 * t.dt_s);
            history.plus.push(plus[k]);
            history.minus.push(minus[k]);
        }
        history.offset_s += n as f64 * t.dt_s;
        let relative = |new: f64, old: f64| (new - old).abs() / new.abs().max(1e-12);
        change = (
            relative(plus[n - 1], d.initial_ms_plus_nm),
            relative(minus[n - 1], d.initial_ms_minus_nm),
        );
        d.initial_ms_plus_nm = plus[n - 1];
        d.initial_ms_minus_nm = minus[n - 1];
        repeats += LEARNING_BATCH;
    }
    let f = &rig.nominal.friction;
    Ok((
        AdaptationResult {
            scheme: scheme.name(),
            repeats,
            initial_ms_plus_nm: design.initial_ms_plus_nm,
            initial_ms_minus_nm: design.initial_ms_minus_nm,
            learned_ms_plus_nm: d.initial_ms_plus_nm,
            learned_ms_minus_nm: d.initial_ms_minus_nm,
            plant_breakaway_plus_nm: f.positive.stribeck_peak,
            plant_breakaway_minus_nm: -f.negative.stribeck_peak,
            plant_coulomb_plus_nm: f.positive.coulomb,
            plant_coulomb_minus_nm: -f.negative.coulomb,
            last_batch_change_plus: change.0,
            last_batch_change_minus: change.1,
        },
        history,
    ))
}

/// M_s+ and M_s- over the learning phase, every `HISTORY_DECIMATION` ticks.
#[derive(Default)]
struct History {
    offset_s: f64,
    time_s: Vec<f64>,
    plus: Vec<f64>,
    minus: Vec<f64>,
}

fn margins_of(sys: &hil_control::StateSpace) -> StudyResult<LoopMargins> {
    let m = margin(sys)?;
    Ok(LoopMargins {
        gain_margin_db: 20.0 * m.gain.log10(),
        phase_margin_deg: m.phase_deg,
        crossover_rad_s: m.gain_crossover,
    })
}

fn omegas(dt_s: f64) -> Vec<f64> {
    let top = 0.999 * std::f64::consts::PI / dt_s;
    (0..400)
        .map(|i| 1.0 * (top / 1.0).powf(i as f64 / 399.0))
        .collect()
}

struct BodeCurves {
    scheme: Scheme,
    lqr: Vec<(f64, f64)>,
    lqg: Vec<(f64, f64)>,
}

fn ltr(
    scheme: Scheme,
    design: &LqgDesign,
    rig: &PositioningRig,
) -> StudyResult<(LtrResult, BodeCurves)> {
    let gains = Gains::design(scheme, &rig.nominal, design, 1.0 / RATE_HZ)?;
    let (lqr, lqg) = loops_at_input(&gains, design)?;
    let w = omegas(gains.dt_s);
    let b_lqr = bode(&lqr, &w)?;
    let b_lqg = bode(&lqg, &w)?;
    let m_lqr = margins_of(&lqr)?;
    let crossover = m_lqr.crossover_rad_s;
    let mut deviation: f64 = 0.0;
    for (i, &wi) in w.iter().enumerate() {
        if wi >= crossover / 3.0 && wi <= 3.0 * crossover {
            let (a, b) = (b_lqr[i].0, b_lqg[i].0);
            deviation = deviation.max(20.0 * (b / a).log10().abs());
        }
    }
    Ok((
        LtrResult {
            scheme: scheme.name(),
            lqr: m_lqr,
            lqg: margins_of(&lqg)?,
            max_deviation_near_crossover_db: deviation,
        },
        BodeCurves {
            scheme,
            lqr: b_lqr,
            lqg: b_lqg,
        },
    ))
}

/// The disturbance-model noise that makes the disturbance observer's slowest pole two times
/// slower than with `design` (Fig. 22), by bisection on a log scale.
fn slower_observer(design: &LqgDesign, rig: &PositioningRig) -> StudyResult<f64> {
    let slowest = |noise: f64| -> StudyResult<f64> {
        let d = LqgDesign {
            disturbance_noise_nm: noise,
            ..design.clone()
        };
        let g = Gains::design(Scheme::DisturbanceFf, &rig.nominal, &d, 1.0 / RATE_HZ)?;
        Ok(g.observer_poles
            .iter()
            .map(|z| z.ln().norm())
            .fold(f64::MAX, f64::min))
    };
    let target = slowest(design.disturbance_noise_nm)? / 2.0;
    let (mut lo, mut hi) = (
        design.disturbance_noise_nm * 1e-4,
        design.disturbance_noise_nm,
    );
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if slowest(mid)? > target {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok((lo * hi).sqrt())
}

fn find(runs: &[RunResult], scheme: Scheme, track: Track) -> &RunResult {
    runs.iter()
        .find(|r| r.scheme == scheme.name() && r.track == track.label())
        .expect("every scheme ran every track")
}

fn conclusions(report: &Report) -> Vec<Conclusion> {
    let runs = &report.runs;
    let mut out = Vec::new();

    let track2: Vec<&RunResult> = runs.iter().filter(|r| r.track == "II").collect();
    let best_peak = track2
        .iter()
        .min_by(|a, b| a.peak_error_m.total_cmp(&b.peak_error_m))
        .expect("track II ran");
    let best_fall = track2
        .iter()
        .filter(|r| r.fall_time_s.is_some())
        .min_by(|a, b| {
            a.fall_time_s
                .unwrap_or(f64::MAX)
                .total_cmp(&b.fall_time_s.unwrap_or(f64::MAX))
        });
    let nl = find(runs, Scheme::NonlinearAdaptive, Track::Two);
    out.push(Conclusion {
        claim: "the nonlinear adaptive scheme gives the smallest peak error and fall time on track II",
        holds: best_peak.scheme == nl.scheme && best_fall.is_some_and(|b| b.scheme == nl.scheme),
        evidence: format!(
            "smallest peak: {} ({:.2} µm; nonlinear_adaptive {:.2} µm); shortest fall: {} ({}; nonlinear_adaptive {})",
            best_peak.scheme,
            best_peak.peak_error_m * 1e6,
            nl.peak_error_m * 1e6,
            best_fall.map_or("none", |b| b.scheme),
            fmt_ms(best_fall.and_then(|b| b.fall_time_s)),
            fmt_ms(nl.fall_time_s),
        ),
    });

    let ff = find(runs, Scheme::DisturbanceFf, Track::ForceStep);
    let integral = find(runs, Scheme::Integral, Track::ForceStep);
    let (ff_decay, int_decay) = (
        ff.decay_time_s.unwrap_or(f64::NAN),
        integral.decay_time_s.unwrap_or(f64::NAN),
    );
    out.push(Conclusion {
        claim: "disturbance feedforward rejects the force step much faster than integral feedback",
        holds: ff.iae_m_s * 2.0 < integral.iae_m_s,
        evidence: format!(
            "integral of |error| (the measure; 'much' = less than half): disturbance_ff {:.3} µm·s, \
             integral {:.3} µm·s, ratio {:.2}; peaks {:.2} / {:.2} µm; decay to 20 % of the peak \
             {:.1} / {:.1} ms",
            ff.iae_m_s * 1e6,
            integral.iae_m_s * 1e6,
            integral.iae_m_s / ff.iae_m_s,
            ff.peak_error_m * 1e6,
            integral.peak_error_m * 1e6,
            ff_decay * 1e3,
            int_decay * 1e3,
        ),
    });

    let not_stable = |scheme: &str| {
        report
            .robustness
            .iter()
            .filter(|r| {
                r.scheme == scheme && r.residual_gain == 1.0 && r.outcome != Outcome::Stable
            })
            .count()
    };
    let counts: Vec<(&str, usize)> = Scheme::ALL
        .iter()
        .map(|s| (s.name(), not_stable(s.name())))
        .collect();
    let worst = counts.iter().map(|c| c.1).max().unwrap_or(0);
    let residual_worst = [Scheme::Residual, Scheme::ResidualPlusFf]
        .iter()
        .any(|s| not_stable(s.name()) == worst && worst > 0);
    let others_worse = counts
        .iter()
        .filter(|(name, n)| !name.starts_with("residual") && *n >= worst && worst > 0)
        .count();
    out.push(Conclusion {
        claim: "the residual-based scheme is the least robust",
        holds: residual_worst && others_worse == 0,
        evidence: format!(
            "variations (Jl, c ±20 %) not stable, per scheme: {}",
            counts
                .iter()
                .map(|(n, c)| format!("{n} {c}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    });

    for a in &report.adaptation {
        let rel_plus =
            (a.learned_ms_plus_nm - a.plant_breakaway_plus_nm) / a.plant_breakaway_plus_nm;
        let rel_minus =
            (a.learned_ms_minus_nm - a.plant_breakaway_minus_nm) / a.plant_breakaway_minus_nm;
        out.push(Conclusion {
            claim: "M_s+ / M_s- converge to the plant's break-away torques",
            holds: rel_plus.abs() < 0.2
                && rel_minus.abs() < 0.2
                && a.last_batch_change_plus <= LEARNED_WITHIN
                && a.last_batch_change_minus <= LEARNED_WITHIN,
            evidence: format!(
                "{}: M_s+ {:.4} N·m vs break-away {:.4} (Coulomb {:.4}), {:+.0} %; M_s- {:.4} vs {:.4} (Coulomb {:.4}), {:+.0} %; after {} repetitions; change over the last {LEARNING_BATCH}: {:.2} % / {:.2} %",
                a.scheme,
                a.learned_ms_plus_nm,
                a.plant_breakaway_plus_nm,
                a.plant_coulomb_plus_nm,
                rel_plus * 100.0,
                a.learned_ms_minus_nm,
                a.plant_breakaway_minus_nm,
                a.plant_coulomb_minus_nm,
                rel_minus * 100.0,
                a.repeats,
                a.last_batch_change_plus * 100.0,
                a.last_batch_change_minus * 100.0
            ),
        });
    }
    out
}

fn fmt_ms(t: Option<f64>) -> String {
    t.map_or("never".to_string(), |t| format!("{:.1} ms", t * 1e3))
}

/// The ±20 % variations of the rig's load inertia and coupling stiffness, as (label, inertia
/// scale, stiffness scale): the robustness runs and the integral sweep's worst case.
const VARIATIONS: [(&str, f64, f64); 4] = [
    ("Jl -20 %", 0.8, 1.0),
    ("Jl +20 %", 1.2, 1.0),
    ("c -20 %", 1.0, 0.8),
    ("c +20 %", 1.0, 1.2),
];

/// What the study's runs share: the rig, the default design, the encoder step and amplifier
/// bound the measures need, and the break-away torques the adaptive schemes learned.
struct Study {
    rig: PositioningRig,
    design: LqgDesign,
    step_m: f64,
    limit: f64,
    learned: Learned,
}

/// Per adaptive scheme, the break-away torques (M_s+, M_s-) it learned.
type Learned = Vec<(Scheme, f64, f64)>;

pub fn run(args: &StudyOptions) -> StudyResult<Written> {
    let rig = PositioningRig::default();
    let design = LqgDesign::default();
    let step_m = rig.nominal.encoder_step_m();
    let limit = rig.nominal.servo_limit_v;
    let mut figures = Figures::default();

    // The adaptive schemes learn their break-away torques first, as the study's learning phase;
    // their track runs start from what they learned.
    let (adaptation, learned) = learning_phase(&design, &rig, &mut figures)?;
    let study = Study {
        rig,
        design,
        step_m,
        limit,
        learned,
    };
    let runs = study.track_runs(&mut figures)?;
    let robustness = study.robustness()?;
    let designs = study.designs()?;
    let ltr_results = study.ltr_results(&mut figures)?;
    let (slow_noise, slower) = study.slower_observer_runs(&mut figures)?;
    let integral_sweep = study.integral_sweep()?;

    let mut report = Report {
        rig: "emps-lqg",
        rate_hz: RATE_HZ,
        designs,
        runs,
        robustness,
        ltr: ltr_results,
        adaptation,
        slower_observer: slower,
        slower_observer_disturbance_noise_nm: slow_noise,
        integral_sweep,
        conclusions: Vec::new(),
    };
    report.conclusions = conclusions(&report);

    let markdown = markdown(&report);
    crate::write_report(args, &markdown, &report)?;
    let figures = if args.plots {
        figures.draw(&args.out, &study.rig)?
    } else {
        Vec::new()
    };
    Ok(Written { markdown, figures })
}

/// The learning phase of both adaptive schemes: their results, and the torques each learned
/// (the first one's history is Fig. 19).
fn learning_phase(
    design: &LqgDesign,
    rig: &PositioningRig,
    figures: &mut Figures,
) -> StudyResult<(Vec<AdaptationResult>, Learned)> {
    let mut adaptation = Vec::new();
    let mut learned = Vec::new();
    for scheme in [Scheme::NonlinearAdaptive, Scheme::NonlinearObserver] {
        let (result, t) = learn(scheme, design, rig)?;
        learned.push((
            scheme,
            result.learned_ms_plus_nm,
            result.learned_ms_minus_nm,
        ));
        if scheme == Scheme::NonlinearAdaptive {
            figures.adaptation = Some((t, result.clone()));
        }
        adaptation.push(result);
    }
    Ok((adaptation, learned))
}

impl Study {
    /// `base` with the break-away torques `scheme` learned, if it is an adaptive one.
    fn design_for(&self, scheme: Scheme, base: &LqgDesign) -> LqgDesign {
        let mut d = base.clone();
        if let Some((_, plus, minus)) = self.learned.iter().find(|l| l.0 == scheme) {
            d.initial_ms_plus_nm = *plus;
            d.initial_ms_minus_nm = *minus;
        }
        d
    }

    /// Every scheme on tracks I and II and the force step.
    fn track_runs(&self, figures: &mut Figures) -> StudyResult<Vec<RunResult>> {
        let mut runs = Vec::new();
        for scheme in Scheme::ALL {
            for track in Track::ALL {
                let t = trace(config(
                    scheme,
                    &self.design_for(scheme, &self.design),
                    &self.rig,
                    track.scenario(),
                ))?;
                runs.push(metrics(scheme, track, &t, self.step_m, self.limit));
                figures.keep(scheme, track, t);
            }
        }
        Ok(runs)
    }

    /// Every scheme on track II with the rig's inertia and stiffness off their nominal values.
    fn robustness(&self) -> StudyResult<Vec<RobustnessResult>> {
        let mut robustness = Vec::new();
        let mut variation_runs: Vec<(Scheme, &str, f64, f64, f64)> = Vec::new();
        for scheme in Scheme::ALL {
            for (label, inertia, stiffness) in VARIATIONS {
                variation_runs.push((scheme, label, inertia, stiffness, 1.0));
            }
        }
        // §2.3: the residual filter gain reduced to 70 % to restabilise the softer coupling.
        for scheme in [Scheme::Residual, Scheme::ResidualPlusFf] {
            variation_runs.push((scheme, "c -20 %, m 70 %", 1.0, 0.8, 0.7));
        }
        for (scheme, label, inertia, stiffness, gain) in variation_runs {
            let varied = varied(&self.rig, inertia, stiffness);
            let d = LqgDesign {
                residual_gain: gain,
                ..self.design_for(scheme, &self.design)
            };
            let t = trace(config(scheme, &d, &varied, Track::Two.scenario()))?;
            let r = metrics(scheme, Track::Two, &t, self.step_m, self.limit);
            robustness.push(RobustnessResult {
                scheme: scheme.name(),
                variation: label.to_string(),
                load_inertia_scale: inertia,
                stiffness_scale: stiffness,
                residual_gain: gain,
                outcome: r.outcome,
                peak_error_m: r.peak_error_m,
                window_ptp_m: r.window_ptp_m,
                window_crossings: r.window_crossings,
            });
        }
        Ok(robustness)
    }

    /// Every scheme's closed-loop poles and disturbance feedforward.
    fn designs(&self) -> StudyResult<Vec<DesignResult>> {
        let mut designs = Vec::new();
        for scheme in Scheme::ALL {
            let g = Gains::design(scheme, &self.rig.nominal, &self.design, 1.0 / RATE_HZ)?;
            designs.push(DesignResult {
                scheme: scheme.name(),
                regulator_poles: natural(&g.regulator_poles, g.dt_s),
                observer_poles: natural(&g.observer_poles, g.dt_s),
                kd_v_per_nm: g.kd,
                residual_filter: g.residual_filter,
            });
        }
        Ok(designs)
    }

    /// The LTR check at the plant input of the linear schemes, with their Bode curves.
    fn ltr_results(&self, figures: &mut Figures) -> StudyResult<Vec<LtrResult>> {
        let mut ltr_results = Vec::new();
        for scheme in [
            Scheme::Lqg,
            Scheme::Integral,
            Scheme::DisturbanceFf,
            Scheme::Residual,
            Scheme::ResidualPlusFf,
        ] {
            let (result, curves) = ltr(scheme, &self.design, &self.rig)?;
            ltr_results.push(result);
            figures.bode.push(curves);
        }
        Ok(ltr_results)
    }

    /// Fig. 22: the disturbance observer two times slower, on tracks I and II; with the
    /// disturbance noise that makes it so.
    fn slower_observer_runs(&self, figures: &mut Figures) -> StudyResult<(f64, Vec<RunResult>)> {
        let slow_noise = slower_observer(&self.design, &self.rig)?;
        let slow = LqgDesign {
            disturbance_noise_nm: slow_noise,
            ..self.design.clone()
        };
        let mut slower = Vec::new();
        for scheme in [Scheme::DisturbanceFf, Scheme::NonlinearAdaptive] {
            for track in [Track::One, Track::Two] {
                let t = trace(config(
                    scheme,
                    &self.design_for(scheme, &slow),
                    &self.rig,
                    track.scenario(),
                ))?;
                slower.push(metrics(scheme, track, &t, self.step_m, self.limit));
                figures
                    .slower
                    .push((scheme, track, position_error(&t), t.dt_s));
            }
        }
        Ok((slow_noise, slower))
    }

    /// §2.1's trade-off: the integral weight against force rejection, noise and robustness.
    fn integral_sweep(&self) -> StudyResult<Vec<IntegralWeight>> {
        let mut integral_sweep = Vec::new();
        for sd in [2e-8, 1e-7, 2e-7, 1e-6, 5e-6] {
            integral_sweep.push(self.integral_weight(sd)?);
        }
        Ok(integral_sweep)
    }

    /// The integral scheme with allowed integral `sd`: its force step, the command's noise at
    /// the standstill of track II, and its worst outcome over the variations.
    fn integral_weight(&self, sd: f64) -> StudyResult<IntegralWeight> {
        let (rig, step_m, limit) = (&self.rig, self.step_m, self.limit);
        let d = LqgDesign {
            integral_sd_m_s: sd,
            ..self.design.clone()
        };
        let force = trace(config(
            Scheme::Integral,
            &d,
            rig,
            Track::ForceStep.scenario(),
        ))?;
        let force = metrics(Scheme::Integral, Track::ForceStep, &force, step_m, limit);
        let t = trace(config(Scheme::Integral, &d, rig, Track::Two.scenario()))?;
        let u = t.command("u_servo_v");
        let tail = &u[u.len() - ((settle_s() * 0.75) / t.dt_s) as usize..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let sd_v =
            (tail.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / tail.len() as f64).sqrt();
        let mut worst = Outcome::Stable;
        for (_, inertia, stiffness) in VARIATIONS {
            let varied = varied(rig, inertia, stiffness);
            let t = trace(config(Scheme::Integral, &d, &varied, Track::Two.scenario()))?;
            let outcome = metrics(Scheme::Integral, Track::Two, &t, step_m, limit).outcome;
            worst = worst.max(outcome);
        }
        Ok(IntegralWeight {
            integral_sd_m_s: sd,
            force_step_decay_s: force.decay_time_s,
            force_step_peak_m: force.peak_error_m,
            force_step_iae_m_s: force.iae_m_s,
            standstill_command_sd_v: sd_v,
            worst_variation: worst,
            default: sd == self.design.integral_sd_m_s,
        })
    }
}

fn um(v: f64) -> String {
    format!("{:.2}", v * 1e6)
}

/// The report: a table per part of the study, then the paper's conclusions checked.
fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Friction compensation on the positioning rig (LQG, 300 µs)\n"
    );
    designs_table(&mut s, r);
    runs_table(&mut s, r);
    robustness_table(&mut s, r);
    ltr_table(&mut s, r);
    adaptation_table(&mut s, r);
    slower_observer_table(&mut s, r);
    integral_sweep_table(&mut s, r);
    let _ = writeln!(s, "\n## The paper's conclusions\n");
    s.push_str(&crate::claims_markdown(
        r.conclusions
            .iter()
            .map(|c| (c.holds, c.claim, c.evidence.as_str())),
    ));
    s
}

fn designs_table(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "## Designs (closed-loop poles: frequency [Hz] / damping)\n"
    );
    let _ = writeln!(s, "| scheme | regulator | observer | Kd [V/N·m] |");
    let _ = writeln!(s, "|---|---|---|---|");
    let poles = |p: &[(f64, f64)]| {
        p.iter()
            .map(|(f, z)| format!("{f:.0}/{z:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for d in &r.designs {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} |",
            d.scheme,
            poles(&d.regulator_poles),
            poles(&d.observer_poles),
            d.kd_v_per_nm
        );
    }
}

fn runs_table(s: &mut String, r: &Report) {
    let _ = writeln!(s, "\n## Tracks and force step\n");
    let _ = writeln!(
        s,
        "| scheme | track | peak error [µm] | at [s] | fall time [ms] | decay 20 % [ms] | rms [µm] | IAE [µm·s] | saturated | outcome |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for run in &r.runs {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {} | {} | {} | {:.3} | {:.1} % | {:?} |",
            run.scheme,
            run.track,
            um(run.peak_error_m),
            run.peak_time_s,
            run.fall_time_s
                .map_or("never".into(), |t| format!("{:.1}", t * 1e3)),
            run.decay_time_s
                .map_or("".into(), |t| format!("{:.1}", t * 1e3)),
            um(run.rms_error_m),
            run.iae_m_s * 1e6,
            run.saturated_share * 100.0,
            run.outcome
        );
    }
}

fn robustness_table(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "\n## Robustness (track II, final {} s standstill)\n",
        settle_s()
    );
    let _ = writeln!(
        s,
        "Outcome from the last 0.45 s: unstable if the error grows or exceeds 1 mm peak to peak; \
         limit cycle if it keeps swinging over more than 4 encoder counts ({:.2} µm) and crosses its mean at least 4 times.\n",
        4.0 * PositioningRig::default().nominal.encoder_step_m() * 1e6
    );
    let _ = writeln!(
        s,
        "| scheme | variation | outcome | peak [µm] | final ptp [µm] | crossings |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for v in &r.robustness {
        let _ = writeln!(
            s,
            "| {} | {} | {:?} | {} | {} | {} |",
            v.scheme,
            v.variation,
            v.outcome,
            um(v.peak_error_m),
            um(v.window_ptp_m),
            v.window_crossings
        );
    }
}

fn ltr_table(s: &mut String, r: &Report) {
    let _ = writeln!(s, "\n## Loop at the plant input (LTR)\n");
    let _ = writeln!(
        s,
        "| scheme | LQR gain margin [dB] | LQR phase margin [°] | LQR crossover [rad/s] | LQG gain margin [dB] | LQG phase margin [°] | LQG crossover [rad/s] | max gap near crossover [dB] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for l in &r.ltr {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.0} | {:.1} | {:.1} | {:.0} | {:.1} |",
            l.scheme,
            l.lqr.gain_margin_db,
            l.lqr.phase_margin_deg,
            l.lqr.crossover_rad_s,
            l.lqg.gain_margin_db,
            l.lqg.phase_margin_deg,
            l.lqg.crossover_rad_s,
            l.max_deviation_near_crossover_db
        );
    }
}

fn adaptation_table(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "\n## Break-away torque adaptation (learning phase: track II repeated)\n"
    );
    let _ = writeln!(
        s,
        "| scheme | M_s+ start | learned | plant break-away | plant Coulomb | M_s- start | learned | plant break-away | plant Coulomb |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for a in &r.adaptation {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
            a.scheme,
            a.initial_ms_plus_nm,
            a.learned_ms_plus_nm,
            a.plant_breakaway_plus_nm,
            a.plant_coulomb_plus_nm,
            a.initial_ms_minus_nm,
            a.learned_ms_minus_nm,
            a.plant_breakaway_minus_nm,
            a.plant_coulomb_minus_nm
        );
    }
}

fn slower_observer_table(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "\n## Disturbance observer two times slower (Fig. 22; disturbance noise {:.2e} N·m)\n",
        r.slower_observer_disturbance_noise_nm
    );
    let _ = writeln!(s, "| scheme | track | peak error [µm] | fall time [ms] |");
    let _ = writeln!(s, "|---|---|---|---|");
    for run in &r.slower_observer {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            run.scheme,
            run.track,
            um(run.peak_error_m),
            run.fall_time_s
                .map_or("never".into(), |t| format!("{:.1}", t * 1e3))
        );
    }
}

fn integral_sweep_table(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "\n## Integral weight (§2.1: as high as noise and robustness allow)\n"
    );
    let _ = writeln!(
        s,
        "| allowed integral sd [m·s] | force step decay 20 % [ms] | peak [µm] | IAE [µm·s] | command sd at standstill [V] | worst of Jl, c ±20 % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for w in &r.integral_sweep {
        let _ = writeln!(
            s,
            "| {:.0e}{} | {} | {} | {:.3} | {:.3} | {:?} |",
            w.integral_sd_m_s,
            if w.default { " (default)" } else { "" },
            w.force_step_decay_s
                .map_or("".into(), |t| format!("{:.1}", t * 1e3)),
            um(w.force_step_peak_m),
            w.force_step_iae_m_s * 1e6,
            w.standstill_command_sd_v,
            w.worst_variation
        );
    }
}

const COLORS: [RGBColor; 7] = PALETTE;

#[derive(Default)]
struct Figures {
    /// Position error per scheme and track, and the friction signals of track II.
    errors: Vec<(Scheme, Track, Vec<f64>, f64)>,
    friction: Vec<(Scheme, Vec<f64>, Vec<f64>, f64)>,
    adaptation: Option<(History, AdaptationResult)>,
    bode: Vec<BodeCurves>,
    slower: Vec<(Scheme, Track, Vec<f64>, f64)>,
}

impl Figures {
    fn keep(&mut self, scheme: Scheme, track: Track, t: Trace) {
        if track == Track::Two {
            self.friction.push((
                scheme,
                t.command("friction_estimate_nm").to_vec(),
                t.truth("true_friction_nm").to_vec(),
                t.dt_s,
            ));
        }
        self.errors
            .push((scheme, track, position_error(&t), t.dt_s));
    }

    fn error_lines(&self, schemes: &[Scheme], track: Track) -> Vec<Line> {
        self.errors
            .iter()
            .filter(|(s, t, _, _)| *t == track && schemes.contains(s))
            .enumerate()
            .map(|(i, (s, _, e, dt))| Line {
                label: format!("{} [µm]", s.name()),
                color: COLORS[i % COLORS.len()],
                points: sampled(e, *dt, 1e6),
            })
            .collect()
    }

    /// Every figure of the study, in `out`; the files in the order they are drawn.
    fn draw(&self, out: &Path, rig: &PositioningRig) -> StudyResult<Vec<PathBuf>> {
        let mut charts = Charts {
            out,
            written: Vec::new(),
        };
        self.draw_errors(&mut charts)?;
        self.draw_slower(&mut charts)?;
        self.draw_friction(&mut charts)?;
        self.draw_adaptation(&mut charts, rig)?;
        self.draw_bode(&mut charts)?;
        Ok(charts.written)
    }

    /// The paper's position error figures, each scheme group on tracks I and II, then every
    /// scheme's force step.
    fn draw_errors(&self, charts: &mut Charts) -> StudyResult<()> {
        let figs: [(&str, &str, &[Scheme]); 5] = [
            (
                "fig06-lqg",
                "LQG with reference feedforward, no friction compensation",
                &[Scheme::Lqg],
            ),
            (
                "fig08-integral",
                "Integral feedback of the position error",
                &[Scheme::Integral],
            ),
            (
                "fig12-disturbance-ff",
                "Linear model-based disturbance estimation and feedforward",
                &[Scheme::DisturbanceFf],
            ),
            (
                "fig16-residual",
                "Residual-based estimation, alone and with the disturbance model",
                &[Scheme::Residual, Scheme::ResidualPlusFf],
            ),
            (
                "fig21-nonlinear",
                "Nonlinear friction model (adaptive, in the observer) vs linear disturbance estimation",
                &[
                    Scheme::DisturbanceFf,
                    Scheme::NonlinearAdaptive,
                    Scheme::NonlinearObserver,
                ],
            ),
        ];
        for (file, title, schemes) in figs {
            for track in [Track::One, Track::Two] {
                charts.chart(
                    &format!(
                        "{file}-track{}.png",
                        if track == Track::One { 1 } else { 2 }
                    ),
                    &format!("{title}: position error, track {}", track.label()),
                    "time [s]",
                    self.error_lines(schemes, track),
                )?;
            }
        }
        charts.chart(
            "fig10-13-23-25-force-step.png",
            "Position error after a 150 N force step at 0.01 s",
            "time [s]",
            self.error_lines(&Scheme::ALL, Track::ForceStep),
        )
    }

    /// Fig. 22: the position error with the disturbance observer two times slower.
    fn draw_slower(&self, charts: &mut Charts) -> StudyResult<()> {
        for track in [Track::One, Track::Two] {
            let lines = self
                .slower
                .iter()
                .filter(|(_, t, _, _)| *t == track)
                .enumerate()
                .map(|(i, (s, _, e, dt))| Line {
                    label: format!("{} [µm]", s.name()),
                    color: COLORS[i],
                    points: sampled(e, *dt, 1e6),
                })
                .collect();
            charts.chart(
                &format!(
                    "fig22-slower-observer-track{}.png",
                    if track == Track::One { 1 } else { 2 }
                ),
                &format!(
                    "Disturbance observer two times slower: position error, track {}",
                    track.label()
                ),
                "time [s]",
                lines,
            )?;
        }
        Ok(())
    }

    /// Fig. 20: the rig's friction torque on track II and the estimates of the schemes that
    /// estimate it.
    fn draw_friction(&self, charts: &mut Charts) -> StudyResult<()> {
        let mut lines = Vec::new();
        for (i, (scheme, estimate, truth, dt)) in self
            .friction
            .iter()
            .filter(|f| {
                matches!(
                    f.0,
                    Scheme::DisturbanceFf | Scheme::NonlinearAdaptive | Scheme::NonlinearObserver
                )
            })
            .enumerate()
        {
            if i == 0 {
                lines.push(Line {
                    label: "rig's friction torque [N·m]".into(),
                    color: RGBColor(0, 0, 0),
                    points: sampled(truth, *dt, 1.0),
                });
            }
            lines.push(Line {
                label: format!("{} estimate [N·m]", scheme.name()),
                color: COLORS[i + 1],
                points: sampled(estimate, *dt, 1.0),
            });
        }
        charts.chart(
            "fig20-friction-estimates.png",
            "Friction torque estimates, track II",
            "time [s]",
            lines,
        )
    }

    /// Fig. 19: the break-away torques over the learning phase, beside the rig's break-away
    /// and Coulomb levels.
    fn draw_adaptation(&self, charts: &mut Charts, rig: &PositioningRig) -> StudyResult<()> {
        let Some((h, a)) = &self.adaptation else {
            return Ok(());
        };
        let constant = |v: f64| vec![(0.0, v), (h.offset_s, v)];
        let of = |v: &[f64]| h.time_s.iter().copied().zip(v.iter().copied()).collect();
        let lines = vec![
            Line {
                label: "M_s+ [N·m]".into(),
                color: COLORS[0],
                points: of(&h.plus),
            },
            Line {
                label: "M_s- [N·m]".into(),
                color: COLORS[1],
                points: of(&h.minus),
            },
            Line {
                label: "rig break-away + [N·m]".into(),
                color: COLORS[2],
                points: constant(a.plant_breakaway_plus_nm),
            },
            Line {
                label: "rig break-away - [N·m]".into(),
                color: COLORS[3],
                points: constant(a.plant_breakaway_minus_nm),
            },
            Line {
                label: "rig Coulomb + [N·m]".into(),
                color: COLORS[4],
                points: constant(rig.nominal.friction.positive.coulomb),
            },
            Line {
                label: "rig Coulomb - [N·m]".into(),
                color: COLORS[5],
                points: constant(-rig.nominal.friction.negative.coulomb),
            },
        ];
        charts.chart(
            "fig19-adaptation.png",
            "Adaptation of the break-away torques (track II repeated)",
            "time [s]",
            lines,
        )
    }

    /// Figs. 9 and 14: the open loop at the plant input of each LTR scheme, the LQR's beside
    /// the compensator's, magnitude and phase.
    fn draw_bode(&self, charts: &mut Charts) -> StudyResult<()> {
        for curves in &self.bode {
            let db = |b: &[(f64, f64)]| -> Vec<(f64, f64)> {
                omegas(1.0 / RATE_HZ)
                    .iter()
                    .zip(b)
                    .map(|(w, (m, _))| (w.log10(), 20.0 * m.log10()))
                    .collect()
            };
            let phase = |b: &[(f64, f64)]| -> Vec<(f64, f64)> {
                omegas(1.0 / RATE_HZ)
                    .iter()
                    .zip(b)
                    .map(|(w, (_, p))| (w.log10(), *p))
                    .collect()
            };
            let name = curves.scheme.name().replace('_', "-");
            charts.chart(
                &format!("fig09-14-bode-{name}-magnitude.png"),
                &format!(
                    "Open loop at the plant input, {}: LQR vs compensator",
                    curves.scheme.name()
                ),
                "log10 frequency [rad/s]",
                vec![
                    Line {
                        label: "LQR [dB]".into(),
                        color: COLORS[0],
                        points: db(&curves.lqr),
                    },
                    Line {
                        label: "compensator [dB]".into(),
                        color: COLORS[3],
                        points: db(&curves.lqg),
                    },
                ],
            )?;
            charts.chart(
                &format!("fig09-14-bode-{name}-phase.png"),
                &format!(
                    "Open loop at the plant input, {}: phase",
                    curves.scheme.name()
                ),
                "log10 frequency [rad/s]",
                vec![
                    Line {
                        label: "LQR [deg]".into(),
                        color: COLORS[0],
                        points: phase(&curves.lqr),
                    },
                    Line {
                        label: "compensator [deg]".into(),
                        color: COLORS[3],
                        points: phase(&curves.lqg),
                    },
                ],
            )?;
        }
        Ok(())
    }
}

/// Where the figures go, and the files written, in the order they are drawn.
struct Charts<'a> {
    out: &'a Path,
    written: Vec<PathBuf>,
}

impl Charts<'_> {
    fn chart(&mut self, name: &str, title: &str, x: &str, lines: Vec<Line>) -> StudyResult<()> {
        let path = self.out.join(name);
        draw(&path, title, x, &lines)?;
        self.written.push(path);
        Ok(())
    }
}
