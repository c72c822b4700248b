"""What FMPy (the reference FMU simulator) reads of an FMU's model description, as JSON: the
independent reading the tests compare hil's with."""

import json
import sys

from fmpy import read_model_description


def main() -> int:
    d = read_model_description(sys.argv[1], validate=True)
    cs = d.coSimulation
    print(json.dumps({
        "fmi_version": d.fmiVersion,
        "model_name": d.modelName,
        "guid": d.guid,
        "co_simulation": cs.modelIdentifier if cs is not None else None,
        "variables": [
            {
                "name": v.name,
                "value_reference": v.valueReference,
                "causality": v.causality,
                "variability": v.variability,
                "type": v.type,
                "start": v.start,
            }
            for v in d.modelVariables
        ],
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
