//! How a control engineer reads a run: which signals go into which time-series view. The
//! Rerun blueprint and the PNG plots are both drawn from this one description.

use hil_contract::Stream;

use hil_plan::Layouts;

/// One line in a view: a signal of a stream, or the tracking error derived from two.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Where the samples come from; `None` for the derived tracking error.
    pub source: Option<(Stream, usize)>,
    /// Entity path in Rerun, `stream/signal`.
    pub entity: String,
    pub label: String,
    pub unit: String,
    pub color: [u8; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub name: String,
    pub series: Vec<Series>,
}

/// The tracking error's entity: reference minus measurement of the tracked signal.
pub fn error_entity(tracked: &str) -> String {
    format!("error/{tracked}")
}

pub fn entity(stream: Stream, signal: &str) -> String {
    format!("{stream}/{signal}")
}

/// The unit a signal's name ends with, for axis labels and grouping ("" when none).
pub fn unit(signal: &str) -> &'static str {
    hil_rig::signal::unit_of(signal)
}

const REFERENCE_GRAY: [u8; 3] = [140, 140, 140];
const MEASURED_BLUE: [u8; 3] = [31, 119, 180];
const COMMAND_ORANGE: [u8; 3] = [255, 127, 14];
const ERROR_RED: [u8; 3] = [214, 39, 40];
const TRUTH_GREEN: [u8; 3] = [44, 160, 44];
const PALETTE: [[u8; 3]; 6] = [
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
];

/// The standard views of a loop: reference against measurement (with the simulation's truth
/// of the same signal beside it), tracking error, the other feedback by unit, command (actuator
/// signals and anything in their unit, such as the unsaturated value), the controller's other
/// signals by unit, disturbances, the rest of the truth by unit, and timing where the loop
/// records it. Units are the layouts': a described rig's own, else the names' suffixes.
pub fn standard_views(layouts: &Layouts, actuators: usize, tracked: (usize, usize)) -> Vec<View> {
    let views = Views { layouts };
    let mut all = views.measured(tracked);
    all.extend(views.command(actuators));
    all.extend(views.disturbances());
    all.extend(views.truth());
    all.extend(views.timing());
    all
}

/// The standard views of one loop's layouts, a group of views each.
struct Views<'a> {
    layouts: &'a Layouts,
}

