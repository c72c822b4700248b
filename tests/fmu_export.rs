//! The rigs as FMUs (`hil export-fmu`), checked by others: FMPy (the reference simulator)
//! validates each exported FMU and simulates it with the same inputs as the rig's plant runs
//! with in this process, and the outputs agree; the FMU as the plant of a loop gives the
//! simulated plant's recording bit for bit; what a user gets wrong is refused in one line.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use hil_contract::Layout;
use hil_rig::RigConfig;
use hil_tests::*;

/// `hil export-fmu` with `args`, into `dir/<name>`: the FMU's path.
fn export(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut all = vec!["export-fmu", "--out", out.to_str().unwrap()];
    all.extend(args);
    let done = hil_ok(&all);
    let said = String::from_utf8_lossy(&done.stdout);
    assert!(
        said.starts_with(&format!("wrote {}", out.display())),
        "{said}"
    );
    out
}

/// What FMPy says of the FMU at `path` and gives for `inputs` (one column per input, a row per
/// sample period from t = 0) over `steps` periods: `tests/python/fmu_export_check.py`.
fn fmpy(
    dir: &Path,
    path: &Path,
    inputs: &[(&str, Vec<f64>)],
    period_s: f64,
    steps: usize,
    outputs: &[String],
) -> serde_json::Value {
    let csv = dir.join(format!(
        "{}.inputs.csv",
        path.file_stem().unwrap().to_string_lossy()
    ));
    let mut file = std::fs::File::create(&csv).unwrap();
    let names: Vec<&str> = inputs.iter().map(|(n, _)| *n).collect();
    writeln!(file, "time,{}", names.join(",")).unwrap();
    for k in 0..=steps {
        // The times as FMPy computes its communication points: start + k·interval.
        let row: Vec<String> = inputs.iter().map(|(_, v)| format!("{:?}", v[k])).collect();
        writeln!(file, "{:?},{}", k as f64 * period_s, row.join(",")).unwrap();
    }
    drop(file);
    let out = Command::new("python3")
        .arg(repo_file("tests/python/fmu_export_check.py"))
        .arg(path)
        .arg(&csv)
        .arg(format!("{period_s:?}"))
        .arg(format!("{:?}", steps as f64 * period_s))
        .arg(outputs.join(","))
        .output()
        .expect("python3 with fmpy (tests/requirements.txt)");
    assert!(
        out.status.success(),
        "FMPy on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from FMPy")
}

/// The rig's plant in this process, stepped as the loop's plant process steps it, against
/// FMPy's simulation of its FMU with the same inputs: every output at every communication
/// point within 1e-9 relative. Returns the largest relative difference seen.
fn fmpy_equals_the_plant(dir: &Path, fmu: &Path, rig: &RigConfig, seed: u64) -> f64 {
    let signals = rig.signals();
    let period_s = 1.0 / rig.natural_rate_hz();
    let steps = 1000;
    // A drive command that moves the axis both ways, with a step in it.
    let command: Vec<f64> = (0..=steps)
        .map(|k| {
            let t = k as f64 * period_s;
            let amplitude = match rig {
                RigConfig::Ells(_) => 0.5,
                _ => 2.0,
            };
            amplitude * (2.0 * std::f64::consts::PI * 3.0 * t / (steps as f64 * period_s)).sin()
                + if k > steps / 2 { 0.3 } else { 0.0 }
        })
        .collect();
    let input = signals.inputs[0].name.as_str();
    let outputs: Vec<String> = signals
        .sensor
        .iter()
        .chain(&signals.truth)
        .map(|s| s.name.clone())
        .collect();
    // The disturbance inputs given too, at zero, as the plant here gets them.
    let variables = hil_fmu::Fmu::open(fmu).unwrap().description;
    let mut inputs = vec![(input, command.clone())];
    inputs.extend(
        variables
            .names_of(hil_fmu::Causality::Input)
            .into_iter()
            .filter(|n| *n != input)
            .map(|n| (n, vec![0.0; steps + 1])),
    );
    let got = fmpy(dir, fmu, &inputs, period_s, steps, &outputs);
    let problems = got["problems"].as_array().expect("problems");
    assert!(problems.is_empty(), "fmpy.validation: {problems:?}");
    assert_eq!(got["co_simulation"], true);
    assert_eq!(got["time"].as_array().unwrap().len(), steps + 1);
    let disturbances = Layout::new(signals.disturbances.iter().cloned());
    let mut plant = hil_sim::build(rig, &disturbances, period_s, seed).unwrap();
    let mut sensor = vec![0.0; signals.sensor.len()];
    let mut truth = vec![0.0; signals.truth.len()];
    let zeros = vec![0.0; signals.disturbances.len()];
    let mut worst: f64 = 0.0;
    for (k, u) in command.iter().enumerate() {
        plant.measure(k as u64, &mut sensor);
        plant.truth(&mut truth);
        for (name, ours) in outputs.iter().zip(sensor.iter().chain(&truth)) {
            let theirs = got[name][k].as_f64().unwrap();
            let scale = ours.abs().max(theirs.abs());
            let relative = if scale == 0.0 {
                0.0
            } else {
                (ours - theirs).abs() / scale
            };
            assert!(
                relative <= 1e-9,
                "{}: {name} at step {k}: FMPy {theirs}, in-process {ours}",
                fmu.display()
            );
            worst = worst.max(relative);
        }
        plant.advance(&[*u], &zeros);
    }
    let moved = got[&outputs[0]]
        .as_array()
        .unwrap()
        .iter()
        .any(|v| v.as_f64() != got[&outputs[0]][0].as_f64());
    assert!(moved, "{}: the first output never changed", fmu.display());
    worst
}

