//! A model-exchange FMU integrated by hil (RK4, and the adaptive Dormand–Prince pair), checked
//! against the analytic response of its equations and against FMPy's simulation of the same
//! FMU with SUNDIALS' CVode; its events (a time event, a state event handled at the step's
//! end); and the FMU as the plant of a loop. The FMU is `tests/fmu/end-stop`, built here with
//! the system's C compiler: one library with both FMI versions' functions, packed with the
//! FMI 2.0 or the FMI 3.0 description.

use std::path::{Path, PathBuf};
use std::process::Command;

use hil_fmu::Fmu;
use hil_fmu::ode::Method;
use hil_tests::*;

const FORCE_N: f64 = 10.0;
const MASS_KG: f64 = 2.0;
const DAMPING: f64 = 1.5;
const STIFFNESS: f64 = 50.0;
const DT: f64 = 1e-3;
const TICKS: usize = 2000;

/// `tests/fmu/end-stop` compiled and packed as an FMI 2.0 FMU in `dir`.
fn end_stop_fmu(dir: &Path) -> PathBuf {
    end_stop_fmu_of(dir, 2)
}

/// The same, as an FMU of FMI `version` (2 or 3).
fn end_stop_fmu_of(dir: &Path, version: u32) -> PathBuf {
    let source = repo_file("tests/fmu/end-stop");
    let library = dir.join("end_stop.so");
    let built = Command::new("cc")
        .args(["-O2", "-shared", "-fPIC", "-o"])
        .arg(&library)
        .arg(source.join("end_stop.c"))
        .arg("-lm")
        .output()
        .expect("a C compiler (cc)");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let (fmu, description, platform) = match version {
        2 => (dir.join("end_stop.fmu"), "modelDescription.xml", "linux64"),
        _ => (
            dir.join("end_stop3.fmu"),
            "modelDescription3.xml",
            "x86_64-linux",
        ),
    };
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&fmu).unwrap());
    let options = zip::write::SimpleFileOptions::default();
    for (name, path) in [
        ("modelDescription.xml".to_string(), source.join(description)),
        (format!("binaries/{platform}/end_stop.so"), library),
    ] {
        zip.start_file(name, options).unwrap();
        std::io::copy(&mut std::fs::File::open(path).unwrap(), &mut zip).unwrap();
    }
    zip.finish().unwrap();
    fmu
}

/// The FMU stepped here at 1 ms with a constant force: position and velocity at every tick.
fn stepped(fmu: &Path, method: Method, parameters: &[(u32, f64)]) -> Vec<[f64; 2]> {
    let fmu = Fmu::open(fmu).unwrap();
    let mut instance = hil_fmu::instantiate(&fmu, "test", Some(method)).unwrap();
    for (vr, value) in parameters {
        instance.set_real(&[*vr], &[*value]).unwrap();
    }
    instance.initialize().unwrap();
    let mut out = Vec::with_capacity(TICKS + 1);
    let mut y = [0.0; 2];
    for k in 0..=TICKS {
        instance.get_real(&[8, 9], &mut y).unwrap();
        out.push(y);
        if k < TICKS {
            instance.set_real(&[7], &[FORCE_N]).unwrap();
            instance.do_step(k as f64 * DT, DT).unwrap();
        }
    }
    out
}

/// x(t) of m x'' + c x' + k x = F from rest (underdamped).
fn analytic(t: f64) -> f64 {
    let omega = (STIFFNESS / MASS_KG).sqrt();
    let zeta = DAMPING / (2.0 * (STIFFNESS * MASS_KG).sqrt());
    let omega_d = omega * (1.0 - zeta * zeta).sqrt();
    FORCE_N / STIFFNESS
        * (1.0
            - (-zeta * omega * t).exp()
                * ((omega_d * t).cos() + zeta * omega / omega_d * (omega_d * t).sin()))
}

