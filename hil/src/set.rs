//! `hil set ctrl.kp_1_s=150`: a parameter change in a running loop, made by its owner (the
//! controller; `ref.` names the reference generator) at a tick boundary and answered with that
//! tick (or refused, with nothing changed).

use std::process::ExitCode;
use std::time::{Duration, Instant};

use hil_contract::Role;
use hil_contract::parameters::{NEXT_TICK, ParameterChange, ParameterOwner, ParameterRequest};
use hil_runtime::cli::BadInput;
use hil_transport::parameters;
use hil_transport::{LoopNode, loop_members};

#[derive(clap::Args, Debug)]
pub struct SetArgs {
    /// `ctrl.<parameter>=<value>[ <unit>]`, e.g. `ctrl.kp_1_s=150` or `"ctrl.kp_1_s=150 1/s"`,
    /// or the reference generator's `ref.<parameter>=…` (`ref.offset_m=0.01`); each is checked
    /// and made on its own, in order.
    #[arg(required = true, value_name = "NAME=VALUE")]
    assignments: Vec<String>,
    /// The loop (default: the one loop running).
    #[arg(long = "loop", value_name = "NAME")]
    loop_name: Option<String>,
    /// Make the change at this tick's boundary (default: the next one its owner reaches: the
    /// controller's next update, the first reference not yet published).
    #[arg(long, value_name = "TICK")]
    at_tick: Option<u64>,
    /// How long to wait for the controller's answer.
    #[arg(long, default_value_t = 5.0, value_name = "S")]
    timeout: f64,
}

/// One assignment as typed.
#[derive(Debug, Clone, PartialEq)]
struct Assignment {
    name: String,
    value: f64,
    unit: Option<String>,
}

fn parse_assignment(text: &str) -> Result<Assignment, BadInput> {
    let bad = |why: &str| {
        BadInput(format!(
            "`{text}`: {why} (expected ctrl.<parameter>=<value>[ <unit>] or ref.<parameter>=…)"
        ))
    };
    let (name, value) = text.split_once('=').ok_or_else(|| bad("no `=`"))?;
    let value = value.trim();
    let number_end = value
        .find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E')))
        .unwrap_or(value.len());
    let (number, unit) = value.split_at(number_end);
    let value: f64 = number
        .parse()
        .map_err(|_| bad("the value is not a number"))?;
    let unit = unit.trim();
    Ok(Assignment {
        name: name.trim().to_string(),
        value,
        unit: (!unit.is_empty()).then(|| unit.to_string()),
    })
}

pub fn set(args: &SetArgs) -> anyhow::Result<ExitCode> {
    let assignments = args
        .assignments
        .iter()
        .map(|a| parse_assignment(a))
        .collect::<Result<Vec<_>, _>>()?;
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        return Err(BadInput(format!("--timeout {}: must be positive", args.timeout)).into());
    }
    let loop_name = running_loop(args.loop_name.as_deref())?;
    let node = LoopNode::join(&loop_name, Role::Operator)?;
    // Subscribed before asking: the answer cannot come before this exists.
    let answers = node.parameter_changes_in()?;
    let requests = node.parameter_requests_out()?;
    let mut refused = false;
    for (n, a) in assignments.iter().enumerate() {
        let id = (u64::from(std::process::id()) << 20) | (n as u64 + 1);
        parameters::send(
            &requests,
            ParameterRequest::new(
                id,
                &a.name,
                a.value,
                a.unit.as_deref().unwrap_or(""),
                args.at_tick.unwrap_or(NEXT_TICK),
            ),
        )?;
        let answer = await_answer(&answers, id, Duration::from_secs_f64(args.timeout))?;
        match answer {
            Some(c) if c.applied() => println!(
                "{}: {} → {}{} from tick {}",
                c.name.as_str(),
                c.old,
                c.new,
                unit_suffix(c.unit.as_str()),
                c.tick
            ),
            Some(c) => {
                eprintln!("hil set: {}: refused: {}", a.name, c.refusal.as_str());
                refused = true;
            }
            None => anyhow::bail!(
                "no answer from the {} of loop `{loop_name}` within {} s ({} not set)",
                ParameterOwner::of(&a.name).map_or("controller", |(owner, _)| owner.noun()),
                args.timeout,
                a.name
            ),
        }
    }
    Ok(if refused {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// ` 1/s`, or nothing for a parameter without a unit.
pub(crate) fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

/// The loop named, which must run a controller; or the one such loop of this user.
fn running_loop(named: Option<&str>) -> Result<String, BadInput> {
    let with_controller: Vec<String> = loop_members()
        .into_iter()
        .filter(|(_, members)| {
            members
                .iter()
                .any(|m| m.alive && m.node == Role::Controller.node_name())
        })
        .map(|(name, _)| name)
        .collect();
    match named {
        Some(name) if with_controller.iter().any(|l| l == name) => Ok(name.to_string()),
        Some(name) => Err(BadInput(format!(
            "no running loop `{name}` with a controller"
        ))),
        None => match with_controller.as_slice() {
            [one] => Ok(one.clone()),
            [] => Err(BadInput("no running loop with a controller".into())),
            many => Err(BadInput(format!(
                "{} loops run ({}): name one with --loop",
                many.len(),
                many.join(", ")
            ))),
        },
    }
}

fn await_answer(
    answers: &parameters::ChangeSubscriber,
    id: u64,
    timeout: Duration,
) -> anyhow::Result<Option<ParameterChange>> {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        while let Some(change) = parameters::receive(answers)? {
            if change.request == id {
                return Ok(Some(change));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_assignment_is_a_name_a_number_and_maybe_a_unit() {
        let a = parse_assignment("ctrl.kp_1_s=150").unwrap();
        assert_eq!(
            (a.name.as_str(), a.value, a.unit),
            ("ctrl.kp_1_s", 150.0, None)
        );
        let a = parse_assignment("ctrl.kp_1_s = 1.5e2 1/s").unwrap();
        assert_eq!((a.value, a.unit.as_deref()), (150.0, Some("1/s")));
        let a = parse_assignment("ctrl.saturation_v=-2.5V").unwrap();
        assert_eq!((a.value, a.unit.as_deref()), (-2.5, Some("V")));
        assert!(parse_assignment("ctrl.kp_1_s").is_err());
        assert!(parse_assignment("ctrl.kp_1_s=fast").is_err());
    }
}
