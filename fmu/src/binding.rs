//! Which of an FMU's variables a loop sets and reads: each of the rig's inputs is an FMU input,
//! each sensor signal an FMU output, each parameter set at start an FMU parameter — all
//! 64-bit floats — checked against the model description, a variable that is missing, of
//! another causality or of another type refused with its name and what the FMU has instead.
//! Without a table, the rig's signals bind to the FMU's variables of the same names.

use crate::FmuError;
use crate::description::{Causality, ModelDescription, Variability, VariableType};

/// One bound variable: the loop's signal (or parameter) and the FMU's value reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Bound {
    pub signal: String,
    pub variable: String,
    pub value_reference: u32,
}

/// What the loop sets and reads, in the rig's orders.
#[derive(Debug, Clone, PartialEq)]
pub struct Binding {
    pub inputs: Vec<Bound>,
    pub outputs: Vec<Bound>,
    /// Parameters set before initialisation, with their values.
    pub parameters: Vec<(Bound, f64)>,
}

impl Binding {
    /// Binds `inputs` and `outputs` (rig signal → FMU variable) and `parameters` (FMU
    /// variable, value).
    pub fn new(
        description: &ModelDescription,
        inputs: &[(&str, &str)],
        outputs: &[(&str, &str)],
        parameters: &[(&str, f64)],
    ) -> Result<Binding, FmuError> {
        let bind = |pairs: &[(&str, &str)], wanted: &[Causality], what: &str| {
            pairs
                .iter()
                .map(|(signal, variable)| bind_one(description, signal, variable, wanted, what))
                .collect::<Result<Vec<_>, _>>()
        };
        let inputs = bind(inputs, &[Causality::Input], "input")?;
        let outputs = bind(outputs, &[Causality::Output], "output")?;
        let parameters = parameters
            .iter()
            .map(|(name, value)| {
                let bound = bind_one(
                    description,
                    name,
                    name,
                    &[Causality::Parameter],
                    "parameter",
                )?;
                let v = description.variable(name).map(|v| v.variability);
                if !matches!(v, Some(Variability::Fixed | Variability::Tunable)) {
                    return Err(refuse(
                        description,
                        format!("parameter `{name}` is not fixed or tunable: it cannot be set"),
                    ));
                }
                if !value.is_finite() {
                    return Err(refuse(description, format!("parameter `{name}` = {value}")));
                }
                Ok((bound, *value))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Binding {
            inputs,
            outputs,
            parameters,
        })
    }

    /// The rig's signals bound to the FMU's variables of the same names.
    pub fn by_name(
        description: &ModelDescription,
        inputs: &[&str],
        outputs: &[&str],
    ) -> Result<Binding, FmuError> {
        let inputs: Vec<(&str, &str)> = inputs.iter().map(|n| (*n, *n)).collect();
        let outputs: Vec<(&str, &str)> = outputs.iter().map(|n| (*n, *n)).collect();
        Binding::new(description, &inputs, &outputs, &[])
    }
}

/// Checks that each bound variable with a unit has its signal's unit (`units`, in the order of
/// `bound`): a position in mm bound to the rig's `position_m` would be a loop off by a factor
/// of a thousand. Units are compared as FMI and the rig spell them alike (`m/s²` and `m/s2`,
/// `N·m` and `N.m`, `°` and `deg`); a variable or a signal without a unit is not checked.
pub fn units_agree(
    description: &ModelDescription,
    bound: &[Bound],
    units: &[&str],
) -> Result<(), FmuError> {
    for (b, unit) in bound.iter().zip(units) {
        let Some(theirs) = description
            .variable(&b.variable)
            .and_then(|v| v.unit.as_deref())
        else {
            continue;
        };
        if unit.is_empty() || theirs.is_empty() || spelled(theirs) == spelled(unit) {
            continue;
        }
        return Err(refuse(
            description,
            format!(
                "variable `{}` is in {theirs}, the rig's `{}` in {unit}: convert in the model, or bind another variable",
                b.variable, b.signal
            ),
        ));
    }
    Ok(())
}

/// A unit as both spellings agree on.
fn spelled(unit: &str) -> String {
    unit.chars()
        .filter(|c| !c.is_whitespace())
        .map(|c| match c {
            '²' => "2".to_string(),
            '³' => "3".to_string(),
            '·' | '*' => ".".to_string(),
            'µ' | 'μ' => "u".to_string(),
            '°' => "deg".to_string(),
            c => c.to_string(),
        })
        .collect()
}

/// Of `names`, those for which the FMU has a 64-bit float variable of `causality` with the
/// same name, with their places in `names`: what a loop gives or takes when the FMU has it
/// (the truth of an exported rig, the disturbances it reads).
pub fn present(
    description: &ModelDescription,
    names: &[String],
    causality: Causality,
) -> Vec<(usize, Bound)> {
    names
        .iter()
        .enumerate()
        .filter_map(|(i, name)| {
            let v = description.variable(name)?;
            (v.causality == causality && v.kind == VariableType::Real).then(|| {
                (
                    i,
                    Bound {
                        signal: name.clone(),
                        variable: name.clone(),
                        value_reference: v.value_reference,
                    },
                )
            })
        })
        .collect()
}

/// "an input", "a parameter".
fn with_article(word: &str) -> String {
    let vowel = word
        .chars()
        .next()
        .is_some_and(|c| "aeiouAEIOU".contains(c));
    format!("{} {word}", if vowel { "an" } else { "a" })
}

fn refuse(description: &ModelDescription, message: String) -> FmuError {
    FmuError::Binding {
        model: description.model_name.clone(),
        message,
    }
}

fn bind_one(
    description: &ModelDescription,
    signal: &str,
    variable: &str,
    wanted: &[Causality],
    what: &str,
) -> Result<Bound, FmuError> {
    let listed = |c: Causality| {
        let names = description.names_of(c);
        if names.is_empty() {
            "none".to_string()
        } else {
            names.join(", ")
        }
    };
    let Some(v) = description.variable(variable) else {
        return Err(refuse(
            description,
            format!(
                "no variable `{variable}` for {what} `{signal}` (its {what}s: {})",
                listed(wanted[0])
            ),
        ));
    };
    if !wanted.contains(&v.causality) {
        return Err(refuse(
            description,
            format!(
                "variable `{variable}` for {what} `{signal}` is {}, not {} (its {what}s: {})",
                with_article(v.causality.name()),
                with_article(what),
                listed(wanted[0])
            ),
        ));
    }
    if v.kind != VariableType::Real {
        return Err(refuse(
            description,
            format!(
                "variable `{variable}` for {what} `{signal}` is {}; the loop's signals are 64-bit floats (Real, Float64)",
                with_article(v.kind.name())
            ),
        ));
    }
    Ok(Bound {
        signal: signal.to_string(),
        variable: variable.to_string(),
        value_reference: v.value_reference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn description() -> ModelDescription {
        let text = r#"<fmiModelDescription fmiVersion="2.0" modelName="MassSpring" guid="g">
  <CoSimulation modelIdentifier="MassSpring"/>
  <ModelVariables>
    <ScalarVariable name="mass_kg" valueReference="0" causality="parameter" variability="tunable"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="force_n" valueReference="3" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="position_m" valueReference="4" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="count" valueReference="9" causality="output"><Integer/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;
        ModelDescription::parse(text, "m.fmu").unwrap()
    }

    #[test]
    fn signals_bind_to_variables_by_table_or_by_name() {
        let d = description();
        let b = Binding::new(
            &d,
            &[("vir_v", "force_n")],
            &[("position_m", "position_m")],
            &[("mass_kg", 3.0)],
        )
        .unwrap();
        assert_eq!(b.inputs[0].value_reference, 3);
        assert_eq!(b.inputs[0].signal, "vir_v");
        assert_eq!(b.outputs[0].value_reference, 4);
        assert_eq!(b.parameters[0].1, 3.0);
        let by_name = Binding::by_name(&d, &["force_n"], &["position_m"]).unwrap();
        assert_eq!(by_name.inputs[0].variable, "force_n");
    }

    #[test]
    fn a_missing_or_mistyped_variable_is_refused_by_name() {
        let d = description();
        for (inputs, outputs, says) in [
            (
                vec![("vir_v", "voltage")],
                vec![],
                "FMU `MassSpring`: no variable `voltage` for input `vir_v` (its inputs: force_n)",
            ),
            (
                vec![("vir_v", "position_m")],
                vec![],
                "variable `position_m` for input `vir_v` is an output, not an input",
            ),
            (
                vec![],
                vec![("count_n", "count")],
                "variable `count` for output `count_n` is an Integer",
            ),
        ] {
            let e = Binding::new(&d, &inputs, &outputs, &[])
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{e}");
        }
        let e = Binding::new(&d, &[], &[], &[("mass_kg", f64::NAN)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("parameter `mass_kg` = NaN"), "{e}");
    }

    #[test]
    fn a_variable_in_another_unit_is_refused_and_spellings_agree() {
        let text = r#"<fmiModelDescription fmiVersion="2.0" modelName="Axis" guid="g">
  <CoSimulation modelIdentifier="Axis"/>
  <ModelVariables>
    <ScalarVariable name="x_mm" valueReference="1" causality="output"><Real unit="mm"/></ScalarVariable>
    <ScalarVariable name="a" valueReference="2" causality="output"><Real unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="torque" valueReference="3" causality="input"><Real unit="N.m"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;
        let d = ModelDescription::parse(text, "axis.fmu").unwrap();
        let b = Binding::new(
            &d,
            &[("torque_nm", "torque")],
            &[("position_m", "x_mm"), ("acceleration_m_s2", "a")],
            &[],
        )
        .unwrap();
        units_agree(&d, &b.inputs, &["N·m"]).unwrap();
        units_agree(&d, &b.outputs[1..], &["m/s²"]).unwrap();
        let e = units_agree(&d, &b.outputs, &["m", "m/s²"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("variable `x_mm` is in mm, the rig's `position_m` in m"),
            "{e}"
        );
    }
}
