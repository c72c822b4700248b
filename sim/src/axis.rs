//! The EMPS axis with its declared friction and the effects of `[[rig.effects]]`, integrated in
//! sub-steps: what an `emps` rig with effects runs, and what identification simulates its
//! models with. The effects' forces are their definitions in `hil_rig::effects`.

use hil_rig::effects::{
    CONTACT_DAMPING, Coupling, Effect, Load, MAX_LOADS, Point, bouc_wen_advance, bristle, sign0,
};
use hil_rig::emps::EmpsRig;
use hil_rig::learned::{MAX_HISTORY_ELEMENTS, advance_history, history_force};

/// The axis with its declared friction and effects, integrated in sub-steps: what a rig with
/// `[[rig.effects]]` runs, and what identification simulates its models with.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The whole moving mass M [kg].
    pub mass_kg: f64,
    pub viscous_n_s_m: f64,
    pub coulomb_n: f64,
    pub offset_n: f64,
    pub effects: Vec<Effect>,
}

/// The state of an [`Axis`]: the measured side, and what the dynamic effects carry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisState {
    pub position_m: f64,
    pub velocity_m_s: f64,
    /// The loads of the `compliance` and `backlash` effects, in their order.
    loads: [Load; MAX_LOADS],
    /// The normalised bristle deflection (−1…1 while sliding).
    bristle: f64,
    /// The normalised deflections of the position history's elasto-slide elements, in the
    /// order of the effects and their knots.
    deflections: [f64; MAX_HISTORY_ELEMENTS],
    /// The Bouc–Wen hysteresis's displacement w [m] (its force is α·w).
    hysteretic_m: f64,
    /// Time since the start [s]: effects that drift or recur in time read it.
    time_s: f64,
    /// The last sub-step's acceleration, where an implicit step starts.
    acceleration_m_s2: f64,
}

impl AxisState {
    pub fn at_rest(position_m: f64) -> AxisState {
        AxisState {
            position_m,
            loads: [Load::at_rest(position_m, 0.0); MAX_LOADS],
            ..AxisState::default()
        }
    }
}

/// Sub-steps per sample of the effects' integration.
const SUBSTEPS: usize = 20;

impl Axis {
    /// The axis an `emps` rig describes, with its effects.
    pub fn of_emps(rig: &EmpsRig) -> Axis {
        let n = &rig.nominal;
        Axis {
            mass_kg: n.mass_kg,
            viscous_n_s_m: n.viscous_n_s_m,
            coulomb_n: n.coulomb_n,
            offset_n: n.offset_n,
            effects: rig.simulated.effects.clone(),
        }
    }

    /// The friction of the declared terms and the pointwise effects at `x`, including the
    /// Coulomb part not carried by bristles.
    fn pointwise_force(&self, x: Point) -> f64 {
        let v = x.qd;
        let bristles = self.lugre().map_or(0.0, |(level, _, _)| level);
        let effects: f64 = self.effects.iter().map(|e| e.pointwise_force(x)).sum();
        // Within the estimate's tolerance bristles may carry a little more than the level.
        let sliding = (self.coulomb_n - bristles).max(0.0);
        self.viscous_n_s_m * v + sliding * sign0(v) + self.offset_n + effects
    }

    /// The LuGre effect's bristle level, damping and pre-sliding distance (one at most).
    fn lugre(&self) -> Option<(f64, f64, f64)> {
        self.effects.iter().find_map(|e| match *e {
            Effect::Lugre {
                bristle_coulomb_n,
                bristle_damping_n_s_m,
                presliding_m,
            } => Some((bristle_coulomb_n, bristle_damping_n_s_m, presliding_m)),
            _ => None,
        })
    }

    /// The Bouc–Wen hysteresis's α, βγ and βδ (one at most).
    fn bouc_wen(&self) -> Option<(f64, f64, f64)> {
        self.effects.iter().find_map(|e| match *e {
            Effect::BoucWen {
                hysteresis_stiffness_n_m,
                beta_gamma_per_m,
                beta_delta_per_m,
            } => Some((hysteresis_stiffness_n_m, beta_gamma_per_m, beta_delta_per_m)),
            _ => None,
        })
    }

