//! A plant model of the user's as an FMU (Functional Mock-up Interface 2.0 and 3.0, the
//! Modelica Association's standard that Modelica tools, Simulink, Amesim, 20-sim and Python's
//! PythonFMU export): the archive unpacked, its model description read
//! ([`description`]), and its variables bound to a rig's signals ([`binding`]), each mismatch
//! refused with the variable's name before anything runs.

pub mod binding;
pub mod description;
pub mod export;
pub mod fmi2;
pub mod fmi3;
mod log;
pub mod model_exchange;
pub mod ode;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub use binding::{Binding, Bound};
pub use description::{
    Causality, FmiVersion, ModelDescription, Variability, Variable, VariableType,
};

#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    #[error("{file}: {message}")]
    Archive { file: String, message: String },
    #[error("{file}:{line}: {message}")]
    Description {
        file: String,
        line: u32,
        message: String,
    },
    #[error("FMU `{model}`: {message}")]
    Binding { model: String, message: String },
}

/// A co-simulation instance of either FMI version, as a fixed-step loop drives it: parameters
/// set, then initialised, then per step inputs set, one step, outputs read.
pub trait CoSimulation {
    /// Sets 64-bit floats (parameters before initialisation, inputs before each step).
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError>;
    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError>;
    /// Enters and exits initialisation mode, the experiment starting at t = 0.
    fn initialize(&mut self) -> Result<(), FmuError>;
    /// One communication step `[t, t + h)`.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError>;
}

/// An instance of `fmu` named `name` that a loop steps: its co-simulation interface (of the
/// FMI version its description gives), or its model-exchange interface integrated by
/// `integrator` — where one is asked for, or where the FMU has no co-simulation interface (then
/// adaptively, at the FMU's own tolerance or 1e-6).
pub fn instantiate(
    fmu: &Fmu,
    name: &str,
    integrator: Option<ode::Method>,
) -> Result<Box<dyn CoSimulation>, FmuError> {
    let d = &fmu.description;
    let integrator = match (integrator, &d.co_simulation) {
        (Some(method), _) => Some(method),
        (None, Some(_)) => None,
        (None, None) => Some(ode::Method::Adaptive {
            tolerance: d.default_tolerance.unwrap_or(1e-6),
        }),
    };
    Ok(match (integrator, d.fmi_version) {
        (None, FmiVersion::V2) => Box::new(fmi2::Instance::new(fmu, name)?),
        (None, FmiVersion::V3) => Box::new(fmi3::Instance::new(fmu, name)?),
        (Some(method), FmiVersion::V2) => Box::new(model_exchange::ModelExchange::new(
            fmu,
            fmi2::Instance::model_exchange(fmu, name)?,
            method,
        )),
        (Some(method), FmiVersion::V3) => Box::new(model_exchange::ModelExchange::new(
            fmu,
            fmi3::Instance::model_exchange(fmu, name)?,
            method,
        )),
    })
}

/// An FMU unpacked into a directory of its own, which goes with it.
#[derive(Debug)]
pub struct Fmu {
    dir: Unpacked,
    pub description: ModelDescription,
}

/// A directory below this machine's temporary directory, removed when dropped (also when the
/// archive turns out not to be an FMU).
#[derive(Debug)]
struct Unpacked(PathBuf);

