//! The load simulator study (seed 000 §5.2): NFC, FFC and OBAC in the four experiments,
//! the paper's metrics (AA, PL, MTE, "MSE"), Tables 2–5 side by side with the paper's, and the
//! figures of force tracking, friction estimates, disturbance estimates and ζ̂.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hil_controllers::ControllerConfig;
use hil_controllers::ells::{EllsGains, EllsScheme};
use hil_figures::RGBColor;
use hil_plan::LoopConfig;
use hil_plan::settings::LoopSettings;
use hil_rig::RigConfig;
use hil_rig::ells::{EllsNominal, EllsRig, RATE_HZ};
use hil_scenarios::{LoadingConfig, ScenarioConfig};
use serde::Serialize;

use crate::{StudyOptions, StudyResult, Trace, Written, trace};
use hil_figures::{Line, draw, sampled};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Experiment {
    Static,
    Dynamic,
    OutOfPhase,
    Frequency,
}

impl Experiment {
    pub const ALL: [Experiment; 4] = [
        Experiment::Static,
        Experiment::Dynamic,
        Experiment::OutOfPhase,
        Experiment::Frequency,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Experiment::Static => "static",
            Experiment::Dynamic => "dynamic",
            Experiment::OutOfPhase => "out_of_phase",
            Experiment::Frequency => "frequency",
        }
    }

    fn table(self) -> u32 {
        match self {
            Experiment::Static => 2,
            Experiment::Dynamic => 3,
            Experiment::OutOfPhase => 4,
            Experiment::Frequency => 5,
        }
    }

    pub fn scenario(self) -> ScenarioConfig {
        let c = LoadingConfig::default();
        match self {
            Experiment::Static => ScenarioConfig::StaticLoading(c),
            Experiment::Dynamic => ScenarioConfig::DynamicLoading(c),
            Experiment::OutOfPhase => ScenarioConfig::OutOfPhaseLoading(c),
            Experiment::Frequency => ScenarioConfig::FrequencyLoading(c),
        }
    }

    /// Tables 2–5 of the paper: AA [%], PL [°], MTE [N], MSE [N] for NFC, FFC, OBAC.
    pub fn paper(self) -> [[f64; 4]; 3] {
        match self {
            Experiment::Static => [
                [7.8, 41.0, 345.5, 157.4],
                [2.2, 29.8, 277.0, 118.8],
                [-2.2, 17.8, 155.0, 74.5],
            ],
            Experiment::Dynamic => [
                [14.4, 41.6, 337.5, 143.5],
                [4.8, 27.6, 228.5, 93.2],
                [3.2, 18.7, 138.2, 53.6],
            ],
            // The scan prints NFC's PL as "28.8." and its MTE as "293.0".
            Experiment::OutOfPhase => [
                [7.1, 28.8, 293.0, 120.3],
                [0.9, 21.6, 271.5, 134.8],
                [1.8, 13.7, 136.2, 70.6],
            ],
            Experiment::Frequency => [
                [-4.9, 61.2, 442.5, 196.1],
                [-0.7, 24.3, 256.0, 136.5],
                [2.5, 12.6, 117.7, 63.6],
            ],
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub scenario: &'static str,
    pub controller: &'static str,
    pub aa_pct: f64,
    pub pl_deg: f64,
    pub mte_n: f64,
    pub mse_n: f64,
    /// The same error against the rig's true force (without the sensor's noise) [N].
    pub mse_true_force_n: f64,
    /// Share of ticks at the current limit.
    pub saturated_share: f64,
    /// The rms error over the whole run as a loop's summary reports it (`tracking.rms_error`),
    /// for comparing with `hil up` [N].
    pub loop_rms_error_n: f64,
    /// OBAC: ζ̂ and the rig's true friction scale, averaged over the evaluated cycles, and
    /// their correlation over time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta: Option<ZetaTracking>,
    pub paper: PaperRow,
}

#[derive(Debug, Clone, Serialize)]
pub struct PaperRow {
    pub aa_pct: f64,
    pub pl_deg: f64,
    pub mte_n: f64,
    pub mse_n: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ZetaTracking {
    pub zeta_hat_mean: f64,
    pub true_scale_mean: f64,
    pub zeta_hat_min: f64,
    pub zeta_hat_max: f64,
    pub correlation: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub claim: String,
    pub holds: bool,
    pub evidence: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub rig: &'static str,
    pub rate_hz: f64,
    pub nfc_pid_gains: [f64; 3],
    pub runs: Vec<RunResult>,
    pub checks: Vec<Check>,
}

fn config(scheme: EllsScheme, experiment: Experiment) -> LoopConfig {
    LoopConfig {
        settings: LoopSettings {
            rate_hz: RATE_HZ,
            ..LoopSettings::default()
        },
        rig: RigConfig::Ells(EllsRig::default()),
        controller: ControllerConfig::of_ells_scheme(scheme, EllsGains::default()),
        scenario: experiment.scenario(),
        drive: None,
        plant: None,
        simulated_drive: None,
        hosts: None,
        schedule: Default::default(),
    }
}

/// Amplitude and phase of the component at `f` of `y` over the samples from `from` on, by
/// least squares on `a·sin + b·cos + c`.
fn fundamental(y: &[f64], dt: f64, f: f64, from: usize) -> (f64, f64) {
    let w = std::f64::consts::TAU * f;
    // Normal equations of the three regressors.
    let mut ata = [[0.0; 3]; 3];
    let mut aty = [0.0; 3];
    for (k, v) in y.iter().enumerate().skip(from) {
        let t = k as f64 * dt;
        let r = [(w * t).sin(), (w * t).cos(), 1.0];
        for i in 0..3 {
            for j in 0..3 {
                ata[i][j] += r[i] * r[j];
            }
            aty[i] += r[i] * v;
        }
    }
    let a = hil_control::Mat::from_fn(3, 3, |i, j| ata[i][j]);
    let b = hil_control::Mat::from_fn(3, 1, |i, _| aty[i]);
    let m = a
        .lu()
        .solve(&b)
        .unwrap_or_else(|| hil_control::Mat::zeros(3, 1));
    (m[0].hypot(m[1]), m[1].atan2(m[0]))
}

/// The metrics of §5.2 over every period but the first (the start from rest).
pub fn metrics(t: &Trace, scheme: EllsScheme, experiment: Experiment) -> RunResult {
    let f = LoadingConfig::default().force_frequency_hz;
    let from = (1.0 / f / t.dt_s).round() as usize;
    let command = t.reference("force_n");
    let measured = t.sensor("force_n");
    let truth = t.truth("true_force_n");
    let (mc, pc) = fundamental(command, t.dt_s, f, from);
    let (ml, pl) = fundamental(measured, t.dt_s, f, from);
    let mut lag = (pc - pl).to_degrees();
    if lag > 180.0 {
        lag -= 360.0;
    } else if lag < -180.0 {
        lag += 360.0;
    }
    let errors: Vec<f64> = command[from..]
        .iter()
        .zip(&measured[from..])
        .map(|(c, m)| c - m)
        .collect();
    let rms = |e: &[f64]| (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();
    let true_errors: Vec<f64> = command[from..]
        .iter()
        .zip(&truth[from..])
        .map(|(c, m)| c - m)
        .collect();
    let mut whole = hil_plan::metrics::TrackingAccumulator::new("force_n");
    for (c, m) in command.iter().zip(measured) {
        whole.push(*c, *m);
    }
    let current = t.command("current_a");
    let limit = EllsNominal::default().current_limit_a;
    let zeta = (scheme == EllsScheme::Obac).then(|| {
        let hat = &t.command("zeta_hat")[from..];
        let scale = &t.truth("true_friction_scale")[from..];
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
        let (mh, ms) = (mean(hat), mean(scale));
        let cov: f64 = hat
            .iter()
            .zip(scale)
            .map(|(a, b)| (a - mh) * (b - ms))
            .sum();
        let var = |s: &[f64], m: f64| s.iter().map(|v| (v - m) * (v - m)).sum::<f64>();
        ZetaTracking {
            zeta_hat_mean: mh,
            true_scale_mean: ms,
            zeta_hat_min: hat.iter().copied().fold(f64::MAX, f64::min),
            zeta_hat_max: hat.iter().copied().fold(f64::MIN, f64::max),
            correlation: cov / (var(hat, mh) * var(scale, ms)).sqrt().max(1e-300),
        }
    });
    let paper = experiment.paper()[EllsScheme::ALL
        .iter()
        .position(|s| *s == scheme)
        .unwrap_or(0)];
    RunResult {
        scenario: experiment.name(),
        controller: scheme.name(),
        aa_pct: (mc - ml) / mc * 100.0,
        pl_deg: lag,
        mte_n: errors.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
        mse_n: rms(&errors),
        mse_true_force_n: rms(&true_errors),
        saturated_share: current[from..]
            .iter()
            .filter(|i| i.abs() >= limit * 0.9999)
            .count() as f64
            / (current.len() - from).max(1) as f64,
        loop_rms_error_n: whole.result().rms_error,
        zeta,
        paper: PaperRow {
            aa_pct: paper[0],
            pl_deg: paper[1],
            mte_n: paper[2],
            mse_n: paper[3],
        },
    }
}

fn checks(runs: &[RunResult]) -> Vec<Check> {
    let mut out = Vec::new();
    let get = |e: Experiment, s: EllsScheme| {
        runs.iter()
            .find(|r| r.scenario == e.name() && r.controller == s.name())
            .expect("every combination ran")
    };
    for e in Experiment::ALL {
        let (n, f, o) = (
            get(e, EllsScheme::Nfc),
            get(e, EllsScheme::Ffc),
            get(e, EllsScheme::Obac),
        );
        let below = |a: &RunResult, b: &RunResult| {
            (
                a.pl_deg.abs() < b.pl_deg.abs(),
                a.mte_n < b.mte_n,
                a.mse_n < b.mse_n,
            )
        };
        let (fp, fm, fs) = below(f, n);
        let (op, om, os) = below(o, n);
        out.push(Check {
            claim: format!("{}: NFC is last in PL, MTE and MSE", e.name()),
            holds: fp && fm && fs && op && om && os,
            evidence: format!(
                "PL {:.1} / {:.1} / {:.1} °, MTE {:.0} / {:.0} / {:.0} N, MSE {:.1} / {:.1} / {:.1} N (OBAC / FFC / NFC)",
                o.pl_deg, f.pl_deg, n.pl_deg, o.mte_n, f.mte_n, n.mte_n, o.mse_n, f.mse_n, n.mse_n
            ),
        });
        let (p, m, s) = below(o, f);
        out.push(Check {
            claim: format!("{}: OBAC is better than FFC in PL, MTE and MSE", e.name()),
            holds: p && m && s,
            evidence: format!(
                "OBAC / FFC: PL {:.2} / {:.2} °, MTE {:.1} / {:.1} N, MSE {:.2} / {:.2} N",
                o.pl_deg, f.pl_deg, o.mte_n, f.mte_n, o.mse_n, f.mse_n
            ),
        });
    }
    for e in Experiment::ALL {
        if let Some(z) = &get(e, EllsScheme::Obac).zeta {
            let close = (z.zeta_hat_mean - z.true_scale_mean).abs() < 0.1 * z.true_scale_mean;
            out.push(Check {
                claim: format!(
                    "{}: OBAC's ζ̂ follows the rig's real friction scale",
                    e.name()
                ),
                holds: close && z.correlation > 0.5,
                evidence: format!(
                    "mean ζ̂ {:.3} vs true {:.3}, ζ̂ in [{:.3}, {:.3}], correlation {:.2}",
                    z.zeta_hat_mean,
                    z.true_scale_mean,
                    z.zeta_hat_min,
                    z.zeta_hat_max,
                    z.correlation
                ),
            });
        }
    }
    out
}

pub fn run(args: &StudyOptions) -> StudyResult<Written> {
    let mut runs = Vec::new();
    let mut traces = Vec::new();
    for experiment in Experiment::ALL {
        for scheme in EllsScheme::ALL {
            let t = trace(config(scheme, experiment))?;
            runs.push(metrics(&t, scheme, experiment));
            traces.push((experiment, scheme, t));
        }
    }
    let model = hil_controllers::ells::EllsModel::of(&EllsNominal::default(), 1.0 / RATE_HZ);
    let report = Report {
        rig: "ells",
        rate_hz: RATE_HZ,
        nfc_pid_gains: model.pid(EllsGains::default().pid_bandwidth_hz),
        checks: checks(&runs),
        runs,
    };
    let markdown = markdown(&report);
    crate::write_report(args, &markdown, &report)?;
    let figures = if args.plots {
        draw_figures(&args.out, &traces)?
    } else {
        Vec::new()
    };
    Ok(Written { markdown, figures })
}

fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Load simulator force control: NFC, FFC, OBAC (5 kHz)\n"
    );
    let _ = writeln!(
        s,
        "Metrics over every period of the force command but the first; simulation | paper.\n"
    );
    for e in Experiment::ALL {
        let _ = writeln!(
            s,
            "## Table {}: {} loading\n",
            e.table(),
            e.name().replace('_', "-")
        );
        let _ = writeln!(
            s,
            "| controller | AA [%] | PL [°] | MTE [N] | MSE [N] | MSE vs true force [N] | at current limit |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for run in r.runs.iter().filter(|x| x.scenario == e.name()) {
            let _ = writeln!(
                s,
                "| {} | {:.1} \\| {:.1} | {:.1} \\| {:.1} | {:.0} \\| {:.0} | {:.1} \\| {:.1} | {:.1} | {:.1} % |",
                run.controller.to_uppercase(),
                run.aa_pct,
                run.paper.aa_pct,
                run.pl_deg,
                run.paper.pl_deg,
                run.mte_n,
                run.paper.mte_n,
                run.mse_n,
                run.paper.mse_n,
                run.mse_true_force_n,
                run.saturated_share * 100.0
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## The paper's claims\n");
    s.push_str(&crate::claims_markdown(
        r.checks
            .iter()
            .map(|c| (c.holds, c.claim.as_str(), c.evidence.as_str())),
    ));
    s
}

const COLORS: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(31, 119, 180),
];

fn series(values: &[f64], dt: f64) -> Vec<(f64, f64)> {
    sampled(values, dt, 1.0)
}

fn draw_figures(
    out: &Path,
    traces: &[(Experiment, EllsScheme, Trace)],
) -> StudyResult<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (figure, e) in (5..).zip(Experiment::ALL) {
        let of = |s: EllsScheme| {
            traces
                .iter()
                .find(|(x, y, _)| *x == e && *y == s)
                .map(|(_, _, t)| t)
                .expect("every combination ran")
        };
        let nfc = of(EllsScheme::Nfc);
        let mut lines = vec![Line {
            label: "command [N]".into(),
            color: COLORS[0],
            points: series(nfc.reference("force_n"), nfc.dt_s),
        }];
        for (i, s) in EllsScheme::ALL.iter().enumerate() {
            let t = of(*s);
            lines.push(Line {
                label: format!("{} [N]", s.name().to_uppercase()),
                color: COLORS[i + 1],
                points: series(t.sensor("force_n"), t.dt_s),
            });
        }
        let name = e.name().replace('_', "-");
        let mut chart = |file: String, title: String, lines: Vec<Line>| -> StudyResult<()> {
            let path = out.join(file);
            draw(&path, &title, "time [s]", &lines)?;
            written.push(path);
            Ok(())
        };
        chart(
            format!("fig{figure}a-{name}-force.png"),
            format!("Force tracking, {name} loading"),
            lines,
        )?;
        let mut lines = vec![Line {
            label: "rig's friction [N·m]".into(),
            color: COLORS[0],
            points: series(of(EllsScheme::Obac).truth("true_friction_nm"), nfc.dt_s),
        }];
        for (i, s) in [EllsScheme::Ffc, EllsScheme::Obac].iter().enumerate() {
            let t = of(*s);
            lines.push(Line {
                label: format!("{} estimate [N·m]", s.name().to_uppercase()),
                color: COLORS[i + 2],
                points: series(t.command("friction_estimate_nm"), t.dt_s),
            });
        }
        chart(
            format!("fig{figure}b-{name}-friction.png"),
            format!("Friction torque estimates, {name} loading"),
            lines,
        )?;
        let obac = of(EllsScheme::Obac);
        chart(
            format!("fig{figure}c-{name}-disturbance.png"),
            format!("ESO disturbance estimate as a speed, {name} loading"),
            vec![
                Line {
                    label: "tested actuator's speed [m/s]".into(),
                    color: COLORS[0],
                    points: series(obac.reference("actuator_velocity_m_s"), obac.dt_s),
                },
                Line {
                    label: "−Z3/kp [m/s]".into(),
                    color: COLORS[3],
                    points: series(obac.command("disturbance_speed_m_s"), obac.dt_s),
                },
            ],
        )?;
        chart(
            format!("fig{figure}d-{name}-zeta.png"),
            format!("OBAC's friction scale ζ̂ and the rig's, {name} loading"),
            vec![
                Line {
                    label: "rig's friction scale".into(),
                    color: COLORS[0],
                    points: series(obac.truth("true_friction_scale"), obac.dt_s),
                },
                Line {
                    label: "ζ̂".into(),
                    color: COLORS[1],
                    points: series(obac.command("zeta_hat"), obac.dt_s),
                },
            ],
        )?;
    }
    Ok(written)
}