/// FMPy with CVode on the same FMU: position and velocity at every 1 ms point (the last row
/// at that time, after an event there).
fn fmpy(fmu: &Path, tolerance: f64, start: &[&str]) -> Vec<[f64; 2]> {
    let out = Command::new("python3")
        .arg(repo_file("tests/python/fmu_me_simulate.py"))
        .arg(fmu)
        .args(["vir_v", &FORCE_N.to_string(), &DT.to_string()])
        .arg((TICKS as f64 * DT).to_string())
        .arg(tolerance.to_string())
        .arg("position_m,velocity_m_s")
        .args(start)
        .output()
        .expect("python3 with fmpy");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v["problems"].as_array().map(Vec::len),
        Some(0),
        "fmpy.validation: {}",
        v["problems"]
    );
    let column = |name: &str| -> Vec<f64> {
        v[name]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (time, x, velocity) = (column("time"), column("position_m"), column("velocity_m_s"));
    let mut at = vec![[f64::NAN; 2]; TICKS + 1];
    for (i, t) in time.iter().enumerate() {
        let k = (t / DT).round();
        if (t - k * DT).abs() < 1e-9 && (k as usize) <= TICKS {
            at[k as usize] = [x[i], velocity[i]];
        }
    }
    assert!(
        at.iter().all(|r| r[0].is_finite()),
        "a tick FMPy has no row for"
    );
    at
}

#[test]
fn a_model_exchange_fmu_is_integrated_as_its_equations_and_fmpy_say() {
    let dir = scratch("fmu-me");
    let fmu = end_stop_fmu(&dir);
    let description = Fmu::open(&fmu).unwrap().description;
    assert_eq!(
        (description.continuous_states, description.event_indicators),
        (2, 1)
    );
    assert!(description.co_simulation.is_none());
    // Against the analytic step response: RK4 with 10 steps a tick, and the adaptive pair.
    let rk4 = stepped(&fmu, Method::Rk4 { steps: 10 }, &[]);
    let adaptive = stepped(&fmu, Method::Adaptive { tolerance: 1e-10 }, &[]);
    let (mut worst_rk4, mut worst_adaptive): (f64, f64) = (0.0, 0.0);
    for k in 0..=TICKS {
        let exact = analytic(k as f64 * DT);
        worst_rk4 = worst_rk4.max((rk4[k][0] - exact).abs());
        worst_adaptive = worst_adaptive.max((adaptive[k][0] - exact).abs());
    }
    println!(
        "largest error against the analytic response: RK4 {worst_rk4:e} m, adaptive {worst_adaptive:e} m (of 0.35 m)"
    );
    assert!(worst_rk4 < 1e-10, "{worst_rk4}");
    assert!(worst_adaptive < 1e-8, "{worst_adaptive}");
    // Against FMPy's CVode, with a time event: the brake engages at 1 s exactly in both.
    let brake = [(5, 1.0)];
    let ours = stepped(&fmu, Method::Adaptive { tolerance: 1e-10 }, &brake);
    let theirs = fmpy(&fmu, 1e-10, &["brake_at_s=1.0"]);
    let mut worst: f64 = 0.0;
    for k in 0..=TICKS {
        worst = worst.max((ours[k][0] - theirs[k][0]).abs());
    }
    println!("hil (adaptive) and FMPy (CVode) differ by at most {worst:e} m with the brake at 1 s");
    assert!(worst < 1e-7, "{worst}");
    // The same model as an FMI 3.0 FMU: integrated here it is the FMI 2.0 one bit for bit,
    // and FMPy's FMI 3.0 simulation of it agrees as its FMI 2.0 one does.
    let fmu3 = end_stop_fmu_of(&dir, 3);
    let description = Fmu::open(&fmu3).unwrap().description;
    assert_eq!(
        (description.continuous_states, description.event_indicators),
        (2, 1)
    );
    let ours3 = stepped(&fmu3, Method::Adaptive { tolerance: 1e-10 }, &brake);
    for k in 0..=TICKS {
        assert_eq!(
            ours3[k][0].to_bits(),
            ours[k][0].to_bits(),
            "FMI 3.0 at tick {k}"
        );
    }
    let theirs3 = fmpy(&fmu3, 1e-10, &["brake_at_s=1.0"]);
    let worst3 = (0..=TICKS).fold(0.0f64, |w, k| w.max((ours3[k][0] - theirs3[k][0]).abs()));
    println!("FMI 3.0: hil and FMPy (CVode) differ by at most {worst3:e} m");
    assert!(worst3 < 1e-7, "{worst3}");
    // The brake changed the motion: without it the carriage still swings at 2 s.
    assert!((ours[TICKS][0] - adaptive[TICKS][0]).abs() > 1e-3);
}

