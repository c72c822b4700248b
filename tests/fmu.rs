//! FMUs of others: an FMU that PythonFMU builds from a Python class (an exporter this project
//! did not write) is unpacked and its model description read as FMPy, the reference FMU
//! simulator, reads it; its variables bind to a rig's signals, a missing one refused by name.

use std::process::Command;

use hil_fmu::{Binding, Causality, CoSimulation, FmiVersion, Fmu, Variability, VariableType};
use hil_tests::*;

/// `pythonfmu build` of `tests/python/MassSpring.py` into `dir`: the FMU's path.
fn mass_spring_fmu(dir: &std::path::Path) -> std::path::PathBuf {
    let out = Command::new("pythonfmu")
        .args(["build", "-f"])
        .arg(repo_file("tests/python/MassSpring.py"))
        .arg("-d")
        .arg(dir)
        .output()
        .expect("pythonfmu (tests/requirements.txt) builds the test's FMU");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("MassSpring.fmu")
}

/// What a script of `tests/python/` that runs FMPy on the FMU at `path` printed, as JSON.
fn fmpy(script: &str, path: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg(repo_file(&format!("tests/python/{script}")))
        .arg(path)
        .args(args)
        .output()
        .expect("python3 with fmpy (tests/requirements.txt)");
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from FMPy")
}

#[test]
fn an_fmu_built_by_pythonfmu_reads_as_fmpy_reads_it() {
    let dir = scratch("fmu-description");
    let path = mass_spring_fmu(&dir);
    let fmu = Fmu::open(&path).unwrap_or_else(|e| panic!("{e}"));
    let d = &fmu.description;
    let fmpy = fmpy("fmu_description.py", &path, &[]);
    println!("FMPy: {fmpy}");
    assert_eq!(d.fmi_version, FmiVersion::V2);
    assert_eq!(fmpy["fmi_version"], "2.0");
    assert_eq!(fmpy["model_name"], d.model_name.as_str());
    assert_eq!(fmpy["guid"], d.token.as_str());
    let cs = d.co_simulation.as_ref().expect("a co-simulation FMU");
    assert_eq!(fmpy["co_simulation"], cs.model_identifier.as_str());
    let theirs = fmpy["variables"].as_array().unwrap();
    assert_eq!(theirs.len(), d.variables.len());
    for (v, f) in d.variables.iter().zip(theirs) {
        assert_eq!(f["name"], v.name.as_str());
        assert_eq!(f["value_reference"], v.value_reference);
        assert_eq!(f["causality"], camel(v.causality.name()), "{}", v.name);
        assert_eq!(
            f["type"],
            if v.kind == VariableType::Real {
                "Real"
            } else {
                "?"
            }
        );
        let variability = match v.variability {
            Variability::Constant => "constant",
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        };
        assert_eq!(f["variability"], variability, "{}", v.name);
        match (&v.start, f["start"].as_str()) {
            (Some(ours), Some(theirs)) => {
                assert_eq!(
                    ours.parse::<f64>().ok(),
                    theirs.parse::<f64>().ok(),
                    "{}",
                    v.name
                )
            }
            (None, None) => {}
            (ours, theirs) => panic!("{}: start {ours:?} against FMPy's {theirs:?}", v.name),
        }
    }
    // The library FMPy would load is where hil looks for it.
    assert!(fmu.library(cs).is_file(), "{}", fmu.library(cs).display());
    assert_eq!(d.names_of(Causality::Input), ["force_n"]);
    assert_eq!(
        d.names_of(Causality::Output),
        ["position_m", "velocity_m_s"]
    );

    // A rig's signals bound to it, and a variable it does not have, by name.
    let b = Binding::new(
        d,
        &[("vir_v", "force_n")],
        &[("position_m", "position_m")],
        &[("mass_kg", 3.0)],
    )
    .unwrap();
    assert_eq!(
        b.inputs[0].value_reference,
        d.variable("force_n").unwrap().value_reference
    );
    let e = Binding::by_name(d, &["vir_v"], &["position_m"])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "FMU `MassSpring`: no variable `vir_v` for input `vir_v` (its inputs: force_n)"
    );
    // Unpacked below the temporary directory, and gone with the FMU.
    let unpacked = fmu.dir().to_path_buf();
    assert!(unpacked.join("modelDescription.xml").is_file());
    drop(fmu);
    assert!(!unpacked.exists());
}

/// One embedded Python interpreter serves every PythonFMU instance of this process: the
/// tests that step one here take turns.
static ONE_INTERPRETER: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_INTERPRETER.lock().unwrap_or_else(|e| e.into_inner())
}

