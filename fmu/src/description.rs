//! `modelDescription.xml` of an FMU (FMI 2.0 §2.2, FMI 3.0 §2.4): what the model is called,
//! which interfaces it has (co-simulation, model exchange) and the library each is in, its
//! default experiment, and its variables with their value references, causality,
//! variability, type, unit and start value. Read for what a loop needs to bind an FMU to a
//! rig's signals; what it has no use for is left alone.

use roxmltree::{Document, Node};

use crate::FmuError;

/// The FMI version a model description declares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    V2,
    V3,
}

/// One interface of the model (`<CoSimulation>`, `<ModelExchange>`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Interface {
    /// The name of its shared library (without the platform's suffix) and function prefix.
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
    /// FMI 3.0's structural parameters.
    StructuralParameter,
}

impl Causality {
    fn parse(text: &str) -> Option<Causality> {
        Some(match text {
            "parameter" => Causality::Parameter,
            "calculatedParameter" => Causality::CalculatedParameter,
            "input" => Causality::Input,
            "output" => Causality::Output,
            "local" => Causality::Local,
            "independent" => Causality::Independent,
            "structuralParameter" => Causality::StructuralParameter,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculated parameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
            Causality::Independent => "independent",
            Causality::StructuralParameter => "structural parameter",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

impl Variability {
    fn parse(text: &str) -> Option<Variability> {
        Some(match text {
            "constant" => Variability::Constant,
            "fixed" => Variability::Fixed,
            "tunable" => Variability::Tunable,
            "discrete" => Variability::Discrete,
            "continuous" => Variability::Continuous,
            _ => return None,
        })
    }
}

/// A variable's type: FMI 2.0's `<Real>`, FMI 3.0's `<Float64>` … as one name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum VariableType {
    /// A 64-bit float: FMI 2.0 `Real`, FMI 3.0 `Float64`.
    Real,
    Float32,
    Integer,
    Boolean,
    String,
    Enumeration,
    /// Another FMI 3.0 type (`Int8`, `UInt64`, `Binary`, `Clock`, …), by its element name.
    Other(String),
}

impl VariableType {
    pub fn name(&self) -> &str {
        match self {
            VariableType::Real => "Real",
            VariableType::Float32 => "Float32",
            VariableType::Integer => "Integer",
            VariableType::Boolean => "Boolean",
            VariableType::String => "String",
            VariableType::Enumeration => "Enumeration",
            VariableType::Other(name) => name,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub causality: Causality,
    pub variability: Variability,
    pub kind: VariableType,
    pub unit: Option<String>,
    /// The start value as the file writes it.
    pub start: Option<String>,
    pub description: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    /// The file it was read from, for what errors say.
    pub file: String,
    pub fmi_version: FmiVersion,
    pub model_name: String,
    /// FMI 2.0's `guid`, FMI 3.0's `instantiationToken`: given back at instantiation.
    pub token: String,
    pub co_simulation: Option<Interface>,
    pub model_exchange: Option<Interface>,
    /// `<DefaultExperiment stepSize>` [s].
    pub default_step_s: Option<f64>,
    /// `<DefaultExperiment tolerance>`: the relative tolerance the model is meant for.
    pub default_tolerance: Option<f64>,
    pub variables: Vec<Variable>,
    /// Model exchange: how many continuous states and event indicators the model has.
    pub continuous_states: usize,
    pub event_indicators: usize,
}

impl ModelDescription {
    pub fn parse(text: &str, file: &str) -> Result<ModelDescription, FmuError> {
        let bad = |line: u32, message: String| FmuError::Description {
            file: file.to_string(),
            line,
            message,
        };
        let doc = Document::parse(text).map_err(|e| bad(e.pos().row, format!("not XML: {e}")))?;
        let root = doc.root_element();
        let line = |n: Node| doc.text_pos_at(n.range().start).row;
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(bad(
                line(root),
                format!(
                    "the root element is <{}>, not <fmiModelDescription>",
                    root.tag_name().name()
                ),
            ));
        }
        let required = |n: Node, attribute: &str| {
            n.attribute(attribute).map(str::to_string).ok_or_else(|| {
                bad(
                    line(n),
                    format!("<{}> has no {attribute}", n.tag_name().name()),
                )
            })
        };
        let version = required(root, "fmiVersion")?;
        let fmi_version = match version.split('.').next() {
            Some("2") => FmiVersion::V2,
            Some("3") => FmiVersion::V3,
            _ => {
                return Err(bad(
                    line(root),
                    format!("fmiVersion \"{version}\": FMI 2.0 and 3.0 are read"),
                ));
            }
        };
        let token = match fmi_version {
            FmiVersion::V2 => required(root, "guid")?,
            FmiVersion::V3 => required(root, "instantiationToken")?,
        };
        let child = |name: &str| root.children().find(|n| n.has_tag_name(name));
        let interface = |name: &str| -> Result<Option<Interface>, FmuError> {
            let Some(n) = child(name) else {
                return Ok(None);
            };
            Ok(Some(Interface {
                model_identifier: required(n, "modelIdentifier")?,
                can_handle_variable_step: flag(
                    n.attribute("canHandleVariableCommunicationStepSize"),
                ),
            }))
        };
        let experiment = |attribute: &str| {
            child("DefaultExperiment")
                .and_then(|n| n.attribute(attribute))
                .and_then(|s| s.trim().parse().ok())
        };
        let default_step_s = experiment("stepSize");
        let default_tolerance = experiment("tolerance");
        let structure = child("ModelStructure");
        let count = |parent: Option<Node>, name: &str| {
            parent.map_or(0, |p| p.children().filter(|n| n.has_tag_name(name)).count())
        };
        let (continuous_states, event_indicators) = match fmi_version {
            FmiVersion::V2 => (
                count(
                    structure.and_then(|s| s.children().find(|n| n.has_tag_name("Derivatives"))),
                    "Unknown",
                ),
                root.attribute("numberOfEventIndicators")
                    .and_then(|s| s.trim().parse().ok())
                    .unwrap_or(0),
            ),
            FmiVersion::V3 => (
                count(structure, "ContinuousStateDerivative"),
                count(structure, "EventIndicator"),
            ),
        };
        let variables = match child("ModelVariables") {
            Some(list) => list
                .children()
                .filter(Node::is_element)
                .map(|n| variable(n, fmi_version, &bad, line(n)))
                .collect::<Result<Vec<_>, _>>()?,
            None => Vec::new(),
        };
        let description = ModelDescription {
            file: file.to_string(),
            fmi_version,
            model_name: required(root, "modelName")?,
            token,
            co_simulation: interface("CoSimulation")?,
            model_exchange: interface("ModelExchange")?,
            default_step_s,
            default_tolerance,
            variables,
            continuous_states,
            event_indicators,
        };
        if description.co_simulation.is_none() && description.model_exchange.is_none() {
            return Err(bad(
                line(root),
                "neither <CoSimulation> nor <ModelExchange>: the FMU has no interface".into(),
            ));
        }
        Ok(description)
    }

    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The names of the variables of `causality`, for what refusals list.
    pub fn names_of(&self, causality: Causality) -> Vec<&str> {
        self.variables
            .iter()
            .filter(|v| v.causality == causality)
            .map(|v| v.name.as_str())
            .collect()
    }
}

fn flag(value: Option<&str>) -> bool {
    matches!(value.map(str::trim), Some("true" | "1"))
}

/// One variable: FMI 2.0's `<ScalarVariable>` with its type element inside, FMI 3.0's type
/// element itself (`<Float64 name=…>`).
fn variable(
    n: Node,
    version: FmiVersion,
    bad: &impl Fn(u32, String) -> FmuError,
    line: u32,
) -> Result<Variable, FmuError> {
    let name = n
        .attribute("name")
        .ok_or_else(|| bad(line, format!("a <{}> has no name", n.tag_name().name())))?;
    let at = |what: &str| format!("variable `{name}`: {what}");
    let value_reference = n
        .attribute("valueReference")
        .and_then(|v| v.trim().parse::<u32>().ok())
        .ok_or_else(|| bad(line, at("no valueReference that is a whole number")))?;
    let causality = match n.attribute("causality") {
        None => Causality::Local,
        Some(c) => {
            Causality::parse(c).ok_or_else(|| bad(line, at(&format!("causality \"{c}\""))))?
        }
    };
    let default_variability = if matches!(causality, Causality::Parameter) {
        Variability::Fixed
    } else {
        Variability::Continuous
    };
    let variability = match n.attribute("variability") {
        None => default_variability,
        Some(v) => {
            Variability::parse(v).ok_or_else(|| bad(line, at(&format!("variability \"{v}\""))))?
        }
    };
    let typed = match version {
        FmiVersion::V2 => n
            .children()
            .find(Node::is_element)
            .ok_or_else(|| bad(line, at("no type element (<Real>, <Integer>, …)")))?,
        FmiVersion::V3 => n,
    };
    let kind = match typed.tag_name().name() {
        "Real" | "Float64" => VariableType::Real,
        "Float32" => VariableType::Float32,
        "Integer" | "Int32" => VariableType::Integer,
        "Boolean" => VariableType::Boolean,
        "String" => VariableType::String,
        "Enumeration" => VariableType::Enumeration,
        other => VariableType::Other(other.to_string()),
    };
    Ok(Variable {
        name: name.to_string(),
        value_reference,
        causality,
        variability,
        kind,
        unit: typed.attribute("unit").map(str::to_string),
        start: typed.attribute("start").map(str::to_string),
        description: n.attribute("description").unwrap_or_default().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const FMI2: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Axis" guid="{8c4e810f}">
  <CoSimulation modelIdentifier="axis" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="mass_kg" valueReference="0" causality="parameter" variability="fixed">
      <Real start="95.1" unit="kg"/>
    </ScalarVariable>
    <ScalarVariable name="vir_v" valueReference="1" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="position_m" valueReference="2" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="enabled" valueReference="0" causality="input"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="7"><Real/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn an_fmi2_description_reads_as_it_is_written() {
        let d = ModelDescription::parse(FMI2, "axis.fmu").unwrap();
        assert_eq!(d.fmi_version, FmiVersion::V2);
        assert_eq!(d.token, "{8c4e810f}");
        let cs = d.co_simulation.as_ref().unwrap();
        assert_eq!(cs.model_identifier, "axis");
        assert!(cs.can_handle_variable_step);
        assert!(d.model_exchange.is_none());
        assert_eq!(d.default_step_s, Some(0.001));
        let mass = d.variable("mass_kg").unwrap();
        assert_eq!(mass.causality, Causality::Parameter);
        assert_eq!(mass.variability, Variability::Fixed);
        assert_eq!(mass.unit.as_deref(), Some("kg"));
        assert_eq!(mass.start.as_deref(), Some("95.1"));
        assert_eq!(d.variable("enabled").unwrap().kind, VariableType::Boolean);
        // Defaults: a variable without causality is local and continuous.
        let x = d.variable("x").unwrap();
        assert_eq!(
            (x.causality, x.variability),
            (Causality::Local, Variability::Continuous)
        );
        assert_eq!(d.names_of(Causality::Input), ["vir_v", "enabled"]);
    }

    #[test]
    fn an_fmi3_description_has_its_types_as_elements() {
        let text = r#"<fmiModelDescription fmiVersion="3.0" modelName="Axis" instantiationToken="t1">
  <ModelExchange modelIdentifier="axis_me"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent"/>
    <Float64 name="force_n" valueReference="1" causality="input" start="0" unit="N"/>
    <Int8 name="mode" valueReference="2" causality="parameter" variability="fixed" start="1"/>
  </ModelVariables>
</fmiModelDescription>"#;
        let d = ModelDescription::parse(text, "axis.fmu").unwrap();
        assert_eq!(d.fmi_version, FmiVersion::V3);
        assert_eq!(d.token, "t1");
        assert_eq!(d.model_exchange.unwrap().model_identifier, "axis_me");
        let force = d.variables.iter().find(|v| v.name == "force_n").unwrap();
        assert_eq!(
            (force.kind.clone(), force.unit.as_deref()),
            (VariableType::Real, Some("N"))
        );
        assert_eq!(d.variables[2].kind, VariableType::Other("Int8".into()));
    }

    #[test]
    fn a_broken_description_is_refused_with_file_line_and_what() {
        for (text, says) in [
            ("not xml", "axis.fmu:1: not XML"),
            (
                "<fmiModelDescription fmiVersion=\"1.0\" modelName=\"A\" guid=\"g\"/>",
                "FMI 2.0 and 3.0",
            ),
            (
                "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"A\"/>",
                "has no guid",
            ),
            (
                "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"A\" guid=\"g\"/>",
                "neither <CoSimulation> nor <ModelExchange>",
            ),
            (
                "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"A\" guid=\"g\"><CoSimulation modelIdentifier=\"a\"/>\n<ModelVariables><ScalarVariable name=\"u\" valueReference=\"x\"><Real/></ScalarVariable></ModelVariables></fmiModelDescription>",
                "axis.fmu:2: variable `u`: no valueReference",
            ),
            ("<model/>", "not <fmiModelDescription>"),
        ] {
            let e = ModelDescription::parse(text, "axis.fmu")
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{e}");
        }
    }

    proptest::proptest! {
        #[test]
        fn no_text_makes_the_reader_panic(text in ".{0,300}") {
            let _ = ModelDescription::parse(&text, "fuzz.fmu");
        }

        #[test]
        fn no_mangling_of_a_real_description_makes_the_reader_panic(
            cut in 0usize..1200,
            byte in 0u8..128,
        ) {
            let mut bytes = FMI2.as_bytes().to_vec();
            let at = cut % bytes.len();
            bytes[at] = byte;
            let text = String::from_utf8_lossy(&bytes);
            let _ = ModelDescription::parse(&text, "fuzz.fmu");
        }
    }
}
