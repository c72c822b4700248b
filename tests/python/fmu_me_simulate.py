"""FMPy's simulation of a model-exchange FMU, as JSON: its validation, then `simulate_fmu`
with SUNDIALS' CVode at a given relative tolerance (state events located by its root
finding), a constant input, parameters set at start; the outputs at every output interval.
The reference the tests compare hil's integration of the same FMU with."""

import contextlib
import json
import sys

import numpy as np
import fmpy
from fmpy.validation import validate_fmu


def main() -> int:
    path, input_name, value = sys.argv[1], sys.argv[2], float(sys.argv[3])
    interval, stop, tolerance = float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
    outputs = sys.argv[7].split(",")
    start_values = {}
    for assignment in sys.argv[8:]:
        name, v = assignment.split("=")
        start_values[name] = float(v)
    problems = validate_fmu(path)
    signal = np.array([(0.0, value), (stop, value)], dtype=[("time", np.float64), (input_name, np.float64)])
    with contextlib.redirect_stdout(sys.stderr):
        result = fmpy.simulate_fmu(
            path,
            fmi_type="ModelExchange",
            solver="CVode",
            relative_tolerance=tolerance,
            stop_time=stop,
            output_interval=interval,
            start_values=start_values,
            input=signal,
            output=outputs,
        )
    print(json.dumps({
        "problems": [str(p) for p in problems],
        "time": [float(t) for t in result["time"]],
        **{name: [float(x) for x in result[name]] for name in outputs},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
