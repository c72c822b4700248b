//! `hil ident friction`: the friction identification of the load simulator study (seed 000
//! §3) on the simulated bench. Constant-speed runs in both directions, denser at low speed,
//! under several constant loads give the static curve; differential evolution fits
//! `[a_c, b_c, a_s, b_s, σ2, ω_st]` per direction to it. A slow torque ramp without load gives
//! the pre-slip displacement, to which differential evolution fits `[σ0, σ1]` with the static
//! parameters just found.

use std::path::{Path, PathBuf};

use hil_figures::{Line, PALETTE, RGBColor, draw, heatmap};
use hil_rig::ells::{EllsRig, ImprovedLuGre, LoadFriction};
use hil_sim::ells::bench::{self, BenchNoise};
use metaheuristics_nature as mh;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::report::write;
use crate::{IdentError, IdentResult};

/// What `hil ident friction` does.
#[derive(Debug, Clone)]
pub struct FrictionOptions {
    /// Also write the identified and true parameters as JSON here.
    pub json: Option<PathBuf>,
    /// Directory for the Markdown table, the JSON and the figures.
    pub out: PathBuf,
    /// Seed of the sensors' noise and of the optimiser.
    pub seed: u64,
    /// Generations of differential evolution per fit.
    pub generations: u64,
}

