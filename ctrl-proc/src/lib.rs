//! Controllers: discrete updates at each tick, from sensor k and reference k to command k.
//!
//! A controller never reads a clock and never sees the plant's state: only the signals of the
//! sensor and reference streams, bound by name when it is built. The first
//! [`Controller::actuators`] signals of its command are what the plant applies; the rest are its
//! internal signals (estimates, errors), logged and viewed like any other.

pub mod cascade;
pub mod ells;
pub mod lqg;

use hil_plant::RigConfig;
use hil_services::Layout;
use serde::{Deserialize, Serialize};

pub trait Controller: Send {
    fn command_layout(&self) -> Layout;
    fn actuators(&self) -> usize;
    fn update(&mut self, tick: u64, sensor: &[f64], reference: &[f64], command: &mut [f64]);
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
}

/// The controller of `hil up --plant sim` when none is named.
pub const DEFAULT_CONTROLLER: &str = "cascade";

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
        "cascade"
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
            | ControllerConfig::Obac(_) => None,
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

    pub fn build(
        &self,
        rig: &RigConfig,
        sensor: &Layout,
        reference: &Layout,
        dt_s: f64,
    ) -> Result<Box<dyn Controller>, ControllerError> {
        if let Some((scheme, design)) = self.lqg() {
            let RigConfig::EmpsLqg(params) = rig else {
                return Err(ControllerError(format!(
                    "`{}` is designed for rig `emps-lqg`, not `{}`",
                    scheme.name(),
                    rig.name()
                )));
            };
            return Ok(Box::new(lqg::Lqg::new(
                scheme,
                design.clone(),
                params,
                sensor,
                reference,
                dt_s,
            )?));
        }
        if let Some((scheme, gains)) = self.ells() {
            let RigConfig::Ells(params) = rig else {
                return Err(ControllerError(format!(
                    "`{}` is designed for rig `ells`, not `{}`",
                    scheme.name(),
                    rig.name()
                )));
            };
            return Ok(Box::new(ells::Ells::new(
                scheme,
                gains.clone(),
                params,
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
            _ => unreachable!("the LQG and load simulator controllers are handled above"),
        }
    }
}
