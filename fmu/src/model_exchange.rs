//! A model-exchange FMU (FMI 2.0 §3, FMI 3.0 §3) stepped like a co-simulation one: this
//! project integrates its continuous states over each communication step with the inputs held
//! ([`crate::ode`]: RK4 or the adaptive Dormand–Prince pair), stops at a time event the model
//! announced, and at the step's end asks the model whether an event happened (an event
//! indicator changed sign, or the completed integrator step asks for one). An event is
//! handled there: event mode, the discrete states updated until the model has none left to
//! update, the continuous states read back. A state event is thus located to within one
//! integration interval — at the loop's rate, a tick.

use crate::ode::{Integrator, Method, OdeError, System};
use crate::{CoSimulation, Fmu, FmuError};

/// How many event iterations an event may take before the model is called broken.
const EVENT_ITERATIONS: usize = 100;

/// What one round of an event iteration says (`fmi2NewDiscreteStates`,
/// `fmi3UpdateDiscreteStates`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update {
    pub needed: bool,
    pub terminate: bool,
    pub next_time_event: Option<f64>,
}

/// The calls of a model-exchange instance, the same in both FMI versions but for their names.
/// Each takes the time it is made at, for what its error says.
pub trait Calls {
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError>;
    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError>;
    fn enter_initialization(&mut self) -> Result<(), FmuError>;
    fn exit_initialization(&mut self) -> Result<(), FmuError>;
    fn enter_event_mode(&mut self, t: f64) -> Result<(), FmuError>;
    fn update_discrete_states(&mut self, t: f64) -> Result<Update, FmuError>;
    fn enter_continuous_time_mode(&mut self, t: f64) -> Result<(), FmuError>;
    /// Whether the model asks for event mode, and whether it asks to terminate.
    fn completed_integrator_step(&mut self, t: f64) -> Result<(bool, bool), FmuError>;
    fn set_time(&mut self, t: f64) -> Result<(), FmuError>;
    fn set_continuous_states(&mut self, x: &[f64], t: f64) -> Result<(), FmuError>;
    fn get_continuous_states(&mut self, x: &mut [f64], t: f64) -> Result<(), FmuError>;
    fn get_derivatives(&mut self, dx: &mut [f64], t: f64) -> Result<(), FmuError>;
    fn get_event_indicators(&mut self, z: &mut [f64], t: f64) -> Result<(), FmuError>;
    fn refuse(&self, message: String) -> FmuError;
}

pub struct ModelExchange<C: Calls> {
    instance: C,
    integrator: Integrator,
    x: Vec<f64>,
    indicators: Vec<f64>,
    indicators_after: Vec<f64>,
    time: f64,
    next_time_event: Option<f64>,
    integration_steps: u64,
}

/// The FMU's right-hand side: states and time set, derivatives read.
struct Rhs<'a, C: Calls>(&'a mut C);

impl<C: Calls> System for Rhs<'_, C> {
    type Error = FmuError;
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), FmuError> {
        self.0.set_time(t)?;
        self.0.set_continuous_states(x, t)?;
        self.0.get_derivatives(dx, t)
    }
}

impl<C: Calls> ModelExchange<C> {
    /// A model-exchange instance of `fmu` (loaded and instantiated, ready for parameters),
    /// integrated by `method`.
    pub fn new(fmu: &Fmu, instance: C, method: Method) -> ModelExchange<C> {
        let d = &fmu.description;
        ModelExchange {
            instance,
            integrator: Integrator::new(method, d.continuous_states),
            x: vec![0.0; d.continuous_states],
            indicators: vec![0.0; d.event_indicators],
            indicators_after: vec![0.0; d.event_indicators],
            time: 0.0,
            next_time_event: None,
            integration_steps: 0,
        }
    }

    /// Integration steps taken so far (the adaptive method's accepted ones).
    pub fn integration_steps(&self) -> u64 {
        self.integration_steps
    }

    /// Event mode at the current time: the discrete states updated until the model needs no
    /// more, then back to continuous time with the states (and indicators) it has now.
    fn handle_event(&mut self) -> Result<(), FmuError> {
        let t = self.time;
        self.instance.enter_event_mode(t)?;
        self.iterate_events()?;
        self.instance.enter_continuous_time_mode(t)
    }

    fn iterate_events(&mut self) -> Result<(), FmuError> {
        let t = self.time;
        for _ in 0..EVENT_ITERATIONS {
            let update = self.instance.update_discrete_states(t)?;
            if update.terminate {
                return Err(self
                    .instance
                    .refuse(format!("asked at t = {t} s to terminate the simulation")));
            }
            self.next_time_event = update.next_time_event;
            if !update.needed {
                self.instance.get_continuous_states(&mut self.x, t)?;
                self.instance
                    .get_event_indicators(&mut self.indicators, t)?;
                return Ok(());
            }
        }
        Err(self.instance.refuse(format!(
            "its event iteration at t = {t} s did not settle in {EVENT_ITERATIONS} rounds"
        )))
    }

    /// Integrates from the current time to `until` and checks for an event there.
    fn integrate_to(&mut self, until: f64) -> Result<(), FmuError> {
        let steps = self
            .integrator
            .advance(&mut Rhs(&mut self.instance), self.time, until, &mut self.x)
            .map_err(|e| match e {
                OdeError::System(e) => e,
                OdeError::StepTooSmall { t, h } => self.instance.refuse(format!(
                    "the integrator's step fell to {h:e} s at t = {t} s (a stiff or discontinuous model: try integrator = \"rk4\")"
                )),
            })?;
        self.integration_steps += steps.accepted;
        self.time = until;
        self.instance.set_time(until)?;
        self.instance.set_continuous_states(&self.x, until)?;
        let (asked, terminate) = self.instance.completed_integrator_step(until)?;
        if terminate {
            return Err(self.instance.refuse(format!(
                "asked at t = {until} s to terminate the simulation"
            )));
        }
        self.instance
            .get_event_indicators(&mut self.indicators_after, until)?;
        let crossed = self
            .indicators
            .iter()
            .zip(&self.indicators_after)
            .any(|(before, after)| (*before > 0.0) != (*after > 0.0));
        let timed = self.next_time_event.is_some_and(|te| te <= until);
        self.indicators.copy_from_slice(&self.indicators_after);
        if asked || crossed || timed {
            self.handle_event()?;
        }
        Ok(())
    }
}

impl<C: Calls> CoSimulation for ModelExchange<C> {
    fn set_real(&mut self, refs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        self.instance.set_real(refs, values)
    }

    fn get_real(&mut self, refs: &[u32], values: &mut [f64]) -> Result<(), FmuError> {
        self.instance.get_real(refs, values)
    }

    /// Initialisation mode, then the initial event iteration (FMI 2.0 §3.2.2, FMI 3.0
    /// §3.2.1), then continuous time.
    fn initialize(&mut self) -> Result<(), FmuError> {
        self.instance.enter_initialization()?;
        self.instance.exit_initialization()?;
        self.iterate_events()?;
        self.instance.enter_continuous_time_mode(self.time)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let end = t + h;
        // A time event inside the step ends an integration interval of its own.
        while let Some(te) = self
            .next_time_event
            .filter(|te| *te > self.time && *te < end)
        {
            self.integrate_to(te)?;
        }
        self.integrate_to(end)
    }
}
