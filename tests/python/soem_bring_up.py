"""An independent EtherCAT master (SOEM, through pysoem) against a SubDevice on IFACE: finds it,
reads its identity and standard objects by SDO, reads an object it does not have (which must
come back as an SDO abort), maps its process data, and brings it to OP while exchanging process
data every millisecond, as SOEM's own examples do. Prints one JSON object with what it saw;
exits 1 (with the reason on stderr) when SOEM cannot do one of these.

usage: soem_bring_up.py IFACE
"""

import json
import struct
import sys
import threading
import time

import pysoem


def statusword(drive) -> int:
    return struct.unpack("<H", bytes(drive.input[0:2]))[0]


def walk_to_operation_enabled(drive) -> dict:
    """CiA 402 through the process image alone (controlword 0x6040 and target torque 0x6071
    out; statusword 0x6041, error code 0x603F, position actual 0x6064 in), while the cycle
    thread sends it every millisecond: shutdown, switch on, enable operation, a torque for
    0.3 s, shutdown. What the statusword said at each step, and the position before and after.
    """
    steps = []
    for word, want in [(0x0006, 0x21), (0x0007, 0x23), (0x000F, 0x27)]:
        drive.output = struct.pack("<Hh", word, 0)
        deadline = time.monotonic() + 1.0
        while statusword(drive) & 0x6F != want and time.monotonic() < deadline:
            time.sleep(0.002)
        steps.append(statusword(drive))
    before = struct.unpack("<i", bytes(drive.input[4:8]))[0]
    drive.output = struct.pack("<Hh", 0x000F, 3000)
    time.sleep(0.3)
    after = struct.unpack("<i", bytes(drive.input[4:8]))[0]
    drive.output = struct.pack("<Hh", 0x0006, 0)
    time.sleep(0.01)
    return {"statuswords": steps, "position_counts": [before, after]}


def main() -> int:
    iface = sys.argv[1]
    master = pysoem.Master()
    master.open(iface)
    seen: dict = {}
    try:
        found = master.config_init()
        seen["subdevices"] = found
        if found != 1:
            print(f"soem_bring_up: {found} SubDevices on {iface}, expected 1", file=sys.stderr)
            return 1
        drive = master.slaves[0]
        seen["name"] = drive.name
        seen["sii_identity"] = [drive.man, drive.id, drive.rev]
        u32 = lambda index, sub: struct.unpack("<I", drive.sdo_read(index, sub, 4))[0]
        seen["identity"] = [u32(0x1018, sub) for sub in (1, 2, 3, 4)]
        seen["device_type"] = u32(0x1000, 0)
        seen["supported_modes"] = u32(0x6502, 0)
        seen["error_register"] = drive.sdo_read(0x1001, 0, 1)[0]
        try:
            drive.sdo_read(0x2FFF, 0)
            seen["missing_object"] = "answered"
        except pysoem.SdoError as e:
            seen["missing_object"] = {"abort_code": e.abort_code, "index": e.index}
        # The dictionary as SOEM reads it by SDO Information (list, object and entry
        # descriptions), without any file.
        text = lambda n: n.decode(errors="replace") if isinstance(n, bytes) else str(n)
        try:
            seen["dictionary"] = {
                f"{o.index:#06x}": {
                    "name": text(o.name),
                    "object_code": o.object_code,
                    # A VAR's type, length and access are the object's own.
                    "data_type": getattr(o, "data_type", None),
                    "bits": getattr(o, "bit_length", None),
                    "access": getattr(o, "obj_access", None),
                    "entries": [
                        {"name": text(e.name), "data_type": e.data_type,
                         "bits": e.bit_length, "access": e.obj_access}
                        for e in o.entries
                    ],
                }
                for o in drive.od
            }
        except pysoem.SdoInfoError as e:
            seen["dictionary"] = f"SdoInfoError: {e}"
        seen["io_bytes"] = master.config_map()
        seen["outputs"] = len(drive.output)
        seen["inputs"] = len(drive.input)
        seen["safe_op"] = master.state_check(pysoem.SAFEOP_STATE, 50_000) == pysoem.SAFEOP_STATE
        cycling = True
        # Working counters before OP (the drive takes no outputs yet: inputs only) and in OP.
        counts = {"cycles": 0, "wkc": set(), "wkc_before_op": set(), "in_op": False}

        def exchange() -> None:
            while cycling:
                master.send_processdata()
                wkc = master.receive_processdata(2_000)
                counts["wkc" if counts["in_op"] else "wkc_before_op"].add(wkc)
                counts["cycles"] += 1
                time.sleep(0.001)

        cycle = threading.Thread(target=exchange)
        cycle.start()
        try:
            master.state = pysoem.OP_STATE
            master.write_state()
            for _ in range(40):
                if master.state_check(pysoem.OP_STATE, 50_000) == pysoem.OP_STATE:
                    break
            seen["op"] = master.read_state() == pysoem.OP_STATE
            seen["al_status_code"] = drive.al_status
            # From the next exchange on, every one is in OP.
            time.sleep(0.01)
            counts["in_op"] = True
            # A second in OP: the drive's watchdog sees process data every millisecond.
            time.sleep(1.0)
            seen["still_op"] = master.read_state() == pysoem.OP_STATE
            seen["statusword"] = struct.unpack("<H", bytes(drive.input[0:2]))[0]
            seen["cia402"] = walk_to_operation_enabled(drive)
        finally:
            cycling = False
            cycle.join()
        seen["cycles"] = counts["cycles"]
        seen["expected_wkc"] = master.expected_wkc
        seen["working_counters"] = sorted(counts["wkc"])
        seen["working_counters_before_op"] = sorted(counts["wkc_before_op"])
        master.state = pysoem.INIT_STATE
        master.write_state()
        seen["init"] = master.state_check(pysoem.INIT_STATE, 50_000) == pysoem.INIT_STATE
    except Exception as e:  # one line naming what SOEM could not do
        print(f"soem_bring_up: {type(e).__name__}: {e} (after {json.dumps(seen)})", file=sys.stderr)
        return 1
    finally:
        master.close()
    print(json.dumps(seen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
