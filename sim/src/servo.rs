//! The loops a servo drive closes itself in cyclic synchronous velocity and position (CiA 402
//! CSV, CSP): a position loop (P, with the set point's own rate as velocity feed-forward)
//! around a velocity loop (PI with anti-windup), the velocity differentiated from the drive's
//! encoder, once per drive cycle. Its output is the rig's actuator input (the drive's torque
//! demand).
//!
//! One implementation for every place a drive in CSV or CSP stands: the emulated drive runs
//! it behind its objects, the simulated plant of a loop whose `[drive]` is in that mode runs
//! it in front of the model. Both feed it the same quantised numbers (the set point as its
//! object carries it, the position as 0x6064 reports it), so a lockstep loop through the
//! emulated drive equals the simulated one sample for sample.

use hil_rig::RigConfig;

/// What the drive's set point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetPoint {
    /// A velocity (CSV): the velocity loop only.
    Velocity,
    /// A position (CSP): the position loop around the velocity loop.
    Position,
}

/// The drive's gains, in the rig's units: position in its position unit, demand in its
/// input's unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoTuning {
    /// Velocity loop proportional gain [input unit per (position unit/s)].
    pub velocity_kp: f64,
    /// Velocity loop integral gain [input unit per position unit].
    pub velocity_ki: f64,
    /// Position loop gain [1/s].
    pub position_kp: f64,
    /// The demand's symmetric limit [input unit].
    pub limit: f64,
}

/// Velocity loop bandwidth of the drive's default tuning [rad/s]: 20 Hz, a decade below the
/// Nyquist rate of a 1 kHz cycle with its one-cycle delay (11° of phase at crossover).
const VELOCITY_BANDWIDTH_RAD_S: f64 = 2.0 * std::f64::consts::PI * 20.0;
/// Integral corner and position loop crossover, a fifth of the velocity loop's: each loop sees
/// the one inside it as a unit gain.
const LOOP_SEPARATION: f64 = 5.0;

impl ServoTuning {
    /// A drive tuned for the rig's axis as a commissioning tool would tune it: the velocity
    /// loop's proportional gain places its crossover at 20 Hz on the rigid mass the rig
    /// declares (`kp = M·ω / g`, M the moved mass and g the input's force gain), the integral
    /// corner and the position loop a fifth of that. `None` for a rig that declares no rigid
    /// axis with a force input (the load simulator's two actuators).
    pub fn for_rig(rig: &RigConfig) -> Option<ServoTuning> {
        let (mass, gain, limit) = match rig {
            RigConfig::Emps(r) => (r.nominal.mass_kg, r.nominal.drive_gain_n_v, 10.0),
            RigConfig::EmpsLqg(r) => {
                let n = &r.nominal;
                let lead2 = n.lead_m_rad * n.lead_m_rad;
                (
                    (n.motor_inertia_kg_m2 + n.load_inertia_kg_m2) / lead2,
                    n.servo_gain_nm_v / n.lead_m_rad,
                    n.servo_limit_v,
                )
            }
            // The simulated axis behind a described rig is the EMPS model with its nominal
            // values (`crate::described`).
            RigConfig::Described(r) => {
                let d = hil_rig::emps::EmpsNominal::default();
                (
                    r.nominal_or("mass_kg", d.mass_kg),
                    r.nominal_or("drive_gain_n_v", d.drive_gain_n_v),
                    10.0,
                )
            }
            RigConfig::Ells(_) => return None,
        };
        let w = VELOCITY_BANDWIDTH_RAD_S;
        let velocity_kp = mass * w / gain;
        Some(ServoTuning {
            velocity_kp,
            velocity_ki: velocity_kp * w / LOOP_SEPARATION,
            position_kp: w / LOOP_SEPARATION,
            limit,
        })
    }
}

/// The drive's loops between cycles.
#[derive(Debug, Clone)]
pub struct DriveLoops {
    set_point: SetPoint,
    tuning: ServoTuning,
    dt_s: f64,
    /// The velocity loop's integral term [input unit].
    integral: f64,
    last_position: Option<f64>,
    last_target: Option<f64>,
}

impl DriveLoops {
    pub fn new(set_point: SetPoint, tuning: ServoTuning, dt_s: f64) -> DriveLoops {
        DriveLoops {
            set_point,
            tuning,
            dt_s,
            integral: 0.0,
            last_position: None,
            last_target: None,
        }
    }

