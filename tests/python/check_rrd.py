"""Reads a Rerun file with Rerun's own Python SDK (rerun-sdk of the version the bridge is built
with) and checks it: the file verifies with `rerun rrd verify`, every expected entity is there,
and each holds one scalar row per tick 0..N-1 on the `tick` timeline, also on `time`. Events
(parameter changes: a scalar on `parameters/<name>`, a line on `parameters/log`) are listed with
their ticks."""
import json
import subprocess
import sys

import rerun.experimental as rrx


def main(path: str, expected_ticks: int, entities: list[str], live: bool) -> int:
    # A file that Rerun's own server saved from a live stream has no footer: it cannot be
    # verified as a whole, and holds the recording without the bridge's blueprint store.
    if not live:
        verify = subprocess.run(["rerun", "rrd", "verify", path], capture_output=True, text=True)
        if verify.returncode != 0:
            print(f"rerun rrd verify failed:\n{verify.stdout}{verify.stderr}")
            return 1
    ticks: dict[str, list[int]] = {}
    timelines: dict[str, set[str]] = {}
    events: dict[str, list] = {}
    reader = rrx.RrdReader(path)
    if not live and not reader.blueprints():
        print("no blueprint in the file")
        return 1
    for chunk in reader.stream().to_chunks():
        if chunk.is_static:
            continue
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        if "tick" not in batch.schema.names:
            continue
        rows = batch.column("tick").to_pylist()
        if entity.startswith("parameters/"):
            column = "TextLog:text" if "TextLog:text" in batch.schema.names else "Scalars:scalars"
            values = batch.column(column).to_pylist()
            events.setdefault(entity, []).extend(
                [t, v[0] if isinstance(v, list) else v] for t, v in zip(rows, values))
            continue
        scalars = batch.column("Scalars:scalars").to_pylist()
        if any(len(s) != 1 for s in scalars):
            print(f"{entity}: a row without exactly one scalar")
            return 1
        ticks.setdefault(entity, []).extend(batch.column("tick").to_pylist())
        timelines.setdefault(entity, set()).update(chunk.timeline_names)
    failed = False
    for entity in entities:
        seen = sorted(ticks.get(entity, []))
        ok = seen == list(range(expected_ticks))
        missing_time = "time" not in timelines.get(entity, set())
        failed |= not ok or missing_time
        print(f"{entity}: {len(seen)} rows, {'complete' if ok else 'INCOMPLETE'}"
              f"{', NO time timeline' if missing_time else ''}")
    print(json.dumps({"entities": sorted(ticks), "events": events}))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]), sys.argv[3].split(","), "--live" in sys.argv[4:]))