fn rig(kind: &str) -> RigConfig {
    toml::from_str(&format!("kind = \"{kind}\"")).unwrap()
}

/// Every rig exported (FMI 3.0, and 2.0 for the EMPS axis) is an FMU that FMPy validates and
/// whose simulation equals the rig's plant run here with the same input.
#[test]
fn every_rig_exported_is_an_fmu_that_fmpy_simulates_as_the_rigs_plant() {
    let dir = scratch("fmu-export");
    for (kind, fmi) in [
        ("emps", "3"),
        ("emps", "2"),
        ("emps-lqg", "3"),
        ("ells", "3"),
    ] {
        let fmu = export(
            &dir,
            &format!("{kind}-{fmi}.fmu"),
            &["--rig", kind, "--fmi", fmi],
        );
        let worst = fmpy_equals_the_plant(&dir, &fmu, &rig(kind), 1);
        println!(
            "{kind} (FMI {fmi}): FMPy and the in-process plant differ by at most {worst:e} (relative)"
        );
    }
}

/// The effects with memory — a Bouc–Wen hysteresis and the elasto-slide elements of a learned
/// position history — export with their numbers as parameters, and FMPy's simulation of the
/// FMU equals the plant run here: the state they carry steps the same way in both.
#[test]
fn an_axis_with_a_hysteresis_exports_as_an_fmu_that_fmpy_simulates_as_the_plant() {
    let dir = scratch("fmu-export-hysteresis");
    let config = dir.join("hysteresis.toml");
    let text = r#"[rig]
kind = "emps"

[[rig.effects]]
effect = "bouc_wen"
hysteresis_stiffness_n_m = 3000.0
beta_gamma_per_m = 100.0
beta_delta_per_m = 20.0

[[rig.effects]]
effect = "learned"
variable = "position_history"
knots = [0.0005, 0.002]
values = [4.0, -1.5]
"#;
    std::fs::write(&config, text).unwrap();
    let fmu = export(
        &dir,
        "hysteresis.fmu",
        &["--config", config.to_str().unwrap()],
    );
    let file: toml::Table = toml::from_str(text).unwrap();
    let rig: RigConfig = file["rig"].clone().try_into().unwrap();
    let worst = fmpy_equals_the_plant(&dir, &fmu, &rig, 1);
    println!("hysteresis: FMPy and the in-process plant differ by at most {worst:e}");
    let description = hil_fmu::Fmu::open(&fmu).unwrap().description;
    for (name, value) in [
        ("effects[0].beta_gamma_per_m", 100.0),
        ("effects[1].knots[1]", 0.002),
        ("effects[1].values[1]", -1.5),
    ] {
        let variable = description
            .variable(name)
            .unwrap_or_else(|| panic!("{name} in {}", fmu.display()));
        assert_eq!(
            variable.start.as_deref().map(|s| s.parse::<f64>().unwrap()),
            Some(value),
            "{name}"
        );
    }
}

