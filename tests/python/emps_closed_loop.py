"""The EMPS benchmark's closed loop simulated independently of hil (numpy only), for the
figures tests/emps_reproduction.rs checks the product against: the published IDIM-LS
parameters, the benchmark's controller (2-tap position filter, ±10 V saturation), the Simulink
model's one-sample unit delay (or none, with --no-delay), pulses added after the saturation,
RK4 over 20 substeps of 1 ms with a sign() friction. Prints the force and position relative
errors against the record.

    python3 tests/python/emps_closed_loop.py tests/data/emps/emps_train.csv [--no-delay]
"""
import sys

import numpy as np

GTAU = 35.15065188248547  # N/V
KP, KV = 160.18, 243.45
M, FV, FC, OFFSET = 95.1089, 203.5034, 20.3935, -3.1648
DT, SUBSTEPS = 1e-3, 20


def columns(path: str) -> dict:
    rows = [line for line in open(path) if not line.startswith("#")]
    header = rows[0].strip().split(",")
    data = np.array([[float(c) for c in row.split(",")] for row in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(header)}


def simulate(record: dict, delay: bool):
    qg = record["qg_m"]
    n = len(qg)
    pulses = record.get("pulses_N", np.zeros(n))
    q = v = q_prev = qf_prev = u_prev = 0.0
    u_out, q_out = np.zeros(n), np.zeros(n)

    def accel(v: float, u: float) -> float:
        return (GTAU * u - FV * v - FC * np.sign(v) - OFFSET) / M

    for k in range(n):
        qf = 0.5 * q + 0.5 * q_prev
        v_est = (qf - qf_prev) / DT if k > 0 else 0.0
        qf_prev, q_prev = qf, q
        nu = min(10.0, max(-10.0, KP * KV * (qg[k] - q) - KV * v_est))
        u = u_prev if delay else nu
        u_prev = nu
        u_out[k], q_out[k] = u, q
        drive = u + pulses[k]
        h = DT / SUBSTEPS
        for _ in range(SUBSTEPS):
            k1q, k1v = v, accel(v, drive)
            k2q, k2v = v + h / 2 * k1v, accel(v + h / 2 * k1v, drive)
            k3q, k3v = v + h / 2 * k2v, accel(v + h / 2 * k2v, drive)
            k4q, k4v = v + h * k3v, accel(v + h * k3v, drive)
            q += h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return GTAU * (u_out + pulses), q_out


def relerr_pct(measured, simulated) -> float:
    return 100.0 * np.linalg.norm(measured - simulated) / np.linalg.norm(measured)


if __name__ == "__main__":
    record = columns(sys.argv[1])
    force, q = simulate(record, delay="--no-delay" not in sys.argv[2:])
    print(f"force relerr {relerr_pct(record['force_N'], force):.3f} %, "
          f"position relerr {relerr_pct(record['qm_m'], q):.5f} %")
