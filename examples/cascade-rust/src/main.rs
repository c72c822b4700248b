//! A controller of the user's: the EMPS benchmark's cascade, written from its description
//! (a proportional position loop around a proportional velocity loop, the velocity from a
//! two-tap filter of the encoder, a one-sample computation delay, ±10 V), with nothing of hil
//! but the node library. `hil up --config loop.toml` builds it, starts it in the controller's
//! place and records the loop; in lockstep its commands equal the built-in cascade's bit for
//! bit, because the arithmetic is the same, in the same order.

use std::process::ExitCode;

use hil_node::{ControllerNode, NodeError};

/// The benchmark's gains.
const KP_1_S: f64 = 160.18;
const KV_V_S_M: f64 = 243.45;
const SATURATION_V: f64 = 10.0;

struct Cascade {
    dt_s: f64,
    previous_position_m: Option<f64>,
    previous_filtered_m: f64,
    /// The command computed at the last tick, applied at this one.
    pending_v: f64,
}

impl Cascade {
    /// Command k from the measured and the wanted position: the applied voltage, then what
    /// the loop records beside it (the undelayed command, the velocity estimate, the error).
    fn update(&mut self, position_m: f64, reference_m: f64) -> [f64; 4] {
        let previous = self.previous_position_m.unwrap_or(position_m);
        let filtered = 0.5 * position_m + 0.5 * previous;
        let previous_filtered = if self.previous_position_m.is_some() {
            self.previous_filtered_m
        } else {
            filtered
        };
        let velocity = (filtered - previous_filtered) / self.dt_s;
        let error = reference_m - position_m;
        let nu = KV_V_S_M * (KP_1_S * error - velocity);
        let applied = self.pending_v.clamp(-SATURATION_V, SATURATION_V);
        self.pending_v = nu;
        self.previous_position_m = Some(position_m);
        self.previous_filtered_m = filtered;
        [applied, nu, velocity, error]
    }
}

fn run() -> Result<(), NodeError> {
    let mut node = ControllerNode::from_env()?;
    let info = node.info().clone();
    let (Some(position), Some(wanted)) = (
        info.sensor_index("position_m"),
        info.reference_index("position_m"),
    ) else {
        return Err(NodeError::Plan(format!(
            "rig `{}` has no position_m to control",
            info.rig
        )));
    };
    let mut cascade = Cascade {
        dt_s: info.dt_s,
        previous_position_m: None,
        previous_filtered_m: 0.0,
        pending_v: 0.0,
    };
    while let Some(tick) = node.next()? {
        let command = cascade.update(tick.sensor()[position], tick.reference()[wanted]);
        node.send(tick.k, &command)?;
    }
    node.finish()
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cascade-rust: {e}");
            ExitCode::FAILURE
        }
    }
}