/// The axis identified from the EMPS benchmark's record (`hil ident --write-plant`) exports
/// with the identified numbers as the FMU's parameters, effects included, and FMPy's
/// simulation of it equals that model run here.
#[test]
fn an_identified_axis_exports_with_its_identified_parameters() {
    let dir = scratch("fmu-export-ident");
    let written = dir.join("identified.toml");
    hil_ok(&[
        "ident",
        "--data",
        data("emps/emps_train.csv").to_str().unwrap(),
        "--input-gain",
        "35.15",
        "--write-plant",
        written.to_str().unwrap(),
        "--json",
        dir.join("ident.json").to_str().unwrap(),
    ]);
    let fmu = export(
        &dir,
        "identified.fmu",
        &["--config", written.to_str().unwrap()],
    );
    let text = std::fs::read_to_string(&written).unwrap();
    let file: toml::Table = toml::from_str(&text).unwrap();
    let identified: RigConfig = file["rig"].clone().try_into().unwrap();
    let table = file["rig"].as_table().unwrap();
    let effects = table["effects"].as_array().expect("effects identified");
    assert!(!effects.is_empty(), "{text}");
    let worst = fmpy_equals_the_plant(&dir, &fmu, &identified, 1);
    println!("identified EMPS axis: FMPy and the in-process plant differ by at most {worst:e}");
    // The identified numbers are the FMU's parameters, by their places in the rig's table.
    let description = hil_fmu::Fmu::open(&fmu).unwrap().description;
    let mass = description.variable("mass_kg").expect("mass_kg");
    assert_eq!(
        mass.start.as_deref().map(|s| s.parse::<f64>().unwrap()),
        table["mass_kg"].as_float()
    );
    // A number of the first effect: a field, or the first of a list (a learned table's
    // `values[0]`).
    let (name, value) = effects[0]
        .as_table()
        .unwrap()
        .iter()
        .find_map(|(k, v)| match v {
            toml::Value::Array(a) => a
                .first()
                .and_then(toml::Value::as_float)
                .map(|f| (format!("{k}[0]"), f)),
            v => v.as_float().map(|f| (k.clone(), f)),
        })
        .expect("a number in the first effect");
    let variable = description
        .variable(&format!("effects[0].{name}"))
        .unwrap_or_else(|| panic!("effects[0].{name} in {}", fmu.display()));
    assert_eq!(
        variable.start.as_deref().map(|s| s.parse::<f64>().unwrap()),
        Some(value)
    );
}

