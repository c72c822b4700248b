//! Controllers: discrete updates at each tick, from sensor k and reference k to command k.
//!
//! A controller never reads a clock and never sees the plant's state: only the signals of the
//! sensor and reference streams, bound by name when it is built, and the rig's nominal
//! parameters (`hil-rig`); this crate does not know the simulation. The leading signals of its
//! command are the rig's inputs, by name; the rest are its internal signals (estimates,
//! errors), logged and viewed like any other. What a controller commands and needs is known
//! from its configuration alone ([`ControllerConfig::command_layout`],
//! [`ControllerConfig::check`]), so that a loop can be planned without designing it.

pub mod cascade;
pub mod ells;
pub mod lqg;
pub mod setpoint;
pub use hil_contract::process;
pub use hil_contract::tunable as parameters;
pub use parameters::{ParameterError, ParameterSpec};

use hil_contract::Layout;
use hil_rig::RigConfig;
use serde::{Deserialize, Serialize};

pub trait Controller: Send {
    /// Command k from sensor k and reference k, in the order of the configuration's
    /// [`ControllerConfig::command_layout`].
    fn update(&mut self, tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]);
    /// Parameter `index` of [`ControllerConfig::parameters`] from the next update on, keeping
    /// the controller's state; returns the value it replaces. Refused: nothing changed.
    fn set_parameter(&mut self, index: usize, value: f64) -> Result<f64, ParameterError>;
}

/// The signals a controller binds by name: sensor, then reference.
pub struct Needs {
    pub sensor: &'static [&'static str],
    pub reference: &'static [&'static str],
}

/// `[controller]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum ControllerConfig {
    /// The EMPS benchmark's position/velocity cascade with its one-sample delay.
    #[serde(rename = "cascade")]
    Cascade(cascade::CascadeGains),
    /// The LQG schemes of the positioning rig (`--rig emps-lqg`), one kind per scheme.
    #[serde(rename = "lqg")]
    Lqg(lqg::LqgDesign),
    #[serde(rename = "integral")]
    Integral(lqg::LqgDesign),
    #[serde(rename = "disturbance_ff")]
    DisturbanceFf(lqg::LqgDesign),
    #[serde(rename = "residual")]
    Residual(lqg::LqgDesign),
    #[serde(rename = "residual_plus_ff")]
    ResidualPlusFf(lqg::LqgDesign),
    #[serde(rename = "nonlinear_adaptive")]
    NonlinearAdaptive(lqg::LqgDesign),
    #[serde(rename = "nonlinear_observer")]
    NonlinearObserver(lqg::LqgDesign),
    /// The load simulator's force controllers (`--rig ells`).
    #[serde(rename = "nfc")]
    Nfc(ells::EllsGains),
    #[serde(rename = "ffc")]
    Ffc(ells::EllsGains),
    #[serde(rename = "obac")]
    Obac(ells::EllsGains),
    /// The set points of a drive that closes its own loops: `[drive] mode = "csp"`.
    #[serde(rename = "position_setpoint")]
    PositionSetpoint(setpoint::SetpointGains),
    /// `[drive] mode = "csv"`.
    #[serde(rename = "velocity_setpoint")]
    VelocitySetpoint(setpoint::SetpointGains),
    /// A program of the user's, joining the loop through the node library.
    #[serde(rename = "process")]
    Process(process::UserProcess),
}

#[derive(Debug, thiserror::Error)]
#[error("[controller] {0}")]
pub struct ControllerError(pub String);

