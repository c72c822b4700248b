"""A controller of the user's in Python: the EMPS benchmark's cascade (a proportional position
loop around a proportional velocity loop, the velocity from a two-tap filter of the encoder, a
one-sample computation delay, +-10 V), joining the loop through the `hil` package. In lockstep
its commands equal the built-in cascade's bit for bit: Python's floats are IEEE doubles, and the
arithmetic is the same, in the same order."""

import sys

import hil

KP_1_S = 160.18
KV_V_S_M = 243.45
SATURATION_V = 10.0


class Cascade:
    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.previous_position_m: float | None = None
        self.previous_filtered_m = 0.0
        self.pending_v = 0.0  # computed at the last tick, applied at this one

    def update(self, position_m: float, reference_m: float) -> list[float]:
        """Command k: the applied voltage, then what the loop records beside it."""
        started = self.previous_position_m is not None
        previous = self.previous_position_m if started else position_m
        filtered = 0.5 * position_m + 0.5 * previous
        previous_filtered = self.previous_filtered_m if started else filtered
        velocity = (filtered - previous_filtered) / self.dt_s
        error = reference_m - position_m
        nu = KV_V_S_M * (KP_1_S * error - velocity)
        applied = min(max(self.pending_v, -SATURATION_V), SATURATION_V)
        self.pending_v = nu
        self.previous_position_m = position_m
        self.previous_filtered_m = filtered
        return [applied, nu, velocity, error]


def main() -> int:
    with hil.Controller() as ctrl:
        position = ctrl.info.sensor_index("position_m")
        wanted = ctrl.info.reference_index("position_m")
        if position is None or wanted is None:
            print(f"cascade.py: rig {ctrl.info.rig} has no position_m", file=sys.stderr)
            return 1
        cascade = Cascade(ctrl.info.dt_s)
        for tick in ctrl.ticks():
            ctrl.send(tick.k, cascade.update(tick.sensor[position], tick.reference[wanted]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
