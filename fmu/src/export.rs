//! A rig's plant as an FMU: the variables it offers, its `modelDescription.xml` (FMI 2.0 or
//! 3.0 co-simulation) and the archive. The FMU's library (`hil-fmu-plant`) is one binary for
//! every rig: the rig travels as data in `resources/rig.toml`, and the library reads back the
//! same [`Variables`] from it, so that the value references of the description and of the
//! library come from one function.
//!
//! What the FMU offers:
//! - outputs: the rig's sensor signals, then its truth signals (what the model knows and a
//!   bench cannot measure);
//! - inputs: the rig's actuator inputs, then its disturbances (the scenario's signals the model
//!   reads, e.g. a load force), each held over a communication step, start 0;
//! - parameters: every number of the rig's configuration, named by its path in the rig's
//!   table (`simulated.mass_kg`, `simulated.effects[0].amplitude_n`), set before
//!   initialisation; the sample period of the discrete-time model (`sample_period_s`) and the
//!   seed of its noise sources (`seed`).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use hil_rig::RigConfig;
use hil_rig::signal::Signal;

use crate::FmiVersion;

/// The file below `resources/` that holds the rig and the instantiation token.
pub const RIG_RESOURCE: &str = "rig.toml";
/// The parameter that holds the discrete-time model's sample period.
pub const SAMPLE_PERIOD: &str = "sample_period_s";
/// The parameter that seeds the model's noise sources.
pub const SEED: &str = "seed";
/// Before the name of a disturbance input that an output has too (the load simulator
/// measures the actuator's motion that pushes it): FMI names each variable once.
pub const SCENARIO_PREFIX: &str = "scenario.";

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{0}")]
    Rig(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
}

/// A number of the rig's configuration, as the FMU offers it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Number {
    /// FMI 2.0 `Real`, FMI 3.0 `Float64`.
    Real(f64),
    /// FMI 2.0 `Integer` (32 bits), FMI 3.0 `Int64`.
    Integer(i64),
}

/// One step of a parameter's path in the rig's table: a key, or an index into an array.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Key {
    Field(String),
    Index(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub name: String,
    /// Where in the rig's table it is; empty for the sample period and the seed.
    pub path: Vec<Key>,
    pub value: Number,
}

/// What the FMU of a rig offers, in value-reference order: outputs, inputs, parameters, the
/// first numbered 1 (FMI 3.0's `time` is 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Variables {
    pub sensor: Vec<Signal>,
    pub truth: Vec<Signal>,
    pub inputs: Vec<Signal>,
    pub disturbances: Vec<Signal>,
    pub parameters: Vec<Parameter>,
}

impl Variables {
    /// The variables of the FMU of `resource`.
    pub fn of(resource: &RigResource) -> Result<Variables, ExportError> {
        let rig = &resource.rig;
        let config = rig_config(rig)?;
        let signals = config.signals();
        let mut parameters = Vec::new();
        numbers(rig, &mut Vec::new(), &mut parameters);
        parameters.push(Parameter {
            name: SAMPLE_PERIOD.into(),
            path: Vec::new(),
            value: Number::Real(resource.period_s),
        });
        parameters.push(Parameter {
            name: SEED.into(),
            path: Vec::new(),
            value: Number::Integer(i64::try_from(resource.seed).unwrap_or(i64::MAX)),
        });
        let measured = |name: &str| {
            signals
                .sensor
                .iter()
                .chain(&signals.truth)
                .any(|s| s.name == name)
        };
        let disturbances = signals
            .disturbances
            .iter()
            .map(|d| Signal {
                name: if measured(d) {
                    format!("{SCENARIO_PREFIX}{d}")
                } else {
                    d.clone()
                },
                unit: hil_rig::signal::unit_of(d).to_string(),
            })
            .collect();
        Ok(Variables {
            sensor: signals.sensor,
            truth: signals.truth,
            inputs: signals.inputs,
            disturbances,
            parameters,
        })
    }