    /// The elasto-slide elements of the position's history: their elastic ranges and slip
    /// forces, and how many (the rig's validation keeps them to [`MAX_HISTORY_ELEMENTS`]).
    fn history(
        &self,
    ) -> (
        [f64; MAX_HISTORY_ELEMENTS],
        [f64; MAX_HISTORY_ELEMENTS],
        usize,
    ) {
        let mut ranges = [1.0; MAX_HISTORY_ELEMENTS];
        let mut forces = [0.0; MAX_HISTORY_ELEMENTS];
        let mut count = 0;
        let elements = self.effects.iter().flat_map(Effect::history_elements);
        for (i, (range_m, force_n)) in elements.take(MAX_HISTORY_ELEMENTS).enumerate() {
            (ranges[i], forces[i], count) = (range_m, force_n, i + 1);
        }
        (ranges, forces, count)
    }

    /// The couplings of the loads, with their masses (the rig's validation keeps them to
    /// [`MAX_LOADS`]).
    fn couplings(&self) -> impl Iterator<Item = (f64, Coupling)> + '_ {
        self.effects
            .iter()
            .filter_map(|e| match *e {
                Effect::Compliance {
                    load_mass_kg,
                    frequency_hz,
                    damping_ratio,
                } => Some((
                    load_mass_kg,
                    Coupling {
                        w: std::f64::consts::TAU * frequency_hz,
                        zeta: damping_ratio,
                        gap_m: 0.0,
                    },
                )),
                Effect::Backlash {
                    load_mass_kg,
                    gap_m,
                    contact_frequency_hz,
                } => Some((
                    load_mass_kg,
                    Coupling {
                        w: std::f64::consts::TAU * contact_frequency_hz,
                        zeta: CONTACT_DAMPING,
                        gap_m,
                    },
                )),
                _ => None,
            })
            .take(MAX_LOADS)
    }

    /// One sample of `dt_s` with the drive force and the external load held; at standstill the
    /// axis sticks while the other forces stay between the friction of the two directions.
    pub fn step(&self, x: &mut AxisState, drive_n: f64, load_n: f64, dt_s: f64) {
        let mut couplings = [(
            0.0,
            Coupling {
                w: 0.0,
                zeta: 0.0,
                gap_m: 0.0,
            },
        ); MAX_LOADS];
        let mut loads = 0;
        for (slot, coupling) in couplings.iter_mut().zip(self.couplings()) {
            *slot = coupling;
            loads += 1;
        }
        let couplings = &couplings[..loads];
        let fastest = couplings.iter().fold(0.0_f64, |m, (_, c)| m.max(c.w));
        // The coupling's force is taken from the load's state at the start of a sub-step, a
        // first-order error: resonances get ten times finer sub-steps than the regressors
        // need (at 12 Hz and 1 kHz, 25 sub-steps left a tenth of the load's force unexplained).
        let sub = SUBSTEPS
            .max((fastest * dt_s / 3e-4).ceil() as usize)
            .min(5000);
        let h = dt_s / sub as f64;
        let motor_mass = self.mass_kg - couplings.iter().map(|(m, _)| m).sum::<f64>();
        let lugre = self.lugre();
        let (ranges, slip_forces, elements) = self.history();
        let bouc_wen = self.bouc_wen();
        let (ranges, slip_forces) = (&ranges[..elements], &slip_forces[..elements]);
        let start_s = x.time_s;
        // A learned force of the acceleration (a mass that changes) makes the motion implicit:
        // solved by a few fixed-point steps from the last sub-step's acceleration.
        let implicit = self.effects.iter().any(Effect::reads_acceleration);
        for i in 0..sub {
            let (q, v) = (x.position_m, x.velocity_m_s);
            let t = start_s + i as f64 * h;
            // Forces on the measured side from the effects' own state.
            let mut other: f64 = couplings
                .iter()
                .zip(&x.loads)
                .map(|((m, c), load)| m * load.acceleration(c, q, v))
                .sum();
            if let Some((level, damping, _)) = lugre {
                other += level * x.bristle + damping * (v - v.abs() * x.bristle);
            }
            other += history_force(slip_forces, &x.deflections[..elements]);
            if let Some((alpha, _, _)) = bouc_wen {
                other += alpha * x.hysteretic_m;
            }
            let net = drive_n + load_n - other;
            let at = |qd: f64, qdd: f64| Point {
                q,
                qd,
                qdd,
                load: load_n,
                t,
                input: drive_n,
            };
            if v == 0.0 {
                let up = self.pointwise_force(at(f64::MIN_POSITIVE, 0.0));
                let down = self.pointwise_force(at(-f64::MIN_POSITIVE, 0.0));
                if net > up {
                    x.velocity_m_s = h * (net - up) / motor_mass;
                } else if net < down {
                    x.velocity_m_s = h * (net - down) / motor_mass;
                }
                x.acceleration_m_s2 = x.velocity_m_s / h;
            } else {
                let mut push = net - self.pointwise_force(at(v, x.acceleration_m_s2));
                if implicit {
                    for _ in 0..3 {
                        push = net - self.pointwise_force(at(v, push / motor_mass));
                    }
                }
                x.acceleration_m_s2 = push / motor_mass;
                let next = v + h * push / motor_mass;
                // A reversal stops the axis where friction has a static level to hold it by
                // (it breaks away from standstill above); without one (an oscillator, a damper
                // alone) it passes through, so that the motion stays a smooth function of the
                // coefficients, as a refinement by simulation error needs.
                let holds = || {
                    let up = self.pointwise_force(at(f64::MIN_POSITIVE, 0.0));
                    let down = self.pointwise_force(at(-f64::MIN_POSITIVE, 0.0));
                    up - down > 1e-9 * (1.0 + net.abs())
                };
                x.velocity_m_s = if next * v < 0.0 && holds() { 0.0 } else { next };
            }
            x.position_m += x.velocity_m_s * h;
            advance_history(ranges, &mut x.deflections[..elements], x.velocity_m_s * h);
            if let Some((_, beta_gamma, beta_delta)) = bouc_wen {
                x.hysteretic_m =
                    bouc_wen_advance(x.hysteretic_m, x.velocity_m_s * h, beta_gamma, beta_delta);
            }
            let (q, v_after) = (x.position_m, x.velocity_m_s);
            for ((_, c), load) in couplings.iter().zip(x.loads.iter_mut()) {
                load.advance(c, q, v_after, h);
            }
            if let Some((_, _, presliding_m)) = lugre {
                x.bristle = bristle(x.bristle, 0.5 * (v + v_after), h, presliding_m);
            }
        }
        x.time_s = start_s + dt_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_rig::effects::EffectKind;

    fn axis(effects: Vec<Effect>) -> Axis {
        Axis {
            mass_kg: 95.0,
            viscous_n_s_m: 200.0,
            coulomb_n: 20.0,
            offset_n: -3.0,
            effects,
        }
    }

    /// The drive force an axis needs along a smooth trajectory, measured by simulating it
    /// under a force that makes it follow: compares an effect's regressors with its
    /// simulation by inverse dynamics on the simulated motion.
    fn equation_error(effect: Effect, shape: &[f64]) -> (f64, f64) {
        let a = axis(vec![effect.clone()]);
        let dt = 1e-3;
        let n = 6000;
        let mut x = AxisState::at_rest(0.0);
        let (mut q, mut qd, mut force) = (Vec::new(), Vec::new(), Vec::new());
        let mut previous = 0.0;
        for k in 0..n {
            let t = k as f64 * dt;
            let reference = 0.02 * (std::f64::consts::TAU * 0.7 * t).sin();
            let speed = (x.position_m - previous) / dt;
            previous = x.position_m;
            let f = 4000.0 * (reference - x.position_m) * 40.0 - 1500.0 * speed;
            q.push(x.position_m);
            qd.push(x.velocity_m_s);
            force.push(f);
            a.step(&mut x, f, 0.0, dt);
        }
        // Velocity and acceleration at the sample instants, from the exact motion.
        let mut acc = vec![0.0; n];
        for k in 1..n - 1 {
            acc[k] = (q[k + 1] - 2.0 * q[k] + q[k - 1]) / (dt * dt);
        }
        let (columns, coefficients) = if let Effect::Learned { knots, values, .. } = &effect {
            (hil_rig::learned::history_columns(knots, &q), values.clone())
        } else {
            dynamic(&effect, shape, (&q, &qd, &acc), dt)
        };
        let (mut with, mut without) = (0.0, 0.0);
        for k in 100..n - 3 {
            // Standstill, where friction is static, is not what the regressors describe.
            if (k - 3..k + 3).any(|i| qd[i].abs() < 2e-3) {
                continue;
            }
            // Force held over [k, k+1): what central differences at k see is its mean with k−1.
            let applied = 0.5 * (force[k] + force[k - 1]);
            let declared = 95.0 * acc[k] + 200.0 * qd[k] + 20.0 * qd[k].signum() - 3.0;
            let extra: f64 = columns
                .iter()
                .zip(&coefficients)
                .map(|(c, t)| c[k] * t)
                .sum();
            without += (applied - declared).powi(2);
            with += (applied - declared - extra).powi(2);
        }
        (with.sqrt(), without.sqrt())
    }

    /// A library effect's dynamic regressors on the motion, and its coefficients.
    fn dynamic(
        effect: &Effect,
        shape: &[f64],
        (q, qd, acc): (&[f64], &[f64], &[f64]),
        dt: f64,
    ) -> (Vec<Vec<f64>>, Vec<f64>) {
        let kind = effect.kind().unwrap();
        let names = kind.coefficients();
        let columns = kind.dynamic_columns(shape, q, qd, acc, dt).unwrap();
        let coefficients: Vec<f64> = match *effect {
            Effect::Compliance { load_mass_kg, .. } | Effect::Backlash { load_mass_kg, .. } => {
                vec![load_mass_kg]
            }
            Effect::Lugre {
                bristle_coulomb_n,
                bristle_damping_n_s_m,
                ..
            } => vec![bristle_coulomb_n, bristle_damping_n_s_m],
            Effect::BoucWen {
                hysteresis_stiffness_n_m,
                ..
            } => vec![hysteresis_stiffness_n_m],
            _ => unreachable!(),
        };
        assert_eq!(names.len(), coefficients.len());
        (columns, coefficients)
    }

    #[test]
    fn dynamic_regressors_explain_what_the_simulation_of_the_effect_adds() {
        for (effect, shape) in [
            (
                Effect::Compliance {
                    load_mass_kg: 30.0,
                    frequency_hz: 12.0,
                    damping_ratio: 0.05,
                },
                vec![12.0, 0.05],
            ),
            (
                Effect::Lugre {
                    bristle_coulomb_n: 20.0,
                    bristle_damping_n_s_m: 300.0,
                    presliding_m: 2e-4,
                },
                vec![2e-4],
            ),
            (
                Effect::Backlash {
                    load_mass_kg: 30.0,
                    gap_m: 5e-4,
                    contact_frequency_hz: 30.0,
                },
                vec![5e-4, 30.0],
            ),
            (
                Effect::BoucWen {
                    hysteresis_stiffness_n_m: 5e3,
                    beta_gamma_per_m: 80.0,
                    beta_delta_per_m: -30.0,
                },
                vec![80.0, -30.0],
            ),
            (
                Effect::Learned {
                    variable: hil_rig::learned::Variable::PositionHistory,
                    times: hil_rig::learned::Multiplier::One,
                    knots: vec![5e-4, 2e-3, 6e-3],
                    values: vec![15.0, -10.0, 40.0],
                },
                vec![],
            ),
        ] {
            let (with, without) = equation_error(effect.clone(), &shape);
            assert!(with < 0.1 * without, "{effect:?}: {with} vs {without}");
        }
    }

    /// Without effects the sub-stepped axis is the rig's exact piecewise solution, within the
    /// sub-steps' error.
    #[test]
    fn without_effects_the_axis_follows_the_exact_solution() {
        let rig = EmpsRig::default();
        let p = &rig.nominal;
        let a = Axis::of_emps(&rig);
        let mut exact = crate::emps::EmpsState {
            position_m: 0.0,
            velocity_m_s: 0.0,
        };
        let mut x = AxisState::at_rest(0.0);
        for k in 0..3000 {
            // Moves both ways, stops and sticks in between.
            let u = 2.0 * (std::f64::consts::TAU * k as f64 / 1000.0).sin();
            exact = crate::emps::step(p, &exact, u, 1e-3);
            a.step(&mut x, p.drive_gain_n_v * u, 0.0, 1e-3);
        }
        // 20 Euler sub-steps per millisecond: a few micrometres over 35 mm and three
        // reversals.
        assert!(
            (x.position_m - exact.position_m).abs() < 1e-5,
            "{x:?} vs {exact:?}"
        );
        assert!(
            (x.velocity_m_s - exact.velocity_m_s).abs() < 1e-5,
            "{x:?} vs {exact:?}"
        );
    }

    /// A learned mass over time (a payload of 20 kg put on at 1 s) is solved for, not lagged:
    /// under a constant force in free flight (no friction), the acceleration is F/M before and
    /// F/(M + 20) after; a learned input table takes its share of the drive's force.
    #[test]
    fn learned_tables_of_acceleration_and_input_act_as_simulated() {
        use hil_rig::learned::{Multiplier, Variable};
        let free = |effects| Axis {
            mass_kg: 100.0,
            viscous_n_s_m: 0.0,
            coulomb_n: 0.0,
            offset_n: 0.0,
            effects,
        };
        let payload = free(vec![Effect::Learned {
            variable: Variable::Time,
            times: Multiplier::Acceleration,
            knots: vec![0.999, 1.001],
            values: vec![0.0, 20.0],
        }]);
        let mut x = AxisState::at_rest(0.0);
        let speed_at = |x: &mut AxisState, seconds: f64| {
            let v0 = x.velocity_m_s;
            for _ in 0..(seconds * 1e3).round() as usize {
                payload.step(x, 600.0, 0.0, 1e-3);
            }
            (x.velocity_m_s - v0) / seconds
        };
        assert!((speed_at(&mut x, 0.5) - 6.0).abs() < 1e-9);
        speed_at(&mut x, 1.0);
        assert!((speed_at(&mut x, 0.5) - 5.0).abs() < 1e-9);
        // The gain falls by a fifth above 500 N: 600 N act as 580.
        let sag = free(vec![Effect::Learned {
            variable: Variable::Input,
            times: Multiplier::One,
            knots: vec![500.0, 600.0],
            values: vec![0.0, 20.0],
        }]);
        let mut x = AxisState::at_rest(0.0);
        sag.step(&mut x, 600.0, 0.0, 1e-3);
        sag.step(&mut x, 600.0, 0.0, 1e-3);
        assert!((x.velocity_m_s / 2e-3 - 5.8).abs() < 1e-9, "{x:?}");
    }

    #[test]
    fn pointwise_effects_add_their_regressors_times_coefficients() {
        let ripple = Effect::PositionRipple {
            sin_n: 2.0,
            cos_n: -1.0,
            period_m: 2.5e-3,
            harmonics: Vec::new(),
        };
        let a = axis(vec![ripple]);
        let q = 0.3e-3;
        let phase = std::f64::consts::TAU * q / 2.5e-3;
        let f = a.pointwise_force(Point {
            q,
            qd: 0.1,
            ..Point::default()
        });
        let expected = 200.0 * 0.1 + 20.0 - 3.0 + 2.0 * phase.sin() - phase.cos();
        assert!((f - expected).abs() < 1e-12);
        let round_trip = EffectKind::PositionRipple.effect(&[2.5e-3], &[2.0, -1.0]);
        assert_eq!(round_trip.as_ref(), a.effects.first());
    }

    #[test]
    fn the_gap_is_crossed_with_the_motor_mass_alone() {
        let a = axis(vec![Effect::Backlash {
            load_mass_kg: 60.0,
            gap_m: 1e-3,
            contact_frequency_hz: 50.0,
        }]);
        let mut x = AxisState::at_rest(0.0);
        // Free in the gap: only 35 kg accelerate, until the gap's half is crossed.
        a.step(&mut x, 100.0, 0.0, 1e-3);
        let free = x.velocity_m_s;
        let expected = (100.0 - 20.0 + 3.0) / 35.0 * 1e-3;
        assert!(
            (free - expected).abs() < 0.02 * expected,
            "{free} vs {expected}"
        );
        // Once the gap is closed the load is dragged along: the whole mass moves.
        for _ in 0..4000 {
            a.step(&mut x, 100.0, 0.0, 1e-3);
        }
        let steady = (100.0 - 20.0 + 3.0) / 200.0;
        assert!((x.velocity_m_s - steady).abs() < 0.01 * steady, "{x:?}");
        assert!((x.loads[0].v - steady).abs() < 0.01 * steady, "{x:?}");
    }
}
