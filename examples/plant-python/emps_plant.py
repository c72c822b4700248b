"""A plant model of the user's in Python: the EMPS axis (a DC motor and ball screw moving a
carriage, seen from the load side), M q'' = g*u - Fv*q' - Fc*sign(q') - offset, solved exactly
between ticks as the drive force is constant over one, with stiction at zero speed, and read by
an incremental encoder. It stands in the plant's place through the `hil` package, and is the
loop's clock master: the loop calls measure(k) for sensor k, then advance(k, command, reference)
over [t_k, t_k+1).

Its parameters are the rig's (`[rig]` of the loop file, `info.rig_parameter`). In lockstep the
loop equals the built-in EMPS plant's bit for bit: Python's floats are IEEE doubles, math's
exp, expm1 and log are the C library's, and the arithmetic is the same, in the same order."""

import math
import sys

import hil


def round_half_away(x: float) -> float:
    """x to the nearest integer, halves away from zero (as C's round; Python's round() rounds
    halves to even)."""
    a = abs(x)
    r = float(math.floor(a))
    if a - r >= 0.5:
        r += 1.0
    return math.copysign(r, x)


class Emps:
    def __init__(self, info: hil.LoopInfo) -> None:
        def nominal(name: str) -> float:
            value = info.rig_parameter(name)
            if value is None:
                raise ValueError(f"the rig has no {name}: this model is the EMPS axis")
            return value

        effects = any(p.startswith("effects.") for p in info.rig_parameters)
        if (info.rig_parameter("input_delay_samples") or 0) != 0 or effects:
            raise ValueError("this model has no input delay and no effects beside its friction")
        self.mass = nominal("mass_kg")
        self.viscous = nominal("viscous_n_s_m")
        self.coulomb = nominal("coulomb_n")
        self.offset = nominal("offset_n")
        self.gain = nominal("drive_gain_n_v")
        self.encoder_step = nominal("encoder_step_m")
        self.dt = info.dt_s
        self.q = nominal("initial_position_m")
        self.v = 0.0
        # Disturbances the scenario may feed: a voltage on the drive input, a force on the
        # carriage.
        self.disturbance = info.reference_index("input_disturbance_v")
        self.load = info.reference_index("load_force_n")

    def measure(self, tick: int) -> tuple[float]:
        if self.encoder_step > 0.0:
            return (round_half_away(self.q / self.encoder_step) * self.encoder_step,)
        return (self.q,)

    def advance(self, tick: int, command: tuple[float, ...], reference: tuple[float, ...]) -> None:
        disturbance = reference[self.disturbance] if self.disturbance is not None else 0.0
        load = reference[self.load] if self.load is not None else 0.0
        u = command[0] + disturbance
        # The constant force offset and the load act inside the drive force.
        self.step(u + load / self.gain)

    def step(self, u: float) -> None:
        drive = self.gain * u - self.offset
        q, v = self.q, self.v
        remaining = self.dt
        # Each pass ends at the step's end or at a reversal of the velocity.
        for _ in range(4):
            if remaining <= 0.0:
                break
            if v != 0.0:
                direction = math.copysign(1.0, v)
            elif abs(drive) > self.coulomb:
                direction = math.copysign(1.0, drive)
            else:
                break  # stuck: static friction balances the drive
            force = drive - self.coulomb * direction
            a = force / self.mass
            lam = self.viscous / self.mass
            stop = None
            if v != 0.0 and force * direction < 0.0:
                if lam == 0.0:
                    stop = -v / a
                else:
                    v_inf = a / lam
                    stop = math.log((v - v_inf) / -v_inf) / lam
            stopping = stop is not None and stop < remaining
            t = stop if stopping else remaining
            if lam == 0.0:
                dq, v_end = v * t + 0.5 * a * t * t, v + a * t
            else:
                v_inf = a / lam
                integral = -math.expm1(-lam * t) / lam
                decay = math.exp(-lam * t)
                dq, v_end = v_inf * t + (v - v_inf) * integral, v_inf + (v - v_inf) * decay
            q += dq
            if stopping:
                v = 0.0
                remaining -= t
            else:
                v = v_end
                remaining = 0.0
        self.q, self.v = q, v


def main() -> int:
    plant = hil.Plant()
    try:
        plant.run(Emps(plant.info))
    except hil.LoopError as e:
        print(f"emps_plant.py: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