    pub fn outputs(&self) -> usize {
        self.sensor.len() + self.truth.len()
    }

    /// The command inputs and the disturbances.
    pub fn all_inputs(&self) -> usize {
        self.inputs.len() + self.disturbances.len()
    }

    /// The value reference of output `i` (sensor, then truth).
    pub fn output_vr(&self, i: usize) -> u32 {
        1 + i as u32
    }

    pub fn input_vr(&self, i: usize) -> u32 {
        1 + (self.outputs() + i) as u32
    }

    pub fn parameter_vr(&self, i: usize) -> u32 {
        1 + (self.outputs() + self.all_inputs() + i) as u32
    }

    /// What value reference `vr` names.
    pub fn lookup(&self, vr: u32) -> Option<Named> {
        let i = (vr as usize).checked_sub(1)?;
        let (outputs, inputs) = (self.outputs(), self.all_inputs());
        if i < outputs {
            Some(Named::Output(i))
        } else if i < outputs + inputs {
            Some(Named::Input(i - outputs))
        } else if i < outputs + inputs + self.parameters.len() {
            Some(Named::Parameter(i - outputs - inputs))
        } else {
            None
        }
    }
}

/// A variable by its place in [`Variables`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Named {
    Output(usize),
    Input(usize),
    Parameter(usize),
}

/// The rig of `table` (a `[rig]` table with its `kind`), checked.
pub fn rig_config(table: &toml::Table) -> Result<RigConfig, ExportError> {
    let rig: RigConfig = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| ExportError::Rig(format!("[rig]: {}", e.message())))?;
    rig.validate()
        .map_err(|e| ExportError::Rig(format!("[rig]: {e}")))?;
    Ok(rig)
}

/// The rig's table with `parameters`' values written where their paths point.
pub fn with_values(rig: &toml::Table, parameters: &[Parameter]) -> toml::Table {
    let mut table = toml::Value::Table(rig.clone());
    for p in parameters.iter().filter(|p| !p.path.is_empty()) {
        let mut at = &mut table;
        for key in &p.path {
            let next = match (at, key) {
                (toml::Value::Table(t), Key::Field(k)) => t.get_mut(k),
                (toml::Value::Array(a), Key::Index(i)) => a.get_mut(*i),
                _ => None,
            };
            match next {
                Some(next) => at = next,
                // The paths come from this table's own numbers: nothing to write otherwise.
                None => return rig.clone(),
            }
        }
        *at = match p.value {
            Number::Real(v) => toml::Value::Float(v),
            Number::Integer(v) => toml::Value::Integer(v),
        };
    }
    match table {
        toml::Value::Table(t) => t,
        _ => rig.clone(),
    }
}

/// Every number below `value`, depth first in the table's order, named by its path.
fn numbers(table: &toml::Table, path: &mut Vec<Key>, out: &mut Vec<Parameter>) {
    for (key, value) in table {
        path.push(Key::Field(key.clone()));
        number(value, path, out);
        path.pop();
    }
}

fn number(value: &toml::Value, path: &mut Vec<Key>, out: &mut Vec<Parameter>) {
    let mut push = |value: Number, path: &[Key]| {
        out.push(Parameter {
            name: path_name(path),
            path: path.to_vec(),
            value,
        })
    };
    match value {
        toml::Value::Float(v) => push(Number::Real(*v), path),
        toml::Value::Integer(v) => push(Number::Integer(*v), path),
        toml::Value::Table(t) => numbers(t, path, out),
        toml::Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                path.push(Key::Index(i));
                number(item, path, out);
                path.pop();
            }
        }
        // Names, switches and dates are the rig's structure, not numbers to tune.
        toml::Value::String(_) | toml::Value::Boolean(_) | toml::Value::Datetime(_) => {}
    }
}