impl Views<'_> {
    fn series(&self, stream: Stream, index: usize, color: [u8; 3]) -> Series {
        let layout = self.layouts.of(stream);
        let name = &layout.names()[index];
        Series {
            source: Some((stream, index)),
            entity: entity(stream, name),
            label: format!("{stream} {name}"),
            unit: layout.unit(index).to_string(),
            color,
        }
    }

    /// The simulation's truth of a sensor signal (`true_position_m` of `position_m`).
    fn truth_of(&self, sensor_name: &str) -> Option<usize> {
        self.layouts
            .truth
            .names()
            .iter()
            .position(|t| t.strip_prefix("true_") == Some(sensor_name))
    }

    /// Whether truth signal `i` is shown beside the sensor signal it is the truth of.
    fn beside(&self, i: usize) -> bool {
        self.layouts.truth.names()[i]
            .strip_prefix("true_")
            .is_some_and(|n| self.layouts.sensor.position(n).is_some())
    }

    /// Sensor signal `i`, with its truth beside it when the simulation tells it.
    fn with_truth(&self, lines: &mut Vec<Series>, i: usize, color: [u8; 3]) {
        lines.push(self.series(Stream::Sensor, i, color));
        if let Some(t) = self.truth_of(&self.layouts.sensor.names()[i]) {
            lines.push(self.series(Stream::Truth, t, TRUTH_GREEN));
        }
    }

    /// Reference against measurement, the tracking error, the other feedback by unit.
    fn measured(&self, tracked: (usize, usize)) -> Vec<View> {
        let layouts = self.layouts;
        let sensor = layouts.sensor.names();
        let mut views = Vec::new();
        let mut measured = Vec::new();
        let mut feedback: Vec<usize> = Vec::new();
        for (i, name) in sensor.iter().enumerate() {
            match layouts.reference.position(name) {
                Some(r) => {
                    measured.push(self.series(Stream::Reference, r, REFERENCE_GRAY));
                    self.with_truth(&mut measured, i, MEASURED_BLUE);
                }
                None => feedback.push(i),
            }
        }
        views.push(View {
            name: "Reference vs measured".into(),
            series: measured,
        });
        views.push(View {
            name: format!("Tracking error [{}]", layouts.sensor.unit(tracked.0)),
            series: vec![Series {
                source: None,
                entity: error_entity(&sensor[tracked.0]),
                label: format!("error {}", sensor[tracked.0]),
                unit: layouts.sensor.unit(tracked.0).to_string(),
                color: ERROR_RED,
            }],
        });
        let mut feedback_units: Vec<&str> = Vec::new();
        for &i in &feedback {
            if !feedback_units.contains(&layouts.sensor.unit(i)) {
                feedback_units.push(layouts.sensor.unit(i));
            }
        }
        for u in feedback_units {
            let mut lines = Vec::new();
            for (j, &i) in feedback
                .iter()
                .filter(|&&i| layouts.sensor.unit(i) == u)
                .enumerate()
            {
                let color = if j == 0 {
                    MEASURED_BLUE
                } else {
                    PALETTE[j % PALETTE.len()]
                };
                self.with_truth(&mut lines, i, color);
            }
            views.push(View {
                name: format!("Measured [{u}]"),
                series: lines,
            });
        }
        views
    }

    /// The command (actuator signals and anything in their unit, such as the unsaturated
    /// value), then the controller's other signals by unit, with the reference profile's
    /// signals of the same unit beside them.
    fn command(&self, actuators: usize) -> Vec<View> {
        let layouts = self.layouts;
        let reference = layouts.reference.names();
        let command = layouts.command.names();
        let mut views = Vec::new();
        let unit_of = |i: usize| layouts.command.unit(i);
        let actuator_units: Vec<&str> = (0..actuators).map(unit_of).collect();
        let (in_command, rest): (Vec<usize>, Vec<usize>) = (0..command.len())
            .partition(|&i| i < actuators || actuator_units.contains(&unit_of(i)));
        views.push(View {
            name: format!("Command [{}]", actuator_units.join(", ")),
            series: in_command
                .iter()
                .enumerate()
                .map(|(j, &i)| {
                    let color = if j == 0 {
                        COMMAND_ORANGE
                    } else {
                        PALETTE[j % PALETTE.len()]
                    };
                    self.series(Stream::Command, i, color)
                })
                .collect(),
        });
        let mut units: Vec<&str> = Vec::new();
        for &i in &rest {
            let u = unit_of(i);
            if !units.contains(&u) {
                units.push(u);
            }
        }
        // The reference profile signals not shown against a measurement go beside the
        // controller's signals of the same unit (reference velocity beside the velocity
        // estimate), or alone.
        let profile: Vec<usize> = (0..hil_scenarios::REFERENCE_SIGNALS.len().min(reference.len()))
            .filter(|&i| layouts.sensor.position(&reference[i]).is_none())
            .collect();
        for &i in &profile {
            let u = layouts.reference.unit(i);
            if !units.contains(&u) {
                units.push(u);
            }
        }
        for u in units {
            let mut lines: Vec<Series> = profile
                .iter()
                .filter(|&&i| layouts.reference.unit(i) == u)
                .map(|&i| self.series(Stream::Reference, i, REFERENCE_GRAY))
                .collect();
            let own: Vec<usize> = rest.iter().copied().filter(|&i| unit_of(i) == u).collect();
            lines.extend(
                own.iter()
                    .enumerate()
                    .map(|(j, &i)| self.series(Stream::Command, i, PALETTE[j % PALETTE.len()])),
            );
            let name = if own.is_empty() {
                format!("Reference [{u}]")
            } else {
                format!("Controller signals [{u}]")
            };
            views.push(View {
                name,
                series: lines,
            });
        }
        views
    }

    /// The scenario's disturbances, beyond the reference profile.
    fn disturbances(&self) -> Option<View> {
        let reference = self.layouts.reference.names();
        let disturbances: Vec<Series> = (hil_scenarios::REFERENCE_SIGNALS.len()..reference.len())
            .enumerate()
            .map(|(j, i)| self.series(Stream::Reference, i, PALETTE[j % PALETTE.len()]))
            .collect();
        (!disturbances.is_empty()).then(|| View {
            name: "Disturbances".into(),
            series: disturbances,
        })
    }

    /// The simulation's truth not shown beside a sensor signal, by unit.
    fn truth(&self) -> Vec<View> {
        let layouts = self.layouts;
        let truth = layouts.truth.names();
        let mut truth_units: Vec<&str> = Vec::new();
        for i in (0..truth.len()).filter(|&i| !self.beside(i)) {
            if !truth_units.contains(&layouts.truth.unit(i)) {
                truth_units.push(layouts.truth.unit(i));
            }
        }
        truth_units
            .into_iter()
            .map(|u| View {
                name: format!("Simulation truth [{u}]"),
                series: (0..truth.len())
                    .filter(|&i| !self.beside(i) && layouts.truth.unit(i) == u)
                    .map(|i| self.series(Stream::Truth, i, PALETTE[i % PALETTE.len()]))
                    .collect(),
            })
            .collect()
    }

    /// Timing, where the loop records it: the latencies, and the deadline misses.
    fn timing(&self) -> Vec<View> {
        let layouts = self.layouts;
        let mut views = Vec::new();
        if layouts.timing_recorded {
            let timing = layouts.timing.names();
            views.push(View {
                name: "Timing [µs]".into(),
                series: (0..timing.len())
                    .filter(|&i| layouts.timing.unit(i) == "µs")
                    .map(|i| self.series(Stream::Timing, i, PALETTE[i % PALETTE.len()]))
                    .collect(),
            });
            if let Some(i) = layouts.timing.position("deadline_missed") {
                views.push(View {
                    name: "Deadline misses".into(),
                    series: vec![self.series(Stream::Timing, i, ERROR_RED)],
                });
            }
        }
        views
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_contract::Layout;

    #[test]
    fn the_views_group_signals_by_role_and_unit() {
        let layouts = Layouts {
            sensor: Layout::new(["position_m"]),
            reference: Layout::new(["position_m", "velocity_m_s", "acceleration_m_s2", "pulse_v"]),
            command: Layout::new(["vir_v", "nu_v", "velocity_est_m_s", "position_error_m"]),
            timing: Layout::new(hil_contract::sample::TIMING_SIGNALS),
            timing_recorded: true,
            truth: Layout::new(["true_position_m", "true_friction_nm"]),
        };
        let views = standard_views(&layouts, 1, (0, 0));
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "Reference vs measured",
                "Tracking error [m]",
                "Command [V]",
                "Controller signals [m/s]",
                "Controller signals [m]",
                "Reference [m/s²]",
                "Disturbances",
                "Simulation truth [N·m]",
                "Timing [µs]",
                "Deadline misses"
            ]
        );
        let measured: Vec<&str> = views[0].series.iter().map(|s| s.entity.as_str()).collect();
        assert_eq!(
            measured,
            [
                "reference/position_m",
                "sensor/position_m",
                "truth/true_position_m"
            ]
        );
        let entities: Vec<&str> = views[2].series.iter().map(|s| s.entity.as_str()).collect();
        assert_eq!(entities, ["command/vir_v", "command/nu_v"]);
        assert_eq!(views[1].series[0].entity, "error/position_m");
        let velocity: Vec<&str> = views[3].series.iter().map(|s| s.entity.as_str()).collect();
        assert_eq!(
            velocity,
            ["reference/velocity_m_s", "command/velocity_est_m_s"]
        );
        assert_eq!(unit("velocity_est_m_s"), "m/s");
        assert_eq!(unit("acceleration_m_s2"), "m/s²");
    }

    #[test]
    fn feedback_without_a_reference_is_grouped_by_its_own_unit() {
        let layouts = Layouts {
            sensor: Layout::with_units([
                ("position_m".to_string(), "m".to_string()),
                ("motor_current_a".to_string(), "A".to_string()),
                ("winding_temperature_c".to_string(), "°C".to_string()),
                ("phase_current_a".to_string(), "A".to_string()),
            ]),
            reference: Layout::new(["position_m", "velocity_m_s", "acceleration_m_s2"]),
            command: Layout::new(["vir_v", "nu_v"]),
            timing: Layout::new(hil_contract::sample::TIMING_SIGNALS),
            timing_recorded: false,
            truth: Layout::new(Vec::<String>::new()),
        };
        let views = standard_views(&layouts, 1, (0, 0));
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "Reference vs measured",
                "Tracking error [m]",
                "Measured [A]",
                "Measured [°C]",
                "Command [V]",
                "Reference [m/s]",
                "Reference [m/s²]"
            ]
        );
        let amperes: Vec<&str> = views[2].series.iter().map(|s| s.entity.as_str()).collect();
        assert_eq!(
            amperes,
            ["sensor/motor_current_a", "sensor/phase_current_a"]
        );
        assert_eq!(views[3].series[0].unit, "°C");
    }
}