impl ControllerConfig {
    pub fn name(&self) -> &'static str {
        if let Some((scheme, _)) = self.lqg() {
            return scheme.name();
        }
        if let Some((scheme, _)) = self.ells() {
            return scheme.name();
        }
        match self {
            ControllerConfig::Process(_) => "process",
            ControllerConfig::PositionSetpoint(_) => "position_setpoint",
            ControllerConfig::VelocitySetpoint(_) => "velocity_setpoint",
            _ => "cascade",
        }
    }

    /// The target and gains of a set-point controller.
    pub fn setpoint(&self) -> Option<(setpoint::Target, &setpoint::SetpointGains)> {
        match self {
            ControllerConfig::PositionSetpoint(g) => Some((setpoint::Target::Position, g)),
            ControllerConfig::VelocitySetpoint(g) => Some((setpoint::Target::Velocity, g)),
            _ => None,
        }
    }

    /// The user's program, when the controller is one.
    pub fn process(&self) -> Option<&process::UserProcess> {
        match self {
            ControllerConfig::Process(p) => Some(p),
            _ => None,
        }
    }

    /// The scheme and gains of a load simulator controller.
    pub fn ells(&self) -> Option<(ells::EllsScheme, &ells::EllsGains)> {
        match self {
            ControllerConfig::Nfc(g) => Some((ells::EllsScheme::Nfc, g)),
            ControllerConfig::Ffc(g) => Some((ells::EllsScheme::Ffc, g)),
            ControllerConfig::Obac(g) => Some((ells::EllsScheme::Obac, g)),
            _ => None,
        }
    }

    pub fn of_ells_scheme(scheme: ells::EllsScheme, gains: ells::EllsGains) -> ControllerConfig {
        match scheme {
            ells::EllsScheme::Nfc => ControllerConfig::Nfc(gains),
            ells::EllsScheme::Ffc => ControllerConfig::Ffc(gains),
            ells::EllsScheme::Obac => ControllerConfig::Obac(gains),
        }
    }

    /// The scheme and design of an LQG controller.
    pub fn lqg(&self) -> Option<(lqg::Scheme, &lqg::LqgDesign)> {
        use lqg::Scheme as S;
        match self {
            ControllerConfig::Cascade(_)
            | ControllerConfig::Nfc(_)
            | ControllerConfig::Ffc(_)
            | ControllerConfig::Obac(_)
            | ControllerConfig::PositionSetpoint(_)
            | ControllerConfig::VelocitySetpoint(_)
            | ControllerConfig::Process(_) => None,
            ControllerConfig::Lqg(d) => Some((S::Lqg, d)),
            ControllerConfig::Integral(d) => Some((S::Integral, d)),
            ControllerConfig::DisturbanceFf(d) => Some((S::DisturbanceFf, d)),
            ControllerConfig::Residual(d) => Some((S::Residual, d)),
            ControllerConfig::ResidualPlusFf(d) => Some((S::ResidualPlusFf, d)),
            ControllerConfig::NonlinearAdaptive(d) => Some((S::NonlinearAdaptive, d)),
            ControllerConfig::NonlinearObserver(d) => Some((S::NonlinearObserver, d)),
        }
    }

    /// The configuration of `scheme` with `design`.
    pub fn of_scheme(scheme: lqg::Scheme, design: lqg::LqgDesign) -> ControllerConfig {
        use lqg::Scheme as S;
        match scheme {
            S::Lqg => ControllerConfig::Lqg(design),
            S::Integral => ControllerConfig::Integral(design),
            S::DisturbanceFf => ControllerConfig::DisturbanceFf(design),
            S::Residual => ControllerConfig::Residual(design),
            S::ResidualPlusFf => ControllerConfig::ResidualPlusFf(design),
            S::NonlinearAdaptive => ControllerConfig::NonlinearAdaptive(design),
            S::NonlinearObserver => ControllerConfig::NonlinearObserver(design),
        }
    }

    /// What a running controller of this configuration can change, in index order.
    pub fn parameters(&self) -> Vec<ParameterSpec> {
        match self {
            ControllerConfig::Cascade(_) => parameters::specs(&cascade::PARAMETERS),
            ControllerConfig::Process(p) => p.parameter_specs(),
            _ if self.setpoint().is_some() => parameters::specs(&setpoint::PARAMETERS),
            _ if self.lqg().is_some() => parameters::specs(&lqg::PARAMETERS),
            _ => parameters::specs(&ells::PARAMETERS),
        }
    }

    /// The index of the parameter `name`, or why there is none.
    pub fn parameter(&self, name: &str) -> Result<(usize, ParameterSpec), ParameterError> {
        let all = self.parameters();
        all.iter()
            .position(|p| p.name == name)
            .map(|i| (i, all[i]))
            .ok_or_else(|| ParameterError::Unknown {
                owner: format!("controller `{}`", self.name()),
                name: name.to_string(),
                known: all.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            })
    }

    /// This configuration with parameter `index` set to `value` (checked against its range):
    /// what a loop that applied the change would be started with.
    pub fn with_parameter(
        &self,
        index: usize,
        value: f64,
    ) -> Result<ControllerConfig, ParameterError> {
        let mut next = self.clone();
        match &mut next {
            ControllerConfig::Cascade(g) => {
                *g = parameters::changed(&cascade::PARAMETERS, g, index, value)?.0
            }
            ControllerConfig::Nfc(g) | ControllerConfig::Ffc(g) | ControllerConfig::Obac(g) => {
                *g = parameters::changed(&ells::PARAMETERS, g, index, value)?.0
            }
            ControllerConfig::PositionSetpoint(g) | ControllerConfig::VelocitySetpoint(g) => {
                *g = parameters::changed(&setpoint::PARAMETERS, g, index, value)?.0
            }
            ControllerConfig::Process(p) => {
                let declared =
                    p.parameters
                        .get_mut(index)
                        .ok_or_else(|| ParameterError::Unknown {
                            owner: "controller `process`".into(),
                            name: format!("#{index}"),
                            known: String::new(),
                        })?;
                declared.spec().check(value, None)?;
                declared.value = value;
            }
            ControllerConfig::Lqg(d)
            | ControllerConfig::Integral(d)
            | ControllerConfig::DisturbanceFf(d)
            | ControllerConfig::Residual(d)
            | ControllerConfig::ResidualPlusFf(d)
            | ControllerConfig::NonlinearAdaptive(d)
            | ControllerConfig::NonlinearObserver(d) => {
                *d = parameters::changed(&lqg::PARAMETERS, d, index, value)?.0
            }
        }
        Ok(next)
    }

    /// The command this controller publishes: the rig's inputs first, then its own signals.
    pub fn command_layout(&self) -> Layout {
        match self {
            ControllerConfig::Cascade(_) => Layout::new(cascade::COMMAND_SIGNALS),
            ControllerConfig::Process(p) => p.layout(),
            ControllerConfig::PositionSetpoint(_) => {
                Layout::new(setpoint::POSITION_COMMAND_SIGNALS)
            }
            ControllerConfig::VelocitySetpoint(_) => {
                Layout::new(setpoint::VELOCITY_COMMAND_SIGNALS)
            }
            _ if self.lqg().is_some() => Layout::new(lqg::COMMAND_SIGNALS),
            _ => Layout::new(ells::COMMAND_SIGNALS),
        }
    }

    /// The sensor and reference signals the controller binds.
    pub fn needs(&self) -> Needs {
        match self {
            ControllerConfig::Cascade(_) => cascade::NEEDS,
            _ if self.setpoint().is_some() => setpoint::NEEDS,
            // The process reads what it likes of the streams, by the names the loop gives it.
            ControllerConfig::Process(_) => Needs {
                sensor: &[],
                reference: &[],
            },
            _ if self.lqg().is_some() => lqg::NEEDS,
            _ => ells::NEEDS,
        }
    }

    /// Whether the controller can run on `rig` with these streams, without designing it: a
    /// controller designed for one rig's model refuses another, and every signal it binds must
    /// be there.
    pub fn check(
        &self,
        rig: &RigConfig,
        sensor: &Layout,
        reference: &Layout,
    ) -> Result<(), ControllerError> {
        let designed_for = match self {
            ControllerConfig::Cascade(_) | ControllerConfig::Process(_) => None,
            _ if self.setpoint().is_some() => None,
            _ if self.lqg().is_some() => Some(("emps-lqg", matches!(rig, RigConfig::EmpsLqg(_)))),
            _ => Some(("ells", matches!(rig, RigConfig::Ells(_)))),
        };
        if let Some((kind, false)) = designed_for {
            return Err(ControllerError(format!(
                "`{}` is designed for rig `{kind}`, not `{}`",
                self.name(),
                rig.name()
            )));
        }
        match self {
            ControllerConfig::Cascade(gains) => gains.validate()?,
            ControllerConfig::PositionSetpoint(gains)
            | ControllerConfig::VelocitySetpoint(gains) => gains.validate()?,
            ControllerConfig::Process(p) => p
                .validate(Some("what it commands (the rig's inputs first)"))
                .map_err(|e| ControllerError(e.0))?,
            _ => {
                if let Some((_, design)) = self.lqg() {
                    design.validate()?;
                }
                if let Some((_, gains)) = self.ells() {
                    gains.validate()?;
                }
            }
        }
        let needs = self.needs();
        let err = |e: hil_contract::layout::MissingSignal| ControllerError(e.to_string());
        for name in needs.sensor {
            sensor.require("sensor", name).map_err(err)?;
        }
        for name in needs.reference {
            reference.require("reference", name).map_err(err)?;
        }
        Ok(())
    }

    pub fn build(
        &self,
        rig: &RigConfig,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        self.check(rig, sensor, reference)?;
        if let ControllerConfig::Process(p) = self {
            return Err(ControllerError(format!(
                "kind `process` (`{}`) runs as a process of its own, which `hil up` starts; it cannot run inside this one",
                p.shown()
            )));
        }
        if let Some((scheme, design)) = self.lqg() {
            let RigConfig::EmpsLqg(rig) = rig else {
                unreachable!("checked: an LQG scheme runs on emps-lqg");
            };
            return Ok(Box::new(lqg::Lqg::new(
                scheme,
                design.clone(),
                &rig.nominal,
                sensor,
                reference,
                dt_s,
            )?));
        }
        if let Some((scheme, gains)) = self.ells() {
            let RigConfig::Ells(rig) = rig else {
                unreachable!("checked: a load simulator controller runs on ells");
            };
            return Ok(Box::new(ells::Ells::new(
                scheme,
                gains.clone(),
                &rig.nominal,
                sensor,
                reference,
                dt_s,
            )?));
        }
        if let Some((target, gains)) = self.setpoint() {
            return Ok(Box::new(setpoint::Setpoint::new(
                target,
                gains.clone(),
                sensor,
                reference,
                dt_s,
            )?));
        }
        match self {
            ControllerConfig::Cascade(gains) => Ok(Box::new(cascade::Cascade::new(
                gains.clone(),
                sensor,
                reference,
                dt_s,
            )?)),
            _ => {
                unreachable!("the LQG, load simulator and set-point controllers are handled above")
            }
        }
    }
}