/// What the bench tells as it goes: the work in all, each stage, each step done.
pub trait BenchProgress: Sync {
    fn total(&self, _steps: u64) {}
    fn stage(&self, _name: &'static str) {}
    fn done(&self, _steps: u64) {}
}

impl BenchProgress for () {}

/// What the identification wrote: its report (Markdown, also `report.md`) and its figures.
pub struct FrictionWritten {
    pub report: FrictionReport,
    pub markdown: String,
    pub figures: Vec<PathBuf>,
}

/// Loads of the static runs [N], and speeds, denser at low speed [rad/s].
const LOADS_N: [f64; 5] = [0.0, 300.0, 600.0, 900.0, 1200.0];
const SPEEDS: [f64; 16] = [
    0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0,
];
/// The bench's sensors: the drive's current measurement and the force sensor.
const NOISE: BenchNoise = BenchNoise {
    current_sd_a: 0.02,
    force_sd_n: 8.0,
};
const BENCH_RATE_HZ: f64 = 5000.0;
const AVERAGE_S: f64 = 0.5;
/// Pre-slip test: torque ramp and length (to 80 % of the smaller unloaded break-away torque).
const PRESLIP_S: f64 = 2.0;

#[derive(Debug, Clone, Serialize)]
pub struct StaticPoint {
    pub speed_rad_s: f64,
    pub load_n: f64,
    pub torque_nm: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Parameter {
    pub name: &'static str,
    pub direction: &'static str,
    pub true_value: f64,
    pub identified: f64,
    pub relative_error: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct FrictionReport {
    pub parameters: Vec<Parameter>,
    /// Rms of the static fit's residual per direction [N·m], and of the torque noise left in
    /// each averaged point by the sensors [N·m].
    pub static_residual_rms_nm: [f64; 2],
    pub point_noise_sd_nm: f64,
    pub preslip_residual_rms_rad: f64,
    pub points: Vec<StaticPoint>,
}

fn fit_static(
    points: &[&StaticPoint],
    seed: u64,
    generations: u64,
    bar: &dyn BenchProgress,
) -> LoadFriction {
    // [a_c, b_c, a_s, b_s, σ2, ω_st]
    let bound = [
        [0.0, 5e-4],
        [0.0, 1.5],
        [0.0, 5e-4],
        [0.0, 1.5],
        [0.0, 0.1],
        [0.01, 3.0],
    ];
    let cost = |p: &[f64; 6]| -> f64 {
        let d = LoadFriction {
            a_c: p[0],
            b_c: p[1],
            a_s: p[2],
            b_s: p[3],
            sigma2: p[4],
            omega_st: p[5],
        };
        points
            .iter()
            .map(|q| {
                let levels = d.at(q.load_n);
                let model = q.speed_rad_s.signum()
                    * hil_rig::friction::stribeck(levels, q.speed_rad_s)
                    + d.sigma2 * q.speed_rad_s;
                (q.torque_nm - model).powi(2)
            })
            .sum()
    };
    let solver = mh::Solver::build(mh::De::default(), mh::Fx::new(&bound, cost))
        .seed(seed)
        .task(|ctx| ctx.r#gen >= generations)
        .callback(|_| bar.done(1))
        .solve();
    let p = solver.as_best_xs();
    LoadFriction {
        a_c: p[0],
        b_c: p[1],
        a_s: p[2],
        b_s: p[3],
        sigma2: p[4],
        omega_st: p[5],
    }
}

/// Runs the bench's experiments, fits the model to them, and writes report, JSON and figures.
pub fn friction(args: &FrictionOptions, bar: &dyn BenchProgress) -> IdentResult<FrictionWritten> {
    if args.generations == 0 {
        return Err(IdentError::Input(
            "--generations 0: must be at least 1".into(),
        ));
    }
    // The identification day: the rig's friction is the model's (no drift), so that the
    // identified values can be compared with the true ones.
    let rig = EllsRig::default();
    let truth = rig.nominal.friction.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let runs = (LOADS_N.len() * SPEEDS.len() * 2) as u64;
    bar.total(runs + 3 * args.generations);
    bar.stage("constant-speed runs");
    let points = constant_speed_runs(&rig, &truth, &mut rng, bar);
    bar.stage("static fit, positive");
    let positive: Vec<&StaticPoint> = points.iter().filter(|p| p.speed_rad_s > 0.0).collect();
    let negative: Vec<&StaticPoint> = points.iter().filter(|p| p.speed_rad_s < 0.0).collect();
    let fit_p = fit_static(&positive, args.seed, args.generations, bar);
    bar.stage("static fit, negative");
    let fit_n = fit_static(&negative, args.seed + 1, args.generations, bar);

    bar.stage("pre-slip fit");
    let preslip = fit_preslip(&rig, &truth, (fit_p, fit_n), args, bar);

    let report = FrictionReport {
        parameters: parameters(&truth, &fit_p, &fit_n, preslip.sigma0, preslip.sigma1),
        static_residual_rms_nm: [
            static_residual_rms(&positive, &fit_p),
            static_residual_rms(&negative, &fit_n),
        ],
        point_noise_sd_nm: point_noise_sd(&rig),
        preslip_residual_rms_rad: preslip.residual_rms_rad,
        points,
    };

    let markdown = markdown(&report);
    write_report(args, &markdown, &report)?;
    let figures = draw_figures(
        &args.out,
        &report,
        &fit_p,
        &fit_n,
        &preslip.measured,
        &preslip.fitted,
    )?;
    Ok(FrictionWritten {
        report,
        markdown,
        figures,
    })
}

/// The static curve: one averaged torque per load, speed and direction.
fn constant_speed_runs(
    rig: &EllsRig,
    truth: &ImprovedLuGre,
    rng: &mut ChaCha8Rng,
    bar: &dyn BenchProgress,
) -> Vec<StaticPoint> {
    let mut points = Vec::new();
    for &load in &LOADS_N {
        for &speed in &SPEEDS {
            for direction in [1.0, -1.0] {
                let w = direction * speed;
                // Long enough for the bristles to settle: many times g/(σ0·|ω|).
                let settle = (20.0 * 0.6 / (truth.sigma0 * speed)).clamp(0.05, 2.0);
                let torque = bench::constant_speed(
                    rig,
                    w,
                    -load,
                    settle,
                    AVERAGE_S,
                    BENCH_RATE_HZ,
                    NOISE,
                    rng,
                );
                points.push(StaticPoint {
                    speed_rad_s: w,
                    load_n: -load,
                    torque_nm: torque,
                });
                bar.done(1);
            }
        }
    }
    points
}

/// Rms of one direction's static fit residual [N·m].
fn static_residual_rms(pts: &[&StaticPoint], d: &LoadFriction) -> f64 {
    (pts.iter()
        .map(|q| {
            let m = q.speed_rad_s.signum()
                * hil_rig::friction::stribeck(d.at(q.load_n), q.speed_rad_s)
                + d.sigma2 * q.speed_rad_s;
            (q.torque_nm - m).powi(2)
        })
        .sum::<f64>()
        / pts.len() as f64)
        .sqrt()
}

/// The pre-slip test and its fit: the displacement measured under the ramp and the fitted
/// model's, as `bench::preslip` gives them, the fitted `σ0`, `σ1`, and the residual's rms.
struct Preslip {
    measured: Vec<(f64, f64, f64)>,
    fitted: Vec<(f64, f64, f64)>,
    sigma0: f64,
    sigma1: f64,
    residual_rms_rad: f64,
}

/// Fits `[σ0, σ1]` to the pre-slip displacement under a slow torque ramp, with the static
/// parameters just found.
fn fit_preslip(
    rig: &EllsRig,
    truth: &ImprovedLuGre,
    (fit_p, fit_n): (LoadFriction, LoadFriction),
    args: &FrictionOptions,
    bar: &dyn BenchProgress,
) -> Preslip {
    let ramp = 0.8 * truth.positive.b_s.min(truth.negative.b_s) / PRESLIP_S;
    let measured = bench::preslip(rig, truth, ramp, PRESLIP_S, 1000.0);
    let with = |sigma0: f64, sigma1: f64| ImprovedLuGre {
        sigma0,
        sigma1,
        positive: fit_p,
        negative: fit_n,
    };
    // log10 of σ0 and σ1: both span decades.
    let bound = [[1.0, 4.0], [-2.0, 1.0]];
    let cost = |p: &[f64; 2]| -> f64 {
        let model = bench::preslip(
            rig,
            &with(10f64.powf(p[0]), 10f64.powf(p[1])),
            ramp,
            PRESLIP_S,
            1000.0,
        );
        model
            .iter()
            .zip(&measured)
            .map(|(a, b)| (a.2 - b.2).powi(2))
            .sum()
    };
    let preslip_generations = (args.generations / 4).max(1);
    // The solver borrows `measured` through its cost: it ends here, so that `measured` can go
    // into the result.
    let (sigma0, sigma1) = {
        let solver = mh::Solver::build(mh::De::default(), mh::Fx::new(&bound, cost))
            .pop_num(20)
            .seed(args.seed)
            .task(|ctx| ctx.r#gen >= preslip_generations)
            .callback(|_| bar.done(4))
            .solve();
        let p = solver.as_best_xs();
        (10f64.powf(p[0]), 10f64.powf(p[1]))
    };
    let fitted = bench::preslip(rig, &with(sigma0, sigma1), ramp, PRESLIP_S, 1000.0);
    let residual_rms_rad = (fitted
        .iter()
        .zip(&measured)
        .map(|(a, b)| (a.2 - b.2).powi(2))
        .sum::<f64>()
        / measured.len() as f64)
        .sqrt();
    Preslip {
        measured,
        fitted,
        sigma0,
        sigma1,
        residual_rms_rad,
    }
}

/// Table 1: every parameter, true and identified, per direction, then the two shared ones.
fn parameters(
    truth: &ImprovedLuGre,
    fit_p: &LoadFriction,
    fit_n: &LoadFriction,
    sigma0: f64,
    sigma1: f64,
) -> Vec<Parameter> {
    let mut parameters = Vec::new();
    let mut push = |name: &'static str, direction: &'static str, t: f64, i: f64| {
        parameters.push(Parameter {
            name,
            direction,
            true_value: t,
            identified: i,
            relative_error: (i - t) / t,
        });
    };
    for (dir, t, i) in [
        ("positive", &truth.positive, fit_p),
        ("negative", &truth.negative, fit_n),
    ] {
        push("a_c", dir, t.a_c, i.a_c);
        push("b_c", dir, t.b_c, i.b_c);
        push("a_s", dir, t.a_s, i.a_s);
        push("b_s", dir, t.b_s, i.b_s);
        push("sigma2", dir, t.sigma2, i.sigma2);
        push("omega_st", dir, t.omega_st, i.omega_st);
    }
    push("sigma0", "both", truth.sigma0, sigma0);
    push("sigma1", "both", truth.sigma1, sigma1);
    parameters
}

/// The torque noise the sensors leave in each averaged point [N·m]: the measure the static
/// fit's residual is judged against.
fn point_noise_sd(rig: &EllsRig) -> f64 {
    (NOISE.current_sd_a * rig.nominal.torque_constant_nm_a)
        .hypot(NOISE.force_sd_n / rig.nominal.ks())
        / (AVERAGE_S * BENCH_RATE_HZ).sqrt()
}

/// `report.md` and `results.json` in the output directory, and the JSON also where `--json`
/// asks.
fn write_report(
    args: &FrictionOptions,
    markdown: &str,
    report: &FrictionReport,
) -> IdentResult<()> {
    std::fs::create_dir_all(&args.out).map_err(|source| IdentError::Write {
        path: args.out.display().to_string(),
        source,
    })?;
    write(&args.out.join("report.md"), markdown)?;
    let json = serde_json::to_string_pretty(report)?;
    write(&args.out.join("results.json"), &json)?;
    if let Some(path) = &args.json {
        write(path, &json)?;
    }
    Ok(())
}

fn markdown(r: &FrictionReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Friction identification of the load simulator (Table 1)\n"
    );
    let _ = writeln!(s, "| parameter | direction | true | identified | error |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for p in &r.parameters {
        let _ = writeln!(
            s,
            "| {} | {} | {:.4e} | {:.4e} | {:+.2} % |",
            p.name,
            p.direction,
            p.true_value,
            p.identified,
            p.relative_error * 100.0
        );
    }
    let _ = writeln!(
        s,
        "\nStatic fit residual rms {:.4} / {:.4} N·m (positive / negative) against {:.4} N·m of \
         sensor noise per averaged point; pre-slip fit residual rms {:.2e} rad (one encoder \
         count is {:.2e} rad).",
        r.static_residual_rms_nm[0],
        r.static_residual_rms_nm[1],
        r.point_noise_sd_nm,
        r.preslip_residual_rms_rad,
        std::f64::consts::TAU / EllsRig::default().nominal.encoder_counts_per_rev
    );
    s
}

const COLORS: [RGBColor; 7] = PALETTE;

fn draw_figures(
    out: &Path,
    r: &FrictionReport,
    fit_p: &LoadFriction,
    fit_n: &LoadFriction,
    measured: &[(f64, f64, f64)],
    fitted: &[(f64, f64, f64)],
) -> IdentResult<Vec<PathBuf>> {
    let mut figures = Vec::new();
    // Fig. 2a as one Stribeck curve per load: the surface's cross-sections.
    let mut lines = Vec::new();
    for (i, &load) in LOADS_N.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let mut curve = Vec::new();
        for k in -400..=400 {
            let w = 12.0 * k as f64 / 400.0;
            if w == 0.0 {
                continue;
            }
            let d = if w > 0.0 { fit_p } else { fit_n };
            curve.push((
                w,
                w.signum() * hil_rig::friction::stribeck(d.at(-load), w) + d.sigma2 * w,
            ));
        }
        lines.push(Line {
            label: format!("identified, |F_L| = {load:.0} N [N·m]"),
            color,
            points: curve,
        });
        lines.push(Line {
            label: format!("measured, |F_L| = {load:.0} N [N·m]"),
            color: RGBColor(color.0 / 2, color.1 / 2, color.2 / 2),
            points: {
                let mut v: Vec<(f64, f64)> = r
                    .points
                    .iter()
                    .filter(|p| p.load_n == -load)
                    .map(|p| (p.speed_rad_s, p.torque_nm))
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            },
        });
    }
    let path = out.join("fig2a-friction-surface.png");
    heatmap(
        &path,
        "Identified friction torque over speed and load [N·m]",
        ("motor speed [rad/s]", "|F_L| [N]"),
        (-3.0..3.0, 0.0..1200.0),
        (150, 60),
        |w, load| {
            let d = if w >= 0.0 { fit_p } else { fit_n };
            w.signum() * hil_rig::friction::stribeck(d.at(load), w) + d.sigma2 * w
        },
    )?;
    figures.push(path.clone());
    let path = out.join("fig2a-friction-speed-load.png");
    draw(
        &path,
        "Friction torque against speed, one curve per load",
        "motor speed [rad/s]",
        &lines,
    )?;
    figures.push(path.clone());
    let path = out.join("fig2b-preslip.png");
    draw(
        &path,
        "Pre-slip displacement under a slow torque ramp, no load",
        "motor torque [N·m]",
        &[
            Line {
                label: "measured (encoder) [rad]".into(),
                color: COLORS[0],
                points: measured.iter().map(|p| (p.1, p.2)).collect(),
            },
            Line {
                label: "identified model [rad]".into(),
                color: COLORS[3],
                points: fitted.iter().map(|p| (p.1, p.2)).collect(),
            },
        ],
    )?;
    figures.push(path);
    Ok(figures)
}