/// The FMU's library is PythonFMU's: it embeds the Python interpreter, whose library a host
/// that is no Python process loads first, its symbols global (FMPy, being Python, has it).
fn load_libpython() -> libloading::os::unix::Library {
    let path = libpython_path();
    // SAFETY: the interpreter's own library, loaded once for the test process.
    unsafe {
        libloading::os::unix::Library::open(
            Some(&path),
            libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
        )
    }
    .unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Stepped by hil at 1 ms with a constant force and a parameter set at start, the FMU's
/// outputs equal FMPy's simulation of it, step for step.
#[test]
fn an_fmu_built_by_pythonfmu_steps_as_fmpy_simulates_it() {
    let _serial = one_at_a_time();
    let _python = load_libpython();
    let dir = scratch("fmu-step");
    let path = mass_spring_fmu(&dir);
    let fmu = Fmu::open(&path).unwrap_or_else(|e| panic!("{e}"));
    let b = Binding::new(
        &fmu.description,
        &[("force_n", "force_n")],
        &[
            ("position_m", "position_m"),
            ("velocity_m_s", "velocity_m_s"),
        ],
        &[("mass_kg", 3.0)],
    )
    .unwrap();
    let mut instance =
        hil_fmu::fmi2::Instance::new(&fmu, "plant").unwrap_or_else(|e| panic!("{e}"));
    let (p, v) = &b.parameters[0];
    instance.set_real(&[p.value_reference], &[*v]).unwrap();
    instance.initialize().unwrap();
    let refs: Vec<u32> = b.outputs.iter().map(|o| o.value_reference).collect();
    let (h, steps) = (1e-3, 1000);
    let mut ours = Vec::new();
    let mut y = [0.0; 2];
    for k in 0..steps {
        instance
            .set_real(&[b.inputs[0].value_reference], &[1.0])
            .unwrap();
        instance
            .do_step(k as f64 * h, h)
            .unwrap_or_else(|e| panic!("{e}"));
        instance.get_real(&refs, &mut y).unwrap();
        ours.push(y);
    }
    drop(instance);
    let fmpy = fmpy(
        "fmu_simulate.py",
        &path,
        &[
            "force_n",
            "1.0",
            "0.001",
            "1.0",
            "position_m,velocity_m_s",
            "mass_kg=3.0",
        ],
    );
    let column = |name: &str| -> Vec<f64> {
        fmpy[name]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (position, velocity) = (column("position_m"), column("velocity_m_s"));
    // FMPy records the outputs at t = 0 and after every step.
    assert_eq!(position.len(), steps + 1);
    let mut worst = 0.0f64;
    for (k, y) in ours.iter().enumerate() {
        for (ours, theirs) in [(y[0], position[k + 1]), (y[1], velocity[k + 1])] {
            let scale = theirs.abs().max(1e-12);
            worst = worst.max((ours - theirs).abs() / scale);
        }
    }
    println!(
        "largest relative difference to FMPy over {steps} steps: {worst:e}; position at 1 s {:.6} m",
        ours[steps - 1][0]
    );
    assert!(worst <= 1e-12, "{worst}");
    // The force moved the mass: 1 N on 50 N/m settles towards 2 cm.
    assert!(ours[steps - 1][0] > 0.01, "{:?}", ours[steps - 1]);
}

/// The Python interpreter's library, which PythonFMU's binaries expect their host to have.
fn libpython_path() -> String {
    let out = Command::new("python3")
        .args([
            "-c",
            "import os, sysconfig; print(os.path.join(sysconfig.get_config_var('LIBDIR'), sysconfig.get_config_var('LDLIBRARY')))",
        ])
        .output()
        .expect("python3");
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A loop file whose plant is the FMU at `path`: the rig's `vir_v` drives its force, its
/// `parameters` (TOML lines) set at start, the interpreter's library loaded for it.
fn fmu_loop_file(
    dir: &std::path::Path,
    path: &std::path::Path,
    parameters: &str,
) -> std::path::PathBuf {
    let config = dir.join("fmu.toml");
    std::fs::write(
        &config,
        format!(
            "[plant]\nkind = \"fmu\"\npath = \"{}\"\nhost_libraries = [\"{}\"]\n\
             [plant.inputs]\nvir_v = \"force_n\"\n[plant.parameters]\n{parameters}\n",
            path.display(),
            libpython_path()
        ),
    )
    .unwrap();
    config
}

/// The FMU as the plant of a loop (`[plant] kind = "fmu"`): the rig's input `vir_v` drives its
/// force, its position is the rig's sensor; the plant process loads it and steps it once a
/// tick. The recording is what the FMU gives for the recorded commands, stepped in this
/// process, sample for sample; an FMU whose variables do not match the rig's is refused by
/// name before anything starts.
#[test]
fn an_fmu_built_by_pythonfmu_is_the_plant_of_a_loop() {
    let dir = scratch("fmu-loop");
    let path = mass_spring_fmu(&dir);
    let config = fmu_loop_file(&dir, &path, "mass_kg = 20.0");
    let out = dir.join("run");
    let name = loop_name("fmu-loop");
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
    let command = rec
        .channel("command")
        .unwrap()
        .column("vir_v")
        .unwrap()
        .to_vec();
    let sensor = rec
        .channel("sensor")
        .unwrap()
        .column("position_m")
        .unwrap()
        .to_vec();
    assert_eq!(command.len(), 2000);
    // The same FMU stepped here with the commands the loop recorded.
    let _serial = one_at_a_time();
    let _python = load_libpython();
    let fmu = Fmu::open(&path).unwrap();
    let b = Binding::new(
        &fmu.description,
        &[("vir_v", "force_n")],
        &[("position_m", "position_m")],
        &[("mass_kg", 20.0)],
    )
    .unwrap();
    let mut instance = hil_fmu::fmi2::Instance::new(&fmu, "replay").unwrap();
    instance
        .set_real(&[b.parameters[0].0.value_reference], &[20.0])
        .unwrap();
    instance.initialize().unwrap();
    let (input, output) = (b.inputs[0].value_reference, b.outputs[0].value_reference);
    let mut y = [0.0];
    for (k, u) in command.iter().enumerate() {
        instance.get_real(&[output], &mut y).unwrap();
        assert_eq!(y[0].to_bits(), sensor[k].to_bits(), "sensor {k}");
        instance.set_real(&[input], &[*u]).unwrap();
        instance.do_step(k as f64 * 1e-3, 1e-3).unwrap();
    }
    let moved = sensor.iter().cloned().fold(f64::MIN, f64::max);
    println!("the FMU's mass moved to {moved:.4} m under the cascade");
    assert!(moved > 1e-3, "{moved}");

    // By name alone (`hil up --plant fmu --fmu FILE`): the rig's `vir_v` is no variable of it.
    let refused = hil(&[
        "up",
        "--plant",
        "fmu",
        "--fmu",
        path.to_str().unwrap(),
        "--ticks",
        "10",
        "--loop",
        &loop_name("fmu-names"),
        "--quiet",
        "--out",
        dir.join("names").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        err.contains(
            "FMU `MassSpring`: no variable `vir_v` for input `vir_v` (its inputs: force_n)"
        ),
        "{err}"
    );
}

/// A model that fails a step (its `fmi2DoStep` answers `fmi2Discard`) ends the loop with one
/// line naming the FMU, the call and the time, and the ticks before it are recorded.
#[test]
fn an_fmu_step_that_fails_ends_the_loop_with_one_line_and_a_complete_recording() {
    let dir = scratch("fmu-fails");
    let path = mass_spring_fmu(&dir);
    let config = fmu_loop_file(&dir, &path, "fail_after_s = 0.5");
    let out = dir.join("run");
    let failed = hil(&[
        "up",
        "--config",
        config.to_str().unwrap(),
        "--scenario",
        "p2p",
        "--ticks",
        "2000",
        "--loop",
        &loop_name("fmu-fails"),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&failed.stderr);
    assert_eq!(failed.status.code(), Some(1), "{err}");
    assert!(
        err.contains("FMU `MassSpring`: fmi2DoStep at t = 0.5 s returned fmi2Discard"),
        "{err}"
    );
    let rec = recording(&out.join("run.mcap"));
    assert!(rec.has_summary, "the recording is finalised");
    let ticks = rec.channel("sensor").unwrap().ticks.len();
    assert_eq!(
        ticks, 501,
        "ticks 0 to 500: the one whose step failed is recorded too"
    );
}

#[test]
fn a_file_that_is_no_fmu_is_refused_with_one_line_naming_it() {
    let dir = scratch("fmu-bad");
    let not_zip = dir.join("axis.fmu");
    std::fs::write(&not_zip, "not a zip").unwrap();
    let e = Fmu::open(&not_zip).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("{}: not an FMU archive", not_zip.display())),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1);
    let missing = dir.join("none.fmu");
    let e = Fmu::open(&missing).unwrap_err().to_string();
    assert!(e.contains("none.fmu"), "{e}");
}

/// FMI's spelling of a causality ("calculated parameter" → "calculatedParameter").
fn camel(words: &str) -> String {
    let mut out = String::new();
    for (i, w) in words.split(' ').enumerate() {
        if i == 0 {
            out.push_str(w);
        } else {
            let mut c = w.chars();
            if let Some(first) = c.next() {
                out.extend(first.to_uppercase());
                out.push_str(c.as_str());
            }
        }
    }
    out
}
