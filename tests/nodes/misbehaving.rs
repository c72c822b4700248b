//! A controller of the user's that misbehaves at a tick, as the device under test may: the
//! tests start it in the controller's place to see that each fault ends the loop with one line
//! naming it and a recording complete up to there. `HIL_TEST_FAULT` says what and when:
//! `crash@K` (abort), `nan@K` (a NaN command), `wrong-tick@K` (command K names tick K−1),
//! `exit@K` (return before answering K), `never` (never connect). Until then it commands
//! `gain·(reference − position)` volts, `gain` its declared parameter when the loop file
//! declares one (the loop changes it), else 0.5.

use std::process::ExitCode;

use hil_node::ControllerNode;

fn main() -> ExitCode {
    let fault = std::env::var("HIL_TEST_FAULT").unwrap_or_default();
    if fault == "never" {
        // Alive, but never in the loop: hil up must give up on it and say so.
        loop {
            std::thread::park();
        }
    }
    let (kind, at) = fault.split_once('@').unwrap_or(("none", ""));
    let at: u64 = at.parse().unwrap_or(u64::MAX);
    let mut node = match ControllerNode::from_env() {
        Ok(node) => node,
        Err(e) => {
            eprintln!("misbehaving: {e}");
            return ExitCode::FAILURE;
        }
    };
    let info = node.info().clone();
    let position = info.sensor_index("position_m").unwrap_or(0);
    let wanted = info.reference_index("position_m").unwrap_or(0);
    let gain = info.parameter_index("gain");
    let mut command = vec![0.0; info.command.len()];
    loop {
        let tick = match node.next() {
            Ok(Some(tick)) => tick,
            Ok(None) => return ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("misbehaving: {e}");
                return ExitCode::FAILURE;
            }
        };
        let k = gain.and_then(|i| node.parameter(i)).unwrap_or(0.5);
        command[0] = k * (tick.reference()[wanted] - tick.sensor()[position]);
        let mut named = tick.k;
        if tick.k == at {
            match kind {
                "crash" => std::process::abort(),
                "nan" => command[0] = f64::NAN,
                "wrong-tick" => named = tick.k - 1,
                "exit" => return ExitCode::SUCCESS,
                _ => {}
            }
        }
        if let Err(e) = node.send(named, &command) {
            eprintln!("misbehaving: {e}");
            return ExitCode::FAILURE;
        }
    }
}
