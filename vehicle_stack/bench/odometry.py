"""Benchmark: map odometry's step, what one wheel-speed sample costs its filter.

The estimator hands each wheel-speed sample to the map-odometry filter
(odometry_filter.py, state [s, eps, f]) as ``drive(ds, wheel_std, dt)``, the trapezoid
distance since the last sample, and ``update_speed``, a no-op there. Timed on the
paper-sim drive's wheel speeds (batch decode, as bench/ekf.py), against filterpy's
``KalmanFilter.predict`` of the same process (F its Jacobian, Q the wheel noise and the
scale's random walk): both run the whole sequence
from the same start, and the largest difference of state and covariance is reported
(target 1e-9). The position fixes (every 200 m) are not part of the step.

Usage: ``python -m vehicle_stack.bench.odometry [--quick]``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter

from vehicle_stack.bench import benchlib
from vehicle_stack.bench.ekf import DT, WHEEL_STD, samples
from vehicle_stack.estimation.odometry_filter import OdometryFilter, OdometryNoise

TARGET_US = 3.0


def distances(v: np.ndarray) -> list[float]:
    """The trapezoid distance of consecutive wheel speeds, one per sample (0 at the
    first), as the estimator's odometer gives it."""
    ds = np.zeros(v.size)
    ds[1:] = (v[1:] + v[:-1]) * (DT / 2.0)
    return [float(d) for d in ds]


def stack_run(f: OdometryFilter, ds: list[float], v: list[float]) -> tuple[list[float], list]:
    times, states = [], []
    for di, vi in zip(ds, v, strict=True):
        t0 = time.perf_counter()
        f.drive(di, WHEEL_STD, DT)
        f.update_speed(vi, WHEEL_STD)
        times.append(time.perf_counter() - t0)
        states.append((f.x.copy(), f.P.copy()))
    return times, states


def filterpy_run(noise: OdometryNoise, ds: list[float]) -> tuple[list[float], list]:
    """The same process on filterpy's linear KalmanFilter: ``predict`` propagates the
    covariance with the Jacobian F and Q; the state moves by ds / (1 + eps) (nonlinear
    in eps, so it is set after ``predict``, as FilterpyEKF does)."""
    ref = KalmanFilter(dim_x=3, dim_z=1)
    ref.x = np.zeros((3, 1))
    ref.P = np.diag([noise.initial_s_std_m**2, noise.initial_eps_std**2, 0.0])
    times, states = [], []
    for di in ds:
        t0 = time.perf_counter()
        eps = float(ref.x[1, 0])
        x_next = ref.x.copy()
        x_next[0, 0] += di / (1.0 + eps)
        ref.F = np.eye(3)
        ref.F[0, 1] = -di / (1.0 + eps) ** 2
        ref.Q = np.diag([(WHEEL_STD * DT) ** 2, noise.eps_rw_per_sqrt_m**2 * abs(di), 0.0])
        ref.predict()
        ref.x = x_next
        times.append(time.perf_counter() - t0)
        states.append((ref.x[:, 0].copy(), ref.P.copy()))
    return times, states


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    _, v = samples(2000 if args.quick else 100_000)
    ds = distances(v)
    noise = OdometryNoise()
    t_stack, st_stack = stack_run(OdometryFilter(noise, 0.0), ds, v.tolist())
    t_ref, st_ref = filterpy_run(noise, ds)
    diff = benchlib.max_state_diff(st_stack, st_ref)
    d_stack, d_ref = benchlib.dist_us(t_stack), benchlib.dist_us(t_ref)
    out: dict[str, Any] = {
        "figure": "odometry",
        "steps": len(ds),
        "stack_odometry_step": d_stack,
        "filterpy_predict": d_ref,
        "max_abs_diff_vs_filterpy": diff,
    }
    out["rows"] = [
        benchlib.row(
            "map odometry step (one wheel-speed sample) p50, us",
            d_stack["p50_us"],
            "us",
            "filterpy KalmanFilter.predict p50",
            d_ref["p50_us"],
            f"<= {TARGET_US:g} us, same results to 1e-9",
            d_stack["p50_us"] <= TARGET_US and diff <= 1e-9,
            False,
            f"p99 {d_stack['p99_us']:.1f} vs {d_ref['p99_us']:.1f} us; max diff {diff:.1e}",
        )
    ]
    benchlib.emit(out)


if __name__ == "__main__":
    main()
