//! How far a model is from the record: the measures every model of `hil ident` is judged by,
//! on the fit record and on a validation record. Apart from the report, so that the model and
//! the simulation, which compute them, do not depend on the report that shows them.

use serde::Serialize;

#[derive(Debug, Clone, Serialize, Default)]
pub struct Errors {
    /// 100·‖τ − τ̂‖/‖τ‖ over the used samples (equation error).
    pub force_relerr_pct: f64,
    pub force_rms_n: f64,
    pub samples: usize,
    /// Open-loop simulation from the recorded input, started at the first position: rms of
    /// the position error over samples 20.. (the `nonlinear_benchmarks` protocol) [m].
    pub sim_position_rms_m: f64,
    /// Closed-loop simulation with the rig's controller from the recorded reference (with
    /// `--reference`): 100·‖y − y_sim‖/‖y‖ of position and of force.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_position_relerr_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_force_relerr_pct: Option<f64>,
}

impl Errors {
    /// Each measure by its JSON name, the ones the record has.
    pub fn measures(&self) -> Vec<(&'static str, f64)> {
        let mut m = vec![
            ("force_relerr_pct", self.force_relerr_pct),
            ("sim_position_rms_m", self.sim_position_rms_m),
        ];
        if let Some(v) = self.closed_loop_force_relerr_pct {
            m.push(("closed_loop_force_relerr_pct", v));
        }
        if let Some(v) = self.closed_loop_position_relerr_pct {
            m.push(("closed_loop_position_relerr_pct", v));
        }
        m
    }

    /// The measures in which `self` is worse than `than` (a measure that cannot be computed
    /// is worse than any that can).
    pub fn worse_than(&self, than: &Errors) -> Vec<String> {
        self.measures()
            .into_iter()
            .zip(than.measures())
            .filter(|((_, mine), (_, theirs))| {
                !theirs.is_nan()
                    && !matches!(
                        mine.partial_cmp(theirs),
                        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
                    )
            })
            .map(|((name, _), _)| name.to_string())
            .collect()
    }
}
