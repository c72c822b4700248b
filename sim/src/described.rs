//! A simulated axis behind a described rig's signals: the EMPS axis (exact stick–slip motion,
//! encoder) driven by a voltage command, with the motor current the drive force takes and a
//! first-order thermal model of the winding. It lets a drive emulator (or `--plant sim`) send
//! the feedback a user's rig file names, so that the rig can be tried before the drive exists.
//!
//! Each sensor signal must be one of the quantities the axis has ([`Quantity`]); the rig's
//! single input is the command voltage. The axis's parameters are the rig's nominal values of
//! the same names, or the EMPS benchmark's and the defaults below where the file gives none:
//!
//! ```text
//! M q̈ = gτ·u − Fv·q̇ − Fc·sign(q̇) − offset       (hil_rig::emps)
//! i = gτ·u / kf                                     force_constant_n_a
//! C·dT/dt = R·i² − (T − T_amb)/R_th                 winding_resistance_ohm, thermal_resistance_k_w,
//!                                                   thermal_capacity_j_k, ambient_temperature_c
//! ```

use hil_rig::RigError;
use hil_rig::described::DescribedRig;
use hil_rig::emps::EmpsNominal;

use crate::Plant;
use crate::emps::{EmpsState, encoder, step};

/// What the axis can report on a sensor signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The encoder's position [m].
    Position,
    /// The drive's speed estimate: encoder counts over the last tick [m/s].
    Velocity,
    /// The motor current over the last tick [A].
    MotorCurrent,
    /// The winding's temperature [°C].
    WindingTemperature,
    /// The drive force over the last tick [N].
    DriveForce,
}

impl Quantity {
    const ALL: [(&'static str, &'static str, Quantity); 5] = [
        ("position_m", "m", Quantity::Position),
        ("velocity_m_s", "m/s", Quantity::Velocity),
        ("motor_current_a", "A", Quantity::MotorCurrent),
        ("winding_temperature_c", "°C", Quantity::WindingTemperature),
        ("drive_force_n", "N", Quantity::DriveForce),
    ];

