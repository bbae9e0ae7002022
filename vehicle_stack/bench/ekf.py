"""Benchmark: one EKF predict + speed update (Eqs. 4-6) against filterpy's EKF.

The paper's filter (x = [s, v], no extension states) on the paper-sim drive: the
accelerometer and wheel-speed samples are read from the log (batch decode), and each
step is ``predict(dt, a)`` then ``update_speed(v_m)``, for the stack's ``GradeMapEKF``
and for filterpy's ``ExtendedKalmanFilter`` with the same process model, Jacobians and
noise. Both run the whole sequence from the same start; the largest difference of state
and covariance is reported (target 1e-9). The stack's full filter (bias, scale and grade
error states: n = 5) is timed too.

Usage: ``python -m vehicle_stack.bench.ekf [--quick]``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from vehicle_stack.bench import benchlib
from vehicle_stack.can.batch_decode import decode_batch, frames_by_id
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.estimation.ekf import EkfNoise, GradeMapEKF
from vehicle_stack.io.logs import read_log
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import G

DT = 0.02  # one wheel-speed period: two IMU samples are integrated as one predict
ACCEL_STD = 0.05
WHEEL_STD = 0.1


def samples(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations and mean wheel speeds of the paper-sim drive, in log order."""
    codec = Codec(load_profile("vehicle_stack"))
    groups = frames_by_id(read_log(benchlib.PAPER_SIM))
    p = codec.profile
    ws = codec.rx[(codec.messages[p.wheel_speeds.message].frame_id, False)]
    acc = codec.rx[(codec.messages[p.acceleration.message].frame_id, False)]
    wv = decode_batch(ws.dbc_message, groups[(ws.frame_id, False)])
    w = p.wheel_speeds
    v = (wv[w.fl] + wv[w.fr] + wv[w.rl] + wv[w.rr]) * (w.scale / 4.0)
    a = decode_batch(acc.dbc_message, groups[(acc.frame_id, False)])[p.acceleration.signal]
    a = a[::2] * p.acceleration.scale
    m = min(n, v.size, a.size)
    return a[:m], v[:m]


def stack_run(ekf: GradeMapEKF, a: np.ndarray, v: np.ndarray) -> tuple[list[float], list]:
    times, states = [], []
    for ai, vi in zip(a.tolist(), v.tolist(), strict=True):
        t0 = time.perf_counter()
        ekf.predict(DT, ai, ACCEL_STD)
        ekf.update_speed(vi, WHEEL_STD)
        times.append(time.perf_counter() - t0)
        states.append((ekf.x.copy(), ekf.P.copy()))
    return times, states


def filterpy_run(gm: GradeMap, noise: EkfNoise, a: np.ndarray, v: np.ndarray) -> tuple:
    ref = ExtendedKalmanFilter(dim_x=2, dim_z=1)
    ref.x = np.array([[0.0], [0.0]])
    ref.P = np.diag([noise.initial_s_std_m**2, noise.initial_v_std_mps**2])
    acc = {"a": 0.0}

    def predict_x(u: object = 0) -> None:  # Eq. 4
        s, vel = float(ref.x[0, 0]), float(ref.x[1, 0])
        ref.x = np.array([[s + vel * DT], [vel + (acc["a"] - G * gm.grade_at(s)) * DT]])

    ref.predict_x = predict_x
    h = np.array([[0.0, 1.0]])
    times, states = [], []
    for ai, vi in zip(a.tolist(), v.tolist(), strict=True):
        t0 = time.perf_counter()
        s, vel = float(ref.x[0, 0]), float(ref.x[1, 0])
        tau_c = noise.grade_corr_m / max(abs(vel), 1.0)
        q_v = ACCEL_STD**2 * DT * DT + (G * noise.grade_std) ** 2 * 2.0 * tau_c * DT
        ref.F = np.array([[1.0, DT], [-G * gm.dgrade_ds_at(s) * DT, 1.0]])
        ref.Q = np.diag([0.0, q_v])
        acc["a"] = ai
        ref.predict()
        r = WHEEL_STD**2 + (noise.wheel_scale_std * float(ref.x[1, 0])) ** 2  # Eq. 6
        ref.update(np.array([[vi]]), HJacobian=lambda x: h, Hx=lambda x: h @ x, R=r)
        times.append(time.perf_counter() - t0)
        states.append((ref.x[:, 0].copy(), ref.P.copy()))
    return times, states


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    a, v = samples(2000 if args.quick else 100_000)
    gm = load_grade_map(benchlib.REPLAY / "paper-sim.map.csv")
    noise = EkfNoise()
    paper = GradeMapEKF(gm, noise, 0.0, 0.0, False, False, False, gate=np.inf)
    t_stack, st_stack = stack_run(paper, a, v)
    t_ref, st_ref = filterpy_run(gm, noise, a, v)
    diff = benchlib.max_state_diff(st_stack, st_ref)
    full = GradeMapEKF(gm, noise, 0.0, 0.0, True, True, True)
    t_full, _ = stack_run(full, a, v)
    d_stack, d_ref, d_full = (benchlib.dist_us(t) for t in (t_stack, t_ref, t_full))
    out: dict[str, Any] = {
        "figure": "ekf",
        "steps": int(a.size),
        "stack_paper_ekf": d_stack,
        "filterpy": d_ref,
        "stack_full_ekf_n5": d_full,
        "max_abs_diff_vs_filterpy": diff,
    }
    out["rows"] = [
        benchlib.row(
            "EKF predict+update (paper, n=2) p50, us",
            d_stack["p50_us"],
            "us",
            "filterpy ExtendedKalmanFilter p50",
            d_ref["p50_us"],
            "<= 5 us, same results to 1e-9",
            d_stack["p50_us"] <= 5.0 and diff <= 1e-9,
            False,
            f"p99 {d_stack['p99_us']:.1f} vs {d_ref['p99_us']:.1f} us; max diff {diff:.1e}; "
            f"n=5 filter p50 {d_full['p50_us']:.1f} us",
        )
    ]
    benchlib.emit(out)


if __name__ == "__main__":
    main()