impl Drop for Unpacked {
    fn drop(&mut self) {
        // Best effort: a directory left behind in the temporary directory harms nothing.
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

static UNPACKED: AtomicU64 = AtomicU64::new(0);

impl Fmu {
    /// Unpacks the archive at `path` (a zip file, FMI §2.3/§2.5) below this machine's
    /// temporary directory and reads its `modelDescription.xml`.
    pub fn open(path: &Path) -> Result<Fmu, FmuError> {
        let file = path.display().to_string();
        let archive = |message: String| FmuError::Archive {
            file: file.clone(),
            message,
        };
        let reader = std::fs::File::open(path).map_err(|e| archive(e.to_string()))?;
        let mut zip = zip::ZipArchive::new(reader)
            .map_err(|e| archive(format!("not an FMU archive: {e}")))?;
        let n = UNPACKED.fetch_add(1, Ordering::Relaxed);
        let dir =
            Unpacked(std::env::temp_dir().join(format!("hil-fmu-{}-{n}", std::process::id())));
        unpack(&dir.0, &mut zip, &archive)?;
        let xml = dir.0.join("modelDescription.xml");
        let text = std::fs::read_to_string(&xml)
            .map_err(|e| archive(format!("no modelDescription.xml in the archive ({e})")))?;
        let description = ModelDescription::parse(&text, &format!("{file}:modelDescription.xml"))?;
        Ok(Fmu { dir, description })
    }

    /// Where the archive was unpacked (its `resources/` folder is given to the model).
    pub fn dir(&self) -> &Path {
        &self.dir.0
    }

    /// The folder below `binaries/` of this platform (64-bit Linux): FMI 2.0's `linux64`,
    /// FMI 3.0's `x86_64-linux`.
    pub fn platform(&self) -> &'static str {
        match self.description.fmi_version {
            FmiVersion::V2 => "linux64",
            FmiVersion::V3 => "x86_64-linux",
        }
    }

    /// The shared library of `interface` for this platform.
    pub fn library(&self, interface: &description::Interface) -> PathBuf {
        self.dir()
            .join("binaries")
            .join(self.platform())
            .join(format!("{}.so", interface.model_identifier))
    }

    /// The co-simulation library for this platform, refused in one line when the FMU has no
    /// co-simulation interface or no binary for this platform (naming the ones it has).
    pub fn co_simulation_library(&self) -> Result<PathBuf, FmuError> {
        let Some(cs) = &self.description.co_simulation else {
            return Err(self.refuse("has no co-simulation interface".into()));
        };
        self.binary(cs)
    }

    /// The model-exchange library for this platform, refused as the co-simulation one is.
    pub fn model_exchange_library(&self) -> Result<PathBuf, FmuError> {
        let Some(me) = &self.description.model_exchange else {
            return Err(self.refuse("has no model-exchange interface".into()));
        };
        self.binary(me)
    }

    fn refuse(&self, message: String) -> FmuError {
        FmuError::Binding {
            model: self.description.model_name.clone(),
            message,
        }
    }

    fn binary(&self, cs: &description::Interface) -> Result<PathBuf, FmuError> {
        let refuse = |message: String| self.refuse(message);
        let path = self.library(cs);
        if path.is_file() {
            return Ok(path);
        }
        let mut platforms: Vec<String> = std::fs::read_dir(self.dir().join("binaries"))
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        platforms.sort();
        let has = if platforms.is_empty() {
            "it has no binaries at all (a source-only FMU is not compiled here)".to_string()
        } else {
            format!("it has binaries for {}", platforms.join(", "))
        };
        Err(refuse(format!(
            "has no binary for this platform (binaries/{}/{}.so): {has}",
            self.platform(),
            cs.model_identifier
        )))
    }
}

/// Every file of the archive below `dir`; a name that would leave it (`../`, an absolute
/// path) is refused rather than written.
fn unpack(
    dir: &Path,
    zip: &mut zip::ZipArchive<std::fs::File>,
    archive: &impl Fn(String) -> FmuError,
) -> Result<(), FmuError> {
    std::fs::create_dir_all(dir).map_err(|e| archive(e.to_string()))?;
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| archive(e.to_string()))?;
        let Some(name) = entry.enclosed_name() else {
            return Err(archive(format!(
                "entry `{}` would be unpacked outside the FMU's directory",
                entry.name()
            )));
        };
        let to = dir.join(name);
        if entry.is_dir() {
            std::fs::create_dir_all(&to).map_err(|e| archive(e.to_string()))?;
            continue;
        }
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| archive(e.to_string()))?;
        }
        let mut out = std::fs::File::create(&to).map_err(|e| archive(e.to_string()))?;
        std::io::copy(&mut entry, &mut out)
            .map_err(|e| archive(format!("unpacking `{}`: {e}", entry.name())))?;
    }
    Ok(())
}