/// A lockstep loop whose plant is the exported EMPS FMU (FMI 3.0 and 2.0), bound by names
/// alone, records what the loop with the simulated plant records, bit for bit: sensor and
/// command, with the benchmark's pulses fed to the FMU's disturbance input.
#[test]
fn the_exported_emps_fmu_as_the_plant_of_a_loop_records_the_simulated_plants_loop() {
    let dir = scratch("fmu-export-loop");
    let run = |name: &str, plant: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "up",
            "--scenario",
            "emps-pulses",
            "--ticks",
            "3000",
            "--loop",
        ];
        let loop_name = loop_name(name);
        args.push(&loop_name);
        args.extend(plant);
        args.extend(["--quiet", "--out", out.to_str().unwrap()]);
        hil_ok(&args);
        let s = summary(&out);
        assert_eq!(s["ticks"], 3000, "{name}");
        assert_eq!(s["lost"], 0, "{name}");
        (recording(&out.join("run.mcap")), s)
    };
    let (simulated, _) = run("sim", &["--plant", "sim"]);
    for fmi in ["3", "2"] {
        let fmu = export(
            &dir,
            &format!("emps-{fmi}.fmu"),
            &["--rig", "emps", "--fmi", fmi],
        );
        let (through_fmu, s) = run(
            &format!("fmu{fmi}"),
            &["--plant", "fmu", "--fmu", fmu.to_str().unwrap()],
        );
        for (stream, field) in [
            ("sensor", "position_m"),
            ("command", "vir_v"),
            ("reference", "input_disturbance_v"),
        ] {
            let a = simulated.channel(stream).unwrap().column(field).unwrap();
            let b = through_fmu.channel(stream).unwrap().column(field).unwrap();
            assert_eq!(a.len(), b.len(), "{stream}.{field}");
            for (k, (x, y)) in a.iter().zip(b).enumerate() {
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "FMI {fmi}: {stream}.{field} at tick {k}: {x} simulated, {y} through the FMU"
                );
            }
        }
        let pulses = simulated
            .channel("reference")
            .unwrap()
            .column("input_disturbance_v")
            .unwrap();
        assert!(pulses.iter().any(|p| *p != 0.0), "the scenario has pulses");
        // Its cost per tick is measured and reported.
        let step = &s["model_step_ns"];
        assert_eq!(step["count"], 3000, "{s}");
        println!(
            "FMI {fmi}: the FMU's step p50 {} ns, p99 {} ns",
            step["p50_ns"], step["p99_ns"]
        );
    }
    // In real time too: paced by the clock, every tick recorded.
    let fmu = dir.join("emps-3.fmu");
    let out = dir.join("realtime");
    let name = loop_name("fmu-realtime");
    hil_ok(&[
        "up",
        "--mode",
        "realtime",
        "--plant",
        "fmu",
        "--fmu",
        fmu.to_str().unwrap(),
        "--scenario",
        "p2p",
        "--ticks",
        "1000",
        "--loop",
        &name,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = summary(&out);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ticks"], 1000);
    assert_eq!(s["lost"], 0);
    assert_eq!(s["model_step_ns"]["count"], 1000, "{s}");
    println!(
        "real time through the FMU: {} deadline misses, wall {} s",
        s["deadline_misses"], s["wall_s"]
    );
}

/// What a user gets wrong with an exported FMU is refused in one line naming it: an FMU without
/// a binary for this platform, a parameter the rig refuses (at initialisation, before the loop
/// starts), a sample period the loop's period is no multiple of (at the first step, the tick
/// before it recorded).
#[test]
fn an_fmu_without_this_platforms_binary_or_with_a_wrong_parameter_is_refused_in_one_line() {
    let dir = scratch("fmu-export-faults");
    let fmu = export(&dir, "emps.fmu", &["--rig", "emps"]);
    // The same archive with its binary moved to another platform's folder.
    let other = dir.join("windows-only.fmu");
    {
        let mut zip = zip::ZipArchive::new(std::fs::File::open(&fmu).unwrap()).unwrap();
        let mut out = zip::ZipWriter::new(std::fs::File::create(&other).unwrap());
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).unwrap();
            let name = entry.name().replace(
                "binaries/x86_64-linux/hil_emps.so",
                "binaries/x86_64-windows/hil_emps.dll",
            );
            out.start_file(name, zip::write::SimpleFileOptions::default())
                .unwrap();
            std::io::copy(&mut entry, &mut out).unwrap();
        }
        out.finish().unwrap();
    }
    let up = |name: &str, config: Option<&Path>, fmu: &Path| {
        let out = dir.join(name);
        let loop_name = loop_name(name);
        let mut args = vec!["up", "--ticks", "200", "--loop", &loop_name, "--quiet"];
        let config_arg;
        if let Some(c) = config {
            config_arg = c.to_str().unwrap().to_string();
            args.extend(["--config", &config_arg]);
        } else {
            args.extend(["--plant", "fmu", "--fmu", fmu.to_str().unwrap()]);
        }
        args.extend(["--out", out.to_str().unwrap()]);
        let done = hil(&args);
        assert!(!done.status.success(), "{name}");
        (String::from_utf8_lossy(&done.stderr).into_owned(), out)
    };
    let (err, _) = up("no-binary", None, &other);
    assert!(
        err.contains("FMU `emps`: has no binary for this platform (binaries/x86_64-linux/hil_emps.so): it has binaries for x86_64-windows"),
        "{err}"
    );
    let with_parameters = |name: &str, parameters: &str| {
        let config = dir.join(format!("{name}.toml"));
        std::fs::write(
            &config,
            format!(
                "[plant]\nkind = \"fmu\"\npath = \"{}\"\n[plant.parameters]\n{parameters}\n",
                fmu.display()
            ),
        )
        .unwrap();
        config
    };
    let (err, _) = up(
        "bad-mass",
        Some(&with_parameters("bad-mass", "mass_kg = -1.0")),
        &fmu,
    );
    assert!(
        err.contains("fmi3ExitInitializationMode returned fmi3Error"),
        "{err}"
    );
    assert!(err.contains("mass"), "{err}");
    let (err, out) = up(
        "bad-period",
        Some(&with_parameters("bad-period", "sample_period_s = 0.0015")),
        &fmu,
    );
    assert!(
        err.contains("fmi3DoStep at t = 0 s returned fmi3Error")
            && err.contains("not a whole number of the model's sample period"),
        "{err}"
    );
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the recording is finalised");
    assert_eq!(rec.channel("sensor").unwrap().ticks, [0]);
}