/// `simulated.effects[0].amplitude_n`.
fn path_name(path: &[Key]) -> String {
    let mut name = String::new();
    for key in path {
        match key {
            Key::Field(k) if name.is_empty() => name.push_str(k),
            Key::Field(k) => {
                name.push('.');
                name.push_str(k);
            }
            Key::Index(i) => {
                let _ = write!(name, "[{i}]");
            }
        }
    }
    name
}

/// What `resources/rig.toml` holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigResource {
    /// FMI 2.0's `guid`, FMI 3.0's `instantiationToken`: the description and the resource
    /// written together.
    pub token: String,
    /// The start of the `seed` parameter.
    pub seed: u64,
    /// The start of the `sample_period_s` parameter.
    pub period_s: f64,
    pub rig: toml::Table,
}

impl RigResource {
    pub fn new(rig: &RigConfig, seed: u64, period_s: f64) -> Result<RigResource, ExportError> {
        let rig = match toml::Value::try_from(rig) {
            Ok(toml::Value::Table(t)) => t,
            Ok(_) => return Err(ExportError::Rig("[rig]: not a table".into())),
            Err(e) => return Err(ExportError::Rig(format!("[rig]: {e}"))),
        };
        let text = toml::to_string(&rig).map_err(|e| ExportError::Rig(e.to_string()))?;
        Ok(RigResource {
            token: token(&format!("{text}\n{seed}\n{period_s:?}")),
            seed,
            period_s,
            rig,
        })
    }

    pub fn read(path: &Path) -> Result<RigResource, ExportError> {
        let file = |message: String| ExportError::File {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file(e.to_string()))?;
        toml::from_str(&text).map_err(|e| file(e.message().to_string()))
    }
}

