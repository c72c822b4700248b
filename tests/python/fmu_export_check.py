"""FMPy on an FMU that `hil export-fmu` wrote, as JSON: what `fmpy.validation.validate_fmu`
finds, the model description read with FMPy's schema validation (version, variables with
causality and start), and `simulate_fmu` with the inputs of a CSV (a `time` column, then one
column per input), the outputs at every communication point of the given interval. The
reference the tests compare the rig's plant in hil's own process with."""

import contextlib
import json
import sys

import numpy as np
import fmpy
from fmpy.validation import validate_fmu


def main() -> int:
    path, inputs_csv, interval, stop = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    outputs = sys.argv[5].split(",")
    problems = validate_fmu(path)
    description = fmpy.read_model_description(path, validate=True)
    signal = np.genfromtxt(inputs_csv, delimiter=",", names=True, dtype=np.float64)
    # FMPy prints its warnings; stdout is this script's JSON.
    with contextlib.redirect_stdout(sys.stderr):
        result = fmpy.simulate_fmu(
            path,
            stop_time=stop,
            output_interval=interval,
            input=signal,
            output=outputs,
        )
    print(json.dumps({
        "problems": [str(p) for p in problems],
        "fmi_version": description.fmiVersion,
        "co_simulation": description.coSimulation is not None,
        "variables": {
            v.name: {"causality": v.causality, "type": v.type, "start": v.start}
            for v in description.modelVariables
        },
        "time": [float(t) for t in result["time"]],
        **{name: [float(x) for x in result[name]] for name in outputs},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
