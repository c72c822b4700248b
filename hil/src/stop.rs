//! `hil stop --loop NAME`: a quick stop of a running loop from another terminal. The clock
//! master (plant or drive bridge) stops the loop at its next tick boundary and sends a drive
//! the CiA 402 quick stop before the link closes; the recording ends there and says so.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use hil_contract::Role;
use hil_runtime::cli::BadInput;
use hil_transport::loop_members;
use hil_transport::stop::QUICK_STOP_SIGNAL;

#[derive(clap::Args, Debug)]
pub struct StopArgs {
    /// The loop to stop.
    #[arg(long = "loop", value_name = "NAME")]
    loop_name: String,
    /// How long to wait for the loop's processes to end.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    timeout: f64,
}

pub fn stop(args: &StopArgs) -> anyhow::Result<ExitCode> {
    let name = &args.loop_name;
    let clock = Role::Plant.node_name();
    let plant = loop_members()
        .remove(name)
        .unwrap_or_default()
        .into_iter()
        .find(|m| m.alive && m.node == clock)
        .ok_or_else(|| BadInput(format!("no running loop `{name}` with a clock master")))?;
    let pid = i32::try_from(plant.pid)
        .map_err(|_| anyhow::anyhow!("loop `{name}`: pid {} out of range", plant.pid))?;
    // SAFETY: kill sends a signal to a process and touches no memory of ours.
    if unsafe { libc::kill(pid, QUICK_STOP_SIGNAL) } != 0 {
        anyhow::bail!(
            "cannot signal the clock master of loop `{name}` (pid {pid}): {}",
            std::io::Error::last_os_error()
        );
    }
    println!("hil stop: quick stop sent to the clock master of loop `{name}` (pid {pid})");
    let until = Instant::now() + Duration::from_secs_f64(args.timeout.max(0.1));
    while Instant::now() < until {
        let running = loop_members()
            .remove(name)
            .is_some_and(|members| members.iter().any(|m| m.alive && m.pid == plant.pid));
        if !running {
            println!("hil stop: loop `{name}` stopped");
            return Ok(ExitCode::SUCCESS);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    anyhow::bail!(
        "loop `{name}`: the clock master (pid {pid}) did not end within {} s of the quick stop",
        args.timeout
    )
}
