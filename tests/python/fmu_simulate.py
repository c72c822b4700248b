"""FMPy's simulation of a co-simulation FMU, as JSON: a constant input, a fixed communication
step, parameters set at start; the outputs at every step. The reference the tests compare
hil's stepping of the same FMU with."""

import json
import sys

import numpy as np
from fmpy import simulate_fmu


def main() -> int:
    path, input_name, value, step, stop = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
    outputs = sys.argv[6].split(",")
    start_values = {}
    for assignment in sys.argv[7:]:
        name, v = assignment.split("=")
        start_values[name] = float(v)
    signal = np.array([(0.0, value), (stop, value)], dtype=[("time", np.float64), (input_name, np.float64)])
    result = simulate_fmu(
        path,
        fmi_type="CoSimulation",
        stop_time=stop,
        output_interval=step,
        start_values=start_values,
        input=signal,
        output=outputs,
    )
    print(json.dumps({
        "time": [float(t) for t in result["time"]],
        **{name: [float(x) for x in result[name]] for name in outputs},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
