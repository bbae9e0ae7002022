"""Benchmark: DP plan of the bundled 12 km route (ds = 10 m, dv = 0.1 m/s, 61 inputs).

Prints one JSON object: the solve time of ``planning/dp.py`` (stage_grid + solve, median
of 3), its peak traced memory (tracemalloc), and in the same run two baselines of the same
problem (same bounds, inputs and landing inputs, same cost):

- ``numpy_plain``: a plain vectorized numpy DP, no tricks: every speed node of the grid at
  every stage, float64, ``np.interp`` for the cost-to-go, fresh temporaries per stage; its
  cost is compared with the fast one's.
- ``python_loop``: a Python double loop over states and inputs, timed on the last
  ``LOOP_STAGES`` stages of the backward sweep and extrapolated linearly to all stages.

Usage: ``python -m vehicle_stack.bench.dp_plan [--repeat N] [--quick]``. Targets (issue 7):
at most 0.1 s, 50 MB.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
import tracemalloc
from typing import Any

import numpy as np

from vehicle_stack.bench import benchlib
from vehicle_stack.io.plan_inputs import load_inputs
from vehicle_stack.model.vehicle import VehicleParams
from vehicle_stack.planning import dp

GAMMA = 10.0
N_INPUTS = 61
LOOP_STAGES = 40
KMH = 3.6


def fast(route: Any, grade_map: Any) -> dp.DPResult:
    grid = dp.stage_grid(route, None, grade_map, 10.0, 0.1)
    return dp.solve(grid, GAMMA, N_INPUTS)


def _candidates(
    grid: dp.StageGrid, k: int, v: np.ndarray, u: np.ndarray, veh: VehicleParams
) -> tuple[np.ndarray, np.ndarray]:
    """Next speeds (NaN: stops short) and inputs of every state x (grid + landing) input,
    in the grid's stage model: v_next^2 = a v^2 + dv^2 (b u + c_k)."""
    sq = grid.dv_mps**2
    base = grid.a * v * v + sq * grid.c[k]
    w = base[:, None] + sq * grid.b * u[None, :]
    vn = np.where(w >= 0.0, np.sqrt(np.abs(w)), np.nan)
    uu = np.broadcast_to(u[None, :], vn.shape)
    land_v, land_u = [], []
    for t in (grid.lo[k + 1], grid.hi[k + 1]):
        target = t * grid.dv_mps
        ul = (target**2 - base) / (sq * grid.b)
        ok = (ul >= veh.u_min_n - 0.05) & (ul <= veh.u_max_n + 0.05) & ((v > 0) | (target > 0))
        land_v.append(np.where(ok, target, np.nan))
        land_u.append(np.clip(ul, veh.u_min_n, veh.u_max_n))
    vn = np.concatenate([vn, np.stack(land_v, axis=1)], axis=1)
    uu = np.concatenate([uu, np.stack(land_u, axis=1)], axis=1)
    return vn, uu


def _stage_cost(
    grid: dp.StageGrid, k: int, v: np.ndarray, vn: np.ndarray, uu: np.ndarray
) -> np.ndarray:
    dev = KMH * (v[:, None] - grid.v_max_mps[k])
    return grid.ds_m * (KMH * 0.5 * (v[:, None] + vn) * np.maximum(uu, 0.0) + GAMMA * dev * dev)


def _interp_j(vn: np.ndarray, nodes: np.ndarray, jn: np.ndarray) -> np.ndarray:
    """Linear interpolation of J[k+1] (inf: infeasible); a speed on a node takes its J."""
    pos = np.nan_to_num(vn / (nodes[1] - nodes[0]), nan=-1.0)
    near = np.rint(pos)
    on_node = np.abs(pos - near) < 1e-6
    i = np.clip(np.floor(pos), 0, nodes.size - 2).astype(np.intp)
    f = pos - i
    with np.errstate(invalid="ignore"):
        out = np.where(f > 0.0, jn[i] + f * (jn[i + 1] - jn[i]), jn[i])
    out = np.where(on_node, jn[np.clip(near, 0, nodes.size - 1).astype(np.intp)], out)
    out[np.isnan(out) | (pos < 0.0) | (pos > nodes.size - 1)] = np.inf
    return out


def numpy_plain(route: Any, grade_map: Any) -> tuple[float, float]:
    """Plain vectorized DP: (cost of its plan, energy). Same problem as the fast one."""
    veh = VehicleParams()
    grid = dp.stage_grid(route, veh, grade_map, 10.0, 0.1)
    u = np.linspace(veh.u_min_n, veh.u_max_n, N_INPUTS)
    nodes = np.arange(grid.n_nodes) * grid.dv_mps
    n = grid.n_steps
    j = np.full((n + 1, nodes.size), np.inf)
    j[n, 0] = 0.0
    for k in range(n - 1, -1, -1):
        vn, uu = _candidates(grid, k, nodes, u, veh)
        total = _stage_cost(grid, k, nodes, vn, uu) + _interp_j(vn, nodes, j[k + 1])
        total[np.isnan(total) | ((nodes == 0.0)[:, None] & (vn == 0.0))] = np.inf
        best = total.min(axis=1)
        outside = (np.arange(nodes.size) < grid.lo[k]) | (np.arange(nodes.size) > grid.hi[k])
        best[outside] = np.inf
        j[k] = best
    v = np.zeros(n + 1)
    us = np.zeros(n + 1)
    for k in range(n):
        vn, uu = _candidates(grid, k, v[k : k + 1], u, veh)
        total = _stage_cost(grid, k, v[k : k + 1], vn, uu) + _interp_j(vn, nodes, j[k + 1])
        total[np.isnan(total) | ((v[k] == 0.0) & (vn == 0.0))] = np.inf
        c = int(np.argmin(total[0]))
        v[k + 1], us[k] = vn[0, c], uu[0, c]
    v[n] = 0.0
    cost = dp.profile_cost(grid, v, us, GAMMA)
    energy = float(np.sum(np.maximum(us[:-1], 0.0)) * grid.ds_m / 3.6e6)
    return cost, energy