    /// The demand of one cycle from its set point and the position the encoder reads at its
    /// start. The first cycle sees no motion and no change of the set point.
    pub fn demand(&mut self, target: f64, position: f64) -> f64 {
        let t = &self.tuning;
        let velocity = (position - self.last_position.unwrap_or(position)) / self.dt_s;
        self.last_position = Some(position);
        let velocity_target = match self.set_point {
            SetPoint::Velocity => target,
            SetPoint::Position => {
                let feed_forward = (target - self.last_target.unwrap_or(target)) / self.dt_s;
                self.last_target = Some(target);
                feed_forward + t.position_kp * (target - position)
            }
        };
        let error = velocity_target - velocity;
        let integral = self.integral + t.velocity_ki * self.dt_s * error;
        let unlimited = t.velocity_kp * error + integral;
        let demand = unlimited.clamp(-t.limit, t.limit);
        // Anti-windup: the integral stops growing while the demand is held at its limit.
        if demand == unlimited || error.signum() != unlimited.signum() {
            self.integral = integral;
        }
        demand
    }

    /// A drive that is not enabled holds no loop state: enabled again, it starts afresh.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_position = None;
        self.last_target = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tuning() -> ServoTuning {
        ServoTuning {
            velocity_kp: 2.0,
            velocity_ki: 10.0,
            position_kp: 5.0,
            limit: 100.0,
        }
    }

    #[test]
    fn the_velocity_loop_is_a_pi_on_the_differentiated_encoder() {
        let mut loops = DriveLoops::new(SetPoint::Velocity, tuning(), 0.001);
        // Cycle 0: no motion yet, error 1: 2·1 + 10·0.001·1 = 2.01.
        assert!((loops.demand(1.0, 0.0) - 2.01).abs() < 1e-12);
        // Cycle 1: moved 0.0005 in 1 ms = 0.5/s, error 0.5: 2·0.5 + 0.01 + 0.005 = 1.015.
        assert!((loops.demand(1.0, 0.0005) - 1.015).abs() < 1e-12);
    }

    #[test]
    fn the_position_loop_adds_its_set_points_rate_as_feed_forward() {
        let mut loops = DriveLoops::new(SetPoint::Position, tuning(), 0.001);
        // Cycle 0: target 0.01 at position 0: velocity target 5·0.01 = 0.05, no feed-forward;
        // demand 2·0.05 + 10·0.001·0.05 = 0.1005.
        assert!((loops.demand(0.01, 0.0) - 0.1005).abs() < 1e-12);
        // Cycle 1: the target moved 0.001 (1/s of feed-forward), position still 0:
        // velocity target 1 + 5·0.011 = 1.055; integral 0.0005 + 0.01055.
        let expected = 2.0 * 1.055 + 0.0005 + 0.01055;
        assert!((loops.demand(0.011, 0.0) - expected).abs() < 1e-12);
    }

    #[test]
    fn the_demand_is_limited_and_its_integral_does_not_wind_up() {
        let mut loops = DriveLoops::new(SetPoint::Velocity, tuning(), 0.001);
        for _ in 0..1000 {
            assert_eq!(loops.demand(1000.0, 0.0), 100.0);
        }
        // Held at its limit, the integral stayed where it was before the first cycle.
        assert_eq!(loops.integral, 0.0);
        loops.reset();
        assert!((loops.demand(1.0, 0.0) - 2.01).abs() < 1e-12);
    }

    /// On the EMPS axis (its declared model: 95.1 kg, 35.2 N/V, viscous and Coulomb friction),
    /// the default tuning holds a constant velocity set point to within the encoder's
    /// resolution and follows a position ramp with a bounded error.
    #[test]
    fn the_default_tuning_moves_the_emps_axis_as_set() {
        let rig = RigConfig::Emps(Default::default());
        let tuning = ServoTuning::for_rig(&rig).unwrap();
        let dt = 0.001;
        let layout = hil_contract::Layout::new(Vec::<String>::new());
        for (set_point, target) in [
            (SetPoint::Velocity, (|_: f64| 0.05) as fn(f64) -> f64),
            (SetPoint::Position, |t: f64| 0.05 * t),
        ] {
            let mut plant = crate::build(&rig, &layout, dt, 1).unwrap();
            let mut loops = DriveLoops::new(set_point, tuning, dt);
            let mut y = [0.0];
            let mut positions = Vec::new();
            for k in 0..2000 {
                plant.measure(k, &mut y);
                positions.push(y[0]);
                let u = loops.demand(target(k as f64 * dt), y[0]);
                plant.advance(&[u], &[]);
            }
            let speed = (positions[1999] - positions[1499]) / (500.0 * dt);
            assert!((speed - 0.05).abs() < 1e-3, "{set_point:?}: {speed} m/s");
            if set_point == SetPoint::Position {
                let error = (target(1999.0 * dt) - positions[1999]).abs();
                assert!(error < 1e-4, "ramp error {error} m");
            }
        }
    }
}
