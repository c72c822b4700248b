"""A reference generator of the user's in Python: a linear chirp of the carriage's position,
from F0_HZ to F1_HZ over the loop's length, as a frequency response of the closed loop is
measured. It stands in the reference generator's place through the `hil` package: the loop
offers every tick ahead of the loop (by `[loop] reference_lookahead_s`), and the program
publishes the reference's position, velocity and acceleration for it. Its amplitude is a
parameter the loop file declares, which `hil set ref.amplitude_m=...` and `[[schedule]]` change
at a tick."""

import math
import sys

import hil

F0_HZ = 0.2
F1_HZ = 2.0


def chirp(amplitude: float, t: float, duration: float) -> list[float]:
    """Position, velocity and acceleration of the chirp at time t."""
    rate = (F1_HZ - F0_HZ) / duration  # Hz/s
    phase = 2.0 * math.pi * (F0_HZ * t + 0.5 * rate * t * t)
    omega = 2.0 * math.pi * (F0_HZ + rate * t)
    position = amplitude * math.sin(phase)
    velocity = amplitude * omega * math.cos(phase)
    acceleration = amplitude * (2.0 * math.pi * rate * math.cos(phase) - omega * omega * math.sin(phase))
    return [position, velocity, acceleration]


def main() -> int:
    try:
        with hil.Reference() as generator:
            info = generator.info
            duration = info.ticks * info.dt_s
            for tick in generator.ticks():
                amplitude = generator.parameter("amplitude_m")
                generator.send(tick.k, chirp(amplitude, tick.time_s, duration))
    except hil.LoopError as e:
        print(f"chirp.py: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
