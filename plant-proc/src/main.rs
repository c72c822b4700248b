//! `hil-plant`: the simulated rig in the plant's place, clock master of its loop.
//!
//! Sensor k comes from the model's state at t_k; command k is integrated over [t_k, t_k+1).
//! Lockstep waits as long as it takes; real-time mode wakes on an absolute clock, gives the
//! command until `deadline_fraction` of the period, and on a miss holds the previous command,
//! counts it and records it on the timing stream. The tick itself is `hil_runtime::master`'s.

use std::process::ExitCode;

use clap::Parser;
use hil_contract::MAX_SIGNALS;
use hil_contract::sample::TIMING_SIGNALS;
use hil_contract::{Frame, Role};
use hil_plan::Plan;
use hil_plan::settings::LoopArgs;
use hil_runtime::cli::{BadInput, ClockMasterArgs, exit_with, parse_cli};
use hil_runtime::master::{self, Command, MasterSetup, PlantSide, Sensed, SideError, SidePorts};
use hil_runtime::report::SideReport;
use hil_runtime::stats::Distribution;
use hil_sim::Plant;
use hil_transport::clock::{now_ns, sleep_until_ns};
use hil_transport::stop::StopFlag;

#[derive(Parser, Debug)]
#[command(version, about = "Plant process of a hil loop (the clock master)")]
struct Cli {
    #[command(flatten)]
    loop_args: LoopArgs,
    #[command(flatten)]
    master: ClockMasterArgs,
}

fn main() -> ExitCode {
    let cli: Cli = parse_cli();
    let result = run(&cli);
    exit_with("hil-plant", result.as_ref().err().map(|e| e.as_ref()))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let plan = Plan::load(&cli.loop_args).map_err(BadInput::from_display)?;
    let settings = plan.settings();
    let plant = hil_sim::build(
        &plan.config.rig,
        &plan.layouts.reference,
        settings.dt_s(),
        settings.seed,
    )
    .map_err(BadInput::from_display)?;
    let setup = MasterSetup::from_plan(&plan, Role::Plant, &cli.master);
    let mut side = Simulated {
        plant,
        realtime: setup.realtime,
        dt_ns: setup.dt_ns,
        deadline_ns: (settings.deadline_fraction * setup.dt_ns as f64) as u64,
        inputs: plan.inputs,
        start_ns: 0,
        late_ns: 0,
        u: [0.0; MAX_SIGNALS],
        last_applied: -1,
        misses: 0,
        wake_late: Distribution::default(),
    };
    master::run(&setup, &cli.master, &mut side)?;
    Ok(())
}

/// The rig's model on this process's clock.
struct Simulated {
    plant: Box<dyn Plant>,
    realtime: bool,
    dt_ns: u64,
    deadline_ns: u64,
    inputs: usize,
    /// t_0 of the real-time schedule: tick k is due at `start_ns + k·dt`.
    start_ns: u64,
    /// How late this tick's wake-up was.
    late_ns: u64,
    /// The command applied, held over a miss.
    u: [f64; MAX_SIGNALS],
    /// The tick whose command is applied; -1 before the first command (zero input).
    last_applied: i64,
    misses: u64,
    wake_late: Distribution,
}

impl PlantSide for Simulated {
    fn noun(&self) -> &'static str {
        "the plant"
    }

    fn sense(
        &mut self,
        tick: u64,
        values: &mut [f64],
        _ports: &mut SidePorts,
        _stop: &StopFlag,
    ) -> Result<Option<Sensed>, SideError> {
        // Tick 0 is the start-up tick: it waits for the first reference and command as long
        // as a lockstep tick would (the reference generator starts publishing when it sees
        // sensor 0), and the clock starts when it is done, so that t_1 is the end of tick 0.
        if tick == 0 {
            self.start_ns = now_ns();
        }
        let t_k = self.start_ns + tick * self.dt_ns;
        self.late_ns = 0;
        let paced = self.realtime && tick > 0;
        if paced {
            sleep_until_ns(t_k);
            self.late_ns = now_ns().saturating_sub(t_k);
            self.wake_late.record(self.late_ns);
        }
        self.plant.measure(tick, values);
        Ok(Some(Sensed {
            held: false,
            deadline_ns: paced.then_some(t_k + self.deadline_ns),
            answer: true,
            end_after: None,
            late_ns: self.late_ns,
        }))
    }

    fn truth(&self, values: &mut [f64]) {
        self.plant.truth(values);
    }

    fn actuate(&mut self, command: Command<'_>, ports: &mut SidePorts) -> Result<(), SideError> {
        let missed = command.inputs.is_none();
        match command.inputs {
            Some(inputs) => {
                self.u[..self.inputs].copy_from_slice(inputs);
                self.last_applied = command.tick as i64;
            }
            // Zero-order hold of the last command that arrived in time.
            None => self.misses += 1,
        }
        if let Some(timing) = ports.timing.as_mut() {
            let mut frame = Frame::new(
                command.tick,
                command.tick * self.dt_ns,
                &[
                    self.late_ns as f64 * 1e-3,
                    command.latency_ns as f64 * 1e-3,
                    f64::from(u8::from(missed)),
                    self.last_applied as f64,
                ][..TIMING_SIGNALS.len()],
            );
            if missed {
                frame.flags |= Frame::HELD;
            }
            timing.send(frame)?;
        }
        self.plant
            .advance(&self.u[..self.inputs], command.reference);
        if command.tick == 0 {
            self.start_ns = now_ns().saturating_sub(self.dt_ns);
        }
        Ok(())
    }

    fn misses(&self) -> u64 {
        self.misses
    }

    fn report(&self) -> SideReport {
        SideReport {
            deadline_misses: self.misses,
            wake_lateness_ns: self.wake_late.percentiles(),
            link: None,
        }
    }

    fn summary_line(&self, program: &str, completed: u64, _published: u64, wall_s: f64) -> String {
        format!(
            "{program}: {completed} ticks in {wall_s:.3} s ({:.0} ticks/s), {} deadline misses",
            completed as f64 / wall_s.max(1e-9),
            self.misses
        )
    }
}