    fn of(name: &str, unit: &str) -> Result<Quantity, RigError> {
        let known = || {
            Quantity::ALL
                .iter()
                .map(|(n, u, _)| format!("{n} [{u}]"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match Quantity::ALL.iter().find(|(n, _, _)| *n == name) {
            Some((_, u, q)) if *u == unit => Ok(*q),
            Some((_, u, _)) => Err(RigError(format!(
                "sensor `{name}` [{unit}]: the simulated axis gives it in {u}"
            ))),
            None => Err(RigError(format!(
                "sensor `{name}`: the simulated axis behind a described rig gives {}",
                known()
            ))),
        }
    }
}

/// The winding's thermal model and the motor's force constant.
#[derive(Debug, Clone, PartialEq)]
pub struct Winding {
    /// kf: drive force per ampere [N/A].
    pub force_constant_n_a: f64,
    /// R [Ω].
    pub resistance_ohm: f64,
    /// R_th, winding to ambient [K/W].
    pub thermal_resistance_k_w: f64,
    /// C [J/K].
    pub thermal_capacity_j_k: f64,
    pub ambient_c: f64,
}

pub struct DescribedAxis {
    axis: EmpsNominal,
    winding: Winding,
    outputs: Vec<Quantity>,
    dt_s: f64,
    state: EmpsState,
    temperature_c: f64,
    drive_n: f64,
    /// The encoder's reading at the previous tick, for the drive's speed estimate.
    previous_position_m: f64,
}

impl DescribedAxis {
    pub fn new(rig: &DescribedRig, dt_s: f64) -> Result<DescribedAxis, RigError> {
        rig.validate()?;
        let outputs = rig
            .sensor
            .iter()
            .map(|s| Quantity::of(&s.name, &s.unit))
            .collect::<Result<Vec<_>, _>>()?;
        if rig.inputs.len() != 1 || rig.inputs[0].unit != "V" {
            return Err(RigError(format!(
                "inputs: the simulated axis takes one command in V, not {}",
                rig.inputs
                    .iter()
                    .map(|s| format!("`{}` [{}]", s.name, s.unit))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let d = EmpsNominal::default();
        let axis = EmpsNominal {
            mass_kg: rig.nominal_or("mass_kg", d.mass_kg),
            viscous_n_s_m: rig.nominal_or("viscous_n_s_m", d.viscous_n_s_m),
            coulomb_n: rig.nominal_or("coulomb_n", d.coulomb_n),
            offset_n: rig.nominal_or("offset_n", d.offset_n),
            drive_gain_n_v: rig.nominal_or("drive_gain_n_v", d.drive_gain_n_v),
            encoder_step_m: rig.nominal_or("encoder_step_m", d.encoder_step_m),
            input_delay_samples: 0,
        };
        // A 0.1 N·m/A motor on the benchmark's 2.5 mm screw; a small servo motor's winding.
        let winding = Winding {
            force_constant_n_a: rig.nominal_or("force_constant_n_a", 250.0),
            resistance_ohm: rig.nominal_or("winding_resistance_ohm", 1.2),
            thermal_resistance_k_w: rig.nominal_or("thermal_resistance_k_w", 2.0),
            thermal_capacity_j_k: rig.nominal_or("thermal_capacity_j_k", 150.0),
            ambient_c: rig.nominal_or("ambient_temperature_c", 25.0),
        };
        for (name, v) in [
            ("mass_kg", axis.mass_kg),
            ("drive_gain_n_v", axis.drive_gain_n_v),
            ("force_constant_n_a", winding.force_constant_n_a),
            ("winding_resistance_ohm", winding.resistance_ohm),
            ("thermal_resistance_k_w", winding.thermal_resistance_k_w),
            ("thermal_capacity_j_k", winding.thermal_capacity_j_k),
        ] {
            if v <= 0.0 {
                return Err(RigError(format!("nominal.{name} = {v}: must be positive")));
            }
        }
        for (name, v) in [
            ("viscous_n_s_m", axis.viscous_n_s_m),
            ("coulomb_n", axis.coulomb_n),
            ("encoder_step_m", axis.encoder_step_m),
        ] {
            if v < 0.0 {
                return Err(RigError(format!(
                    "nominal.{name} = {v}: must be zero or positive"
                )));
            }
        }
        Ok(DescribedAxis {
            temperature_c: winding.ambient_c,
            axis,
            winding,
            outputs,
            dt_s,
            state: EmpsState {
                position_m: 0.0,
                velocity_m_s: 0.0,
            },
            drive_n: 0.0,
            previous_position_m: 0.0,
        })
    }

    pub fn temperature_c(&self) -> f64 {
        self.temperature_c
    }
}

impl Plant for DescribedAxis {
    fn measure(&self, _tick: u64, out: &mut [f64]) {
        let position = encoder(self.state.position_m, self.axis.encoder_step_m);
        for (value, quantity) in out.iter_mut().zip(&self.outputs) {
            *value = match quantity {
                Quantity::Position => position,
                Quantity::Velocity => (position - self.previous_position_m) / self.dt_s,
                Quantity::MotorCurrent => self.drive_n / self.winding.force_constant_n_a,
                Quantity::WindingTemperature => self.temperature_c,
                Quantity::DriveForce => self.drive_n,
            };
        }
    }

    fn truth(&self, out: &mut [f64]) {
        out[0] = self.state.position_m;
        out[1] = self.state.velocity_m_s;
    }

    fn advance(&mut self, command: &[f64], _reference: &[f64]) {
        let u_v = command[0];
        self.previous_position_m = encoder(self.state.position_m, self.axis.encoder_step_m);
        self.drive_n = self.axis.drive_gain_n_v * u_v;
        // The current is held over the tick, so the winding's power is too: the first-order
        // model's step is exact.
        let w = &self.winding;
        let current = self.drive_n / w.force_constant_n_a;
        let settled = w.ambient_c + w.resistance_ohm * current * current * w.thermal_resistance_k_w;
        let decay = (-self.dt_s / (w.thermal_resistance_k_w * w.thermal_capacity_j_k)).exp();
        self.temperature_c = settled + (self.temperature_c - settled) * decay;
        self.state = step(&self.axis, &self.state, u_v, self.dt_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(sensor: &str) -> DescribedRig {
        toml::from_str(&format!(
            r#"
            name = "lab-axis"
            rate_hz = 1000
            tracked = "position_m"
            sensor = [{sensor}]
            inputs = [{{ name = "vir_v", unit = "V" }}]
            "#
        ))
        .unwrap()
    }

    #[test]
    fn the_winding_warms_towards_r_i2_r_th_above_ambient() {
        let r = rig(r#"{ name = "position_m", unit = "m" },
                       { name = "motor_current_a", unit = "A" },
                       { name = "winding_temperature_c", unit = "°C" }"#);
        let mut axis = DescribedAxis::new(&r, 1e-3).unwrap();
        // 2 V is 70 N of drive force: the axis moves, and the current is gτ·u/kf.
        let u = 2.0;
        let current = 35.15065188248547 * u / 250.0;
        let settled = 25.0 + 1.2 * current * current * 2.0;
        let tau_s: f64 = 2.0 * 150.0;
        for _ in 0..1000 {
            axis.advance(&[u], &[]);
        }
        let mut y = [0.0; 3];
        axis.measure(1000, &mut y);
        assert!((y[1] - current).abs() < 1e-12, "{y:?}");
        // After one second of 300: T = settled − (settled − ambient)·e^(−1/300).
        let expected = settled - (settled - 25.0) * (-1.0 / tau_s).exp();
        assert!((y[2] - expected).abs() < 1e-9, "{} vs {expected}", y[2]);
        assert!(y[0] > 0.0, "the axis moved: {y:?}");
    }

    #[test]
    fn the_axis_is_the_emps_axis_under_the_same_command() {
        let r =
            rig(r#"{ name = "position_m", unit = "m" }, { name = "velocity_m_s", unit = "m/s" }"#);
        let mut axis = DescribedAxis::new(&r, 1e-3).unwrap();
        let nominal = EmpsNominal::default();
        let mut x = EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.0,
        };
        for k in 0..500 {
            let u = 3.0 * (k as f64 * 0.01).sin();
            axis.advance(&[u], &[]);
            x = step(&nominal, &x, u, 1e-3);
        }
        let mut truth = [0.0; 2];
        axis.truth(&mut truth);
        assert_eq!(truth, [x.position_m, x.velocity_m_s]);
    }

    #[test]
    fn signals_the_axis_does_not_have_are_named() {
        let unknown =
            rig(r#"{ name = "position_m", unit = "m" }, { name = "flux_wb", unit = "Wb" }"#);
        let e = DescribedAxis::new(&unknown, 1e-3)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("sensor `flux_wb`") && e.contains("motor_current_a"),
            "{e}"
        );
        let wrong_unit = rig(r#"{ name = "position_m", unit = "mm" }"#);
        let e = DescribedAxis::new(&wrong_unit, 1e-3)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("gives it in m"), "{e}");
    }
}