/// A state event (the end stop) is handled at the end of the tick it happened in: no position
/// reported beyond the stop, the velocity reversed by the restitution there, within one tick
/// of where FMPy's root finding puts the impact.
#[test]
fn a_state_event_is_handled_at_the_end_of_its_tick() {
    let dir = scratch("fmu-me-event");
    let fmu = end_stop_fmu(&dir);
    let stop = 0.3;
    let ours = stepped(&fmu, Method::Rk4 { steps: 10 }, &[(3, stop)]);
    let theirs = fmpy(&fmu, 1e-10, &["stop_m=0.3"]);
    let first_bounce = |run: &[[f64; 2]]| run.iter().position(|r| r[1] < 0.0 && r[0] > 0.25);
    let (k_ours, k_theirs) = (first_bounce(&ours).unwrap(), first_bounce(&theirs).unwrap());
    println!("the carriage bounces at tick {k_ours} here, {k_theirs} in FMPy");
    assert!(k_ours.abs_diff(k_theirs) <= 1, "{k_ours} vs {k_theirs}");
    assert!(
        ours.iter().all(|r| r[0] <= stop),
        "a position beyond the stop"
    );
    assert_eq!(ours[k_ours][0], stop, "clamped at the stop by the event");
    let before = ours[k_ours - 1][1];
    assert!(before > 0.0 && ours[k_ours][1] < 0.0);
}

/// The FMU as the plant of a lockstep loop (`integrator = "rk4"`), bound by names (its `vir_v`
/// in V, its `position_m` in m, as the EMPS rig's): its recording is what the FMU gives for the
/// recorded commands, integrated here the same way, bit for bit. A variable bound to a signal
/// of another unit is refused by name.
#[test]
fn a_model_exchange_fmu_is_the_plant_of_a_loop() {
    let dir = scratch("fmu-me-loop");
    let fmu = end_stop_fmu(&dir);
    let config = dir.join("loop.toml");
    std::fs::write(
        &config,
        format!(
            "[plant]\nkind = \"fmu\"\npath = \"{}\"\nintegrator = \"rk4\"\nrk4_steps = 4\n\
             [plant.parameters]\nmass_kg = 20.0\n",
            fmu.display()
        ),
    )
    .unwrap();
    let out = dir.join("run");
    let name = loop_name("fmu-me-loop");
    hil_ok(&[
        "up",
        "--config",
        config.to_str().unwrap(),
        "--scenario",
        "p2p",
        "--ticks",
        "2000",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = summary(&out);
    assert_eq!(s["ticks"], 2000);
    assert_eq!(s["lost"], 0);
    let rec = recording(&out.join("run.mcap"));
    let command = rec.channel("command").unwrap().column("vir_v").unwrap();
    let sensor = rec.channel("sensor").unwrap().column("position_m").unwrap();
    let fmu = Fmu::open(&fmu).unwrap();
    let mut instance =
        hil_fmu::instantiate(&fmu, "replay", Some(Method::Rk4 { steps: 4 })).unwrap();
    instance.set_real(&[0], &[20.0]).unwrap();
    instance.initialize().unwrap();
    let mut y = [0.0];
    for (k, u) in command.iter().enumerate() {
        instance.get_real(&[8], &mut y).unwrap();
        assert_eq!(y[0].to_bits(), sensor[k].to_bits(), "sensor {k}");
        instance.set_real(&[7], &[*u]).unwrap();
        instance.do_step(k as f64 * DT, DT).unwrap();
    }
    let moved = sensor.iter().cloned().fold(f64::MIN, f64::max);
    println!("the carriage moved to {moved:.4} m under the cascade");
    assert!(moved > 1e-3, "{moved}");
    // Refused before anything starts, in one line each: a tolerance that is no tolerance, and
    // the rig's position bound to the FMU's velocity (naming both units).
    let refused = |name: &str, plant: &str| {
        std::fs::write(
            &config,
            format!(
                "[plant]\nkind = \"fmu\"\npath = \"{}\"\n{plant}",
                dir.join("end_stop.fmu").display()
            ),
        )
        .unwrap();
        let out = hil(&[
            "up",
            "--config",
            config.to_str().unwrap(),
            "--ticks",
            "10",
            "--loop",
            &loop_name(name),
            "--quiet",
            "--out",
            dir.join(name).to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{name}: bad input");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // The plan's refusal, before any process starts, and the plant process's, once it has
    // read the FMU's description: both the user's input at fault.
    let err = refused("tolerance", "integrator = \"adaptive\"\ntolerance = 2.0\n");
    assert!(err.contains("[plant] tolerance = 2"), "{err}");
    let err = refused("unit", "[plant.outputs]\nposition_m = \"velocity_m_s\"\n");
    assert!(
        err.contains(
            "FMU `EndStop`: variable `velocity_m_s` is in m/s, the rig's `position_m` in m"
        ),
        "{err}"
    );
}
