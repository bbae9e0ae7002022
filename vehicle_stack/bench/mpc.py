"""Benchmark: the tracking MPC step (Eq. 14) at N = 5 and N = 20, against two baselines.

The MPC inputs (measured speed, previewed v_ref, grade and bounds) of every control step
are taken from a replay of a bundled drive. For each step the stack's ``TrackingMpc``
builds the QP and solves it (OSQP set up once, updated and warm started); the same QP is
then solved by a fresh OSQP setup (same settings) and, on about 60 evenly spread steps
(SLSQP takes 0.1 s a step at N = 20), by scipy's SLSQP. Times per step (build + solve
for every method); p50 / p99 over the steps; the first input u_0 of each baseline is
compared with the stack's.

Usage: ``python -m vehicle_stack.bench.mpc [--quick]``.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np
import osqp
from scipy.optimize import minimize

from vehicle_stack.bench import benchlib
from vehicle_stack.config import Config
from vehicle_stack.control.mpc import KN, OSQP_SETTINGS, MpcResult, QpData, TrackingMpc
from vehicle_stack.io.logs import read_log

Step = tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class RecordingMpc(TrackingMpc):
    """The stack's MPC, keeping a copy of every step's arguments."""

    def __init__(self, config: Config) -> None:
        mpc = config.mpc
        super().__init__(
            config.vehicle, mpc.horizon, mpc.ts_s, mpc.gamma, mpc.terminal_weight, mpc.slack_weight
        )
        self.steps: list[Step] = []

    def solve(
        self, v0: float, v_ref: np.ndarray, grade: np.ndarray, v_min: np.ndarray, v_max: np.ndarray
    ) -> MpcResult:
        self.steps.append((v0, v_ref.copy(), grade.copy(), v_min.copy(), v_max.copy()))
        return super().solve(v0, v_ref, grade, v_min, v_max)


def capture(log: Path, horizon: int, max_frames: int | None) -> list[Step]:
    """The arguments of every MPC solve of a replay of ``log`` (its first frames)."""
    config = Config(mpc=dataclasses.replace(Config().mpc, horizon=horizon))
    pipeline = benchlib.stack_pipeline(log, config)
    pipeline.control.mpc = recording = RecordingMpc(config)
    for frame in itertools.islice(read_log(log), max_frames):
        pipeline.process(frame)
    return recording.steps


def fresh_osqp(mpc: TrackingMpc, qp: QpData) -> float:
    p_mat, a_mat = mpc.matrices(qp)
    solver = osqp.OSQP()
    solver.setup(p_mat, qp.q, a_mat, qp.lo, qp.hi, verbose=False, polishing=True, **OSQP_SETTINGS)
    res = solver.solve(raise_error=False)
    return float(res.x[0] * KN) if res.x is not None else float("nan")


def slsqp(mpc: TrackingMpc, qp: QpData, x0: np.ndarray) -> tuple[float, np.ndarray]:
    p_mat, a_mat = mpc.matrices(qp)
    p, a = p_mat.toarray(), a_mat.toarray()
    eq = qp.lo == qp.hi
    lo_rows = ~eq & np.isfinite(qp.lo)
    hi_rows = ~eq & np.isfinite(qp.hi)
    a_eq, b_eq = a[eq], qp.lo[eq]
    a_in = np.vstack([a[lo_rows], -a[hi_rows]])
    b_in = np.concatenate([qp.lo[lo_rows], -qp.hi[hi_rows]])
    res = minimize(
        lambda z: 0.5 * z @ p @ z + qp.q @ z,
        x0,
        jac=lambda z: p @ z + qp.q,
        method="SLSQP",
        constraints=[
            {"type": "eq", "fun": lambda z: a_eq @ z - b_eq, "jac": lambda z: a_eq},
            {"type": "ineq", "fun": lambda z: a_in @ z - b_in, "jac": lambda z: a_in},
        ],
        options={"maxiter": 200, "ftol": 1e-10},
    )
    return float(res.x[0] * KN), res.x


def run(steps: list[Step], horizon: int, slsqp_steps: int) -> dict[str, Any]:
    c = Config().mpc
    mpc = TrackingMpc(Config().vehicle, horizon, c.ts_s, c.gamma, c.terminal_weight, c.slack_weight)
    stack, fresh, sq = [], [], []
    du_fresh, du_slsqp = [], []
    x0 = np.zeros(3 * horizon)
    slsqp_every = max(1, len(steps) // slsqp_steps)
    for i, (v0, v_ref, grade, v_min, v_max) in enumerate(steps):
        args = (v_ref[:horizon], grade[:horizon], v_min[:horizon], v_max[:horizon])
        t0 = time.perf_counter()
        qp = mpc.build_qp(v0, *args)
        t1 = time.perf_counter()
        res = mpc.solve_qp(qp)
        t2 = time.perf_counter()
        build = t1 - t0
        stack.append(t2 - t0)
        t0 = time.perf_counter()
        u_fresh = fresh_osqp(mpc, qp)
        fresh.append(time.perf_counter() - t0 + build)
        if res.solved:
            du_fresh.append(abs(u_fresh - res.u_n))
        if i % slsqp_every == 0:
            t0 = time.perf_counter()
            u_sq, x0 = slsqp(mpc, qp, x0)
            sq.append(time.perf_counter() - t0 + build)
            if res.solved:
                du_slsqp.append(abs(float(np.clip(u_sq, -1e9, 1e9)) - res.u_n))
    return {
        "horizon": horizon,
        "steps": len(steps),
        "stack_warm_osqp": benchlib.dist_us(stack),
        "fresh_osqp_setup": benchlib.dist_us(fresh),
        "scipy_slsqp": benchlib.dist_us(sq),
        "slsqp_steps": len(sq),
        "max_abs_du_fresh_n": max(du_fresh, default=0.0),
        "max_abs_du_slsqp_n": max(du_slsqp, default=0.0),
    }


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    log = benchlib.PAPER_SIM if args.quick else benchlib.HILLY
    steps = capture(log, 20, 10_000 if args.quick else None)
    out: dict[str, Any] = {"figure": "mpc", "log": log.name}
    rows = []
    for n in (5, 20):
        r = run(steps, n, 10 if args.quick else 60)
        out[f"n{n}"] = r
        st = r["stack_warm_osqp"]
        for base, name in (("fresh_osqp_setup", "fresh OSQP setup"), ("scipy_slsqp", "SLSQP")):
            b = r[base]
            rows.append(
                benchlib.row(
                    f"MPC step N={n} p99, us (p50 {st['p50_us']:.0f} us vs {b['p50_us']:.0f})",
                    st["p99_us"],
                    "us",
                    f"{name} p99",
                    b["p99_us"],
                    "p99 <= 200 us at N=5" if n == 5 else "(no target)",
                    st["p99_us"] <= 200.0 if n == 5 else None,
                    False,
                )
            )
    out["rows"] = rows
    benchlib.emit(out)


if __name__ == "__main__":
    main()