def python_loop_stage_s(route: Any, grade_map: Any, stages: int) -> float:
    """Seconds per stage of a Python double loop (states x inputs) backward sweep."""
    veh = VehicleParams()
    grid = dp.stage_grid(route, veh, grade_map, 10.0, 0.1)
    u = np.linspace(veh.u_min_n, veh.u_max_n, N_INPUTS).tolist()
    dv, ds, a, sq_b = grid.dv_mps, grid.ds_m, grid.a, grid.dv_mps**2 * grid.b
    nv = grid.n_nodes
    n = grid.n_steps
    jn = [math.inf] * nv
    jn[0] = 0.0
    t0 = time.perf_counter()
    for k in range(n - 1, n - 1 - stages, -1):
        ck = float(grid.c[k]) * dv * dv
        lo, hi = int(grid.lo[k]), int(grid.hi[k])
        nlo, nhi = int(grid.lo[k + 1]), int(grid.hi[k + 1])
        jk = [math.inf] * nv
        for i in range(lo, hi + 1):
            v = i * dv
            base = a * v * v + ck
            best = math.inf
            cands = [(uj, base + sq_b * uj) for uj in u]
            for t in (nlo, nhi):
                ul = ((t * dv) ** 2 - base) / sq_b
                if veh.u_min_n - 0.05 <= ul <= veh.u_max_n + 0.05 and (i > 0 or t > 0):
                    cands.append((min(max(ul, veh.u_min_n), veh.u_max_n), (t * dv) ** 2))
            for uj, w in cands:
                if w < 0.0:
                    continue
                pos = math.sqrt(w) / dv
                ix = int(pos)
                if ix >= nv - 1:
                    continue
                f = pos - ix
                jj = jn[ix] if f == 0.0 else jn[ix] + f * (jn[ix + 1] - jn[ix])
                if jj == math.inf or (i == 0 and pos == 0.0):
                    continue
                dev = KMH * (v - float(grid.v_max_mps[k]))
                c = ds * (KMH * 0.5 * (v + pos * dv) * max(uj, 0.0) + GAMMA * dev * dev)
                best = min(best, c + jj)
            jk[i] = best
        jn = jk
    return (time.perf_counter() - t0) / stages


def main(argv: list[str]) -> int:
    ap = benchlib.parser(__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.quick:
        args.repeat = 1
    inputs = load_inputs("urban-12km")
    route, gm = inputs.route, inputs.grade_map
    fast(route, gm)  # warm-up (imports, caches)
    runs = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = fast(route, gm)
        runs.append(time.perf_counter() - t0)
    tracemalloc.start()
    fast(route, gm)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    plain_runs = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        plain_cost, plain_energy = numpy_plain(route, gm)
        plain_runs.append(time.perf_counter() - t0)
    tracemalloc.start()
    numpy_plain(route, gm)
    _, plain_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    loop_stages = LOOP_STAGES // 4 if args.quick else LOOP_STAGES
    per_stage = python_loop_stage_s(route, gm, loop_stages)
    grid = res.grid
    med = statistics.median(runs)
    plain_med = statistics.median(plain_runs)
    out: dict[str, Any] = {
        "figure": "dp_plan",
        "route": str(inputs.route_path.name),
        "stages": grid.n_steps + 1,
        "speed_nodes": grid.n_nodes,
        "states_in_bounds": int(np.sum(grid.hi - grid.lo + 1)),
        "inputs": N_INPUTS,
        "landing_inputs": 2,
        "gamma": GAMMA,
        "solve_s_median": med,
        "solve_s_runs": runs,
        "peak_mb": peak / 1e6,
        "target_s": 0.1,
        "target_mb": 50.0,
        "meets_target": med <= 0.1 and peak / 1e6 <= 50.0,
        "numpy_plain_s_median": plain_med,
        "numpy_plain_peak_mb": plain_peak / 1e6,
        "speedup_vs_numpy_plain": plain_med / med,
        "numpy_plain_cost_rel_diff": plain_cost / res.profile.cost - 1.0,
        "numpy_plain_energy_kwh": plain_energy,
        "energy_kwh": res.profile.energy_kwh,
        "python_loop_s_extrapolated": per_stage * grid.n_steps,
        "python_loop_note": f"backward sweep only, last {loop_stages} stages timed, x "
        f"{grid.n_steps / loop_stages:.0f}",
        "speedup_vs_python_loop": per_stage * grid.n_steps / med,
    }
    out["rows"] = [
        benchlib.row(
            "DP plan, 12 km route, ds 10 m, dv 0.1 m/s, 61 inputs, s",
            med,
            "s",
            "plain vectorized numpy DP",
            plain_med,
            "<= 0.1 s, <= 50 MB",
            out["meets_target"],
            False,
            f"peak {peak / 1e6:.1f} MB vs {plain_peak / 1e6:.0f} MB; Python loop "
            f"{per_stage * grid.n_steps:.1f} s (extrapolated from {loop_stages} stages)",
        )
    ]
    benchlib.emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