/// A token in FMI's GUID form from the rig's text: the same rig exports with the same token.
fn token(text: &str) -> String {
    // FNV-1a, 128 bits: stable across builds and platforms, unlike std's hasher.
    let mut hash: u128 = 0x6c62272e07bb014262b821756295c58d;
    for byte in text.bytes() {
        hash ^= u128::from(byte);
        hash = hash.wrapping_mul(0x0000000001000000000000000000013B);
    }
    let h = format!("{hash:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// The FMU's model identifier: its library's file name without `.so`.
pub fn model_identifier(rig: &RigConfig) -> String {
    format!("hil_{}", rig.name().replace(['-', ' '], "_"))
}

/// `modelDescription.xml` of a co-simulation FMU of `rig`.
pub fn model_description(
    rig: &RigConfig,
    resource: &RigResource,
    variables: &Variables,
    version: FmiVersion,
) -> String {
    let mut xml = String::new();
    let name = escape(rig.name());
    let identifier = model_identifier(rig);
    let period = resource.period_s;
    let (version_attr, token_attr) = match version {
        FmiVersion::V2 => ("2.0", "guid"),
        FmiVersion::V3 => ("3.0", "instantiationToken"),
    };
    let _ = writeln!(xml, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        xml,
        r#"<fmiModelDescription fmiVersion="{version_attr}" modelName="{name}" {token_attr}="{}" description="The plant of hil's rig `{name}`: a discrete-time model at its sample period, its inputs held over each step" generationTool="hil {}" variableNamingConvention="flat"{}>"#,
        resource.token,
        env!("CARGO_PKG_VERSION"),
        match version {
            FmiVersion::V2 => r#" numberOfEventIndicators="0""#,
            FmiVersion::V3 => "",
        }
    );
    let _ = writeln!(
        xml,
        r#"  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"{}/>"#,
        match version {
            FmiVersion::V2 => r#" canNotUseMemoryManagementFunctions="true""#.to_string(),
            // A step is a whole number of the sample period (FMI 3.0 says so here).
            FmiVersion::V3 => format!(r#" fixedInternalStepSize="{period:?}""#),
        }
    );
    let mut units: Vec<&str> = variables
        .sensor
        .iter()
        .chain(&variables.truth)
        .chain(&variables.inputs)
        .chain(&variables.disturbances)
        .map(|s| s.unit.as_str())
        .filter(|u| !u.is_empty())
        .collect();
    units.push("s");
    units.sort_unstable();
    units.dedup();
    let _ = writeln!(xml, "  <UnitDefinitions>");
    for unit in &units {
        let _ = writeln!(xml, r#"    <Unit name="{}"/>"#, escape(unit));
    }
    let _ = writeln!(xml, "  </UnitDefinitions>");
    let _ = writeln!(
        xml,
        r#"  <DefaultExperiment startTime="0" stopTime="10" stepSize="{period:?}"/>"#
    );
    let _ = writeln!(xml, "  <ModelVariables>");
    let mut scalars = Scalars {
        xml: &mut xml,
        version,
    };
    if version == FmiVersion::V3 {
        scalars.real(
            "time",
            0,
            "independent",
            "continuous",
            None,
            "s",
            "Simulation time",
        );
    }
    let outputs = variables.sensor.iter().map(|s| (s, "measured"));
    let truth = variables.truth.iter().map(|s| (s, "the model's truth"));
    for (i, (signal, what)) in outputs.chain(truth).enumerate() {
        scalars.real(
            &signal.name,
            variables.output_vr(i),
            "output",
            "continuous",
            None,
            &signal.unit,
            what,
        );
    }
    let inputs = variables.inputs.iter().map(|s| (s, "actuator input"));
    let disturbances = variables.disturbances.iter().map(|s| (s, "disturbance"));
    for (i, (signal, what)) in inputs.chain(disturbances).enumerate() {
        scalars.real(
            &signal.name,
            variables.input_vr(i),
            "input",
            "continuous",
            Some(0.0),
            &signal.unit,
            what,
        );
    }
    for (i, p) in variables.parameters.iter().enumerate() {
        let vr = variables.parameter_vr(i);
        let what = match p.name.as_str() {
            SAMPLE_PERIOD => {
                "the discrete-time model's sample period; a step is a whole number of them"
            }
            SEED => "seed of the model's noise sources",
            _ => "from the rig's configuration",
        };
        match p.value {
            Number::Real(v) => {
                let unit = match p.name.as_str() {
                    SAMPLE_PERIOD => "s",
                    _ => "",
                };
                scalars.real(&p.name, vr, "parameter", "fixed", Some(v), unit, what);
            }
            Number::Integer(v) => scalars.integer(&p.name, vr, v, what),
        }
    }
    let _ = writeln!(xml, "  </ModelVariables>");
    let _ = writeln!(xml, "  <ModelStructure>");
    // No output depends directly on an input: sensor k is the state at t_k, command k acts
    // over the step after it.
    let n = variables.outputs();
    match version {
        FmiVersion::V2 => {
            let _ = writeln!(xml, "    <Outputs>");
            for i in 0..n {
                let _ = writeln!(xml, r#"      <Unknown index="{}" dependencies=""/>"#, i + 1);
            }
            let _ = writeln!(xml, "    </Outputs>");
            let _ = writeln!(xml, "    <InitialUnknowns>");
            for i in 0..n {
                let _ = writeln!(xml, r#"      <Unknown index="{}"/>"#, i + 1);
            }
            let _ = writeln!(xml, "    </InitialUnknowns>");
        }
        FmiVersion::V3 => {
            for i in 0..n {
                let _ = writeln!(
                    xml,
                    r#"    <Output valueReference="{}" dependencies=""/>"#,
                    variables.output_vr(i)
                );
            }
            for i in 0..n {
                let _ = writeln!(
                    xml,
                    r#"    <InitialUnknown valueReference="{}"/>"#,
                    variables.output_vr(i)
                );
            }
        }
    }
    let _ = writeln!(xml, "  </ModelStructure>");
    let _ = writeln!(xml, "</fmiModelDescription>");
    xml
}

/// The variables of a description, as each FMI version writes them.
struct Scalars<'a> {
    xml: &'a mut String,
    version: FmiVersion,
}

impl Scalars<'_> {
    #[allow(clippy::too_many_arguments)]
    fn real(
        &mut self,
        name: &str,
        vr: u32,
        causality: &str,
        variability: &str,
        start: Option<f64>,
        unit: &str,
        description: &str,
    ) {
        let initial = match (causality, start) {
            ("parameter", _) => r#" initial="exact""#,
            ("output", _) => r#" initial="calculated""#,
            _ => "",
        };
        let start = start
            .map(|v| format!(r#" start="{v:?}""#))
            .unwrap_or_default();
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(r#" unit="{}""#, escape(unit))
        };
        let head = format!(
            r#"name="{}" valueReference="{vr}" description="{}" causality="{causality}" variability="{variability}"{initial}"#,
            escape(name),
            escape(description)
        );
        let _ = match self.version {
            FmiVersion::V2 => writeln!(
                self.xml,
                "    <ScalarVariable {head}><Real{start}{unit}/></ScalarVariable>"
            ),
            FmiVersion::V3 => writeln!(self.xml, "    <Float64 {head}{start}{unit}/>"),
        };
    }

    fn integer(&mut self, name: &str, vr: u32, start: i64, description: &str) {
        let head = format!(
            r#"name="{}" valueReference="{vr}" description="{}" causality="parameter" variability="fixed" initial="exact""#,
            escape(name),
            escape(description)
        );
        let _ = match self.version {
            // FMI 2.0's Integer is 32 bits: a wider number is clamped in the description and
            // kept whole in the resource.
            FmiVersion::V2 => writeln!(
                self.xml,
                r#"    <ScalarVariable {head}><Integer start="{}"/></ScalarVariable>"#,
                start.clamp(i64::from(i32::MIN), i64::from(i32::MAX))
            ),
            FmiVersion::V3 => writeln!(self.xml, r#"    <Int64 {head} start="{start}"/>"#),
        };
    }
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Writes the FMU of `rig` to `out`: its description, `library` (the FMU library of this
/// platform, `libhil_fmu_plant.so`) as the binary, and the rig as a resource.
pub fn write_fmu(
    rig: &RigConfig,
    resource: &RigResource,
    version: FmiVersion,
    library: &Path,
    out: &Path,
) -> Result<(), ExportError> {
    let variables = Variables::of(resource)?;
    let description = model_description(rig, resource, &variables, version);
    let binary = std::fs::read(library).map_err(|e| ExportError::File {
        path: library.display().to_string(),
        message: format!("the FMU library: {e}"),
    })?;
    let platform = match version {
        FmiVersion::V2 => "linux64",
        FmiVersion::V3 => "x86_64-linux",
    };
    let resource_text = toml::to_string(resource).map_err(|e| ExportError::Rig(e.to_string()))?;
    let fault = |message: String| ExportError::File {
        path: out.display().to_string(),
        message,
    };
    // Written beside and renamed: a failed export leaves no half an FMU under the name.
    let partial = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&partial).map_err(|e| fault(e.to_string()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let binary_options = options.unix_permissions(0o755);
    let entries: [(String, &[u8], _); 3] = [
        (
            "modelDescription.xml".into(),
            description.as_bytes(),
            options,
        ),
        (
            format!("binaries/{platform}/{}.so", model_identifier(rig)),
            &binary,
            binary_options,
        ),
        (
            format!("resources/{RIG_RESOURCE}"),
            resource_text.as_bytes(),
            options,
        ),
    ];
    for (name, bytes, options) in entries {
        zip.start_file(name, options)
            .and_then(|_| zip.write_all(bytes).map_err(Into::into))
            .map_err(|e| fault(e.to_string()))?;
    }
    zip.finish().map_err(|e| fault(e.to_string()))?;
    std::fs::rename(&partial, out).map_err(|e| fault(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_number_of_the_rig_is_a_parameter_and_writes_back_where_it_came_from() {
        let rig = RigConfig::Emps(Default::default());
        let resource = RigResource::new(&rig, 7, 1e-3).unwrap();
        let variables = Variables::of(&resource).unwrap();
        let names: Vec<&str> = variables
            .parameters
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        assert!(names.contains(&SAMPLE_PERIOD) && names.contains(&SEED));
        assert!(
            names.iter().any(|n| n.ends_with("mass_kg")),
            "the mass is a parameter: {names:?}"
        );
        // Every parameter doubled (or incremented) writes into the table and reads back.
        let changed: Vec<Parameter> = variables
            .parameters
            .iter()
            .map(|p| Parameter {
                value: match p.value {
                    Number::Real(v) => Number::Real(v * 2.0 + 1.0),
                    Number::Integer(v) => Number::Integer(v + 1),
                },
                ..p.clone()
            })
            .collect();
        let again = Variables::of(&RigResource {
            rig: with_values(&resource.rig, &changed),
            ..resource.clone()
        })
        .unwrap();
        for (before, after) in changed.iter().zip(&again.parameters) {
            if before.path.is_empty() {
                continue;
            }
            assert_eq!(before.value, after.value, "{}", before.name);
        }
    }

    #[test]
    fn value_references_are_outputs_then_inputs_then_parameters() {
        let rig = RigConfig::Ells(Default::default());
        let resource = RigResource::new(&rig, 1, 1e-3).unwrap();
        let v = Variables::of(&resource).unwrap();
        assert_eq!(v.lookup(0), None);
        assert_eq!(v.lookup(1), Some(Named::Output(0)));
        assert_eq!(v.lookup(v.input_vr(0)), Some(Named::Input(0)));
        assert_eq!(v.lookup(v.parameter_vr(0)), Some(Named::Parameter(0)));
        let last = v.parameter_vr(v.parameters.len() - 1);
        assert_eq!(v.lookup(last + 1), None);
        // The load simulator measures the motion that pushes it: the input is named apart.
        assert_eq!(v.disturbances[0].name, "scenario.actuator_position_m");
        assert!(v.sensor.iter().any(|s| s.name == "actuator_position_m"));
    }

    #[test]
    fn a_description_written_reads_back_with_its_variables() {
        for version in [FmiVersion::V2, FmiVersion::V3] {
            let rig = RigConfig::Emps(Default::default());
            let resource = RigResource::new(&rig, 1, 1e-3).unwrap();
            let variables = Variables::of(&resource).unwrap();
            let xml = model_description(&rig, &resource, &variables, version);
            let read = crate::ModelDescription::parse(&xml, "exported").unwrap();
            assert_eq!(read.fmi_version, version);
            assert_eq!(read.model_name, "emps");
            let vir = read.variable("vir_v").unwrap();
            assert_eq!(vir.causality, crate::Causality::Input);
            assert_eq!(vir.value_reference, variables.input_vr(0));
            let position = read.variable("position_m").unwrap();
            assert_eq!(position.causality, crate::Causality::Output);
            let period = read.variable(SAMPLE_PERIOD).unwrap();
            assert_eq!(period.start.as_deref(), Some("0.001"));
        }
    }

    #[test]
    fn the_token_is_the_rigs_and_changes_with_it() {
        let emps = RigConfig::Emps(Default::default());
        let a = RigResource::new(&emps, 1, 1e-3).unwrap();
        let b = RigResource::new(&emps, 1, 1e-3).unwrap();
        let c = RigResource::new(&emps, 2, 1e-3).unwrap();
        assert_eq!(a.token, b.token);
        assert_ne!(a.token, c.token);
        assert_eq!(a.token.len(), 38);
    }
}
