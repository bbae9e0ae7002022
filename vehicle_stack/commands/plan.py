"""``vehicle-stack plan``: the energy-optimal v_ref(s) of a route, its plan CSV and JSON.

The planner itself (``planning/dp.py``) is pure and ``io/plan_inputs.py`` reads the route
and the grade map; this command runs it, writes the plan and reports the docs/design.md keys.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, nonneg_float, positive_float, positive_int
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers
    from vehicle_stack.io.plan_inputs import PlanInputs
    from vehicle_stack.model.vehicle import VehicleParams
    from vehicle_stack.planning import dp


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("plan", help="energy-optimal v_ref(s) by dynamic programming")
    p.add_argument("--route", required=True, help="route CSV, or a bundled route name")
    p.add_argument("--map", help="grade map CSV (default: the route's grade column)")
    p.add_argument("--gamma", type=nonneg_float, required=True, help="weight of (v - v_max)^2")
    p.add_argument("--out", required=True, help="plan CSV to write")
    p.add_argument("--ds", type=positive_float, default=10.0, help="stage length, m (default 10)")
    p.add_argument(
        "--dv", type=positive_float, default=0.1, help="speed grid step, m/s (default 0.1)"
    )
    p.add_argument("--inputs", type=positive_int, default=61, help="input grid size (default 61)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    return run_plan(args.route, args.gamma, Path(args.out), args.map, args.ds, args.dv, args.inputs)


def summary(
    result: dp.DPResult, baseline: dp.Profile, solve_s: float, inputs: PlanInputs
) -> dict[str, Any]:
    """The ``plan`` JSON: the docs/design.md keys first, then what else is useful."""
    import numpy as np

    from vehicle_stack.planning import dp

    p = result.profile
    grid = result.grid
    v = p.plan.v_ref_mps
    return {
        "energy_kwh": p.energy_kwh,
        "trip_time_s": p.trip_time_s,
        "baseline_energy_kwh": baseline.energy_kwh,
        "baseline_trip_time_s": baseline.trip_time_s,
        "energy_saving_pct": 100.0 * (1.0 - p.energy_kwh / baseline.energy_kwh),
        "solve_s": solve_s,
        "trip_time_increase_pct": 100.0 * (p.trip_time_s / baseline.trip_time_s - 1.0),
        "gamma": result.gamma,
        "cost": p.cost,
        "stages": grid.n_steps + 1,
        "ds_m": grid.ds_m,
        "dv_mps": grid.dv_mps,
        "inputs": result.n_inputs,
        "length_m": float(grid.s_m[-1] - grid.s_m[0]),
        "stops": int(np.count_nonzero(grid.v_hi_mps[1:-1] == 0.0)),
        "v_min_given_way_stages": int(np.count_nonzero(grid.given_way)),
        "bounds_hold": dp.bounds_hold(grid, v),
        "route": str(inputs.route_path),
        "map": str(inputs.map_path) if inputs.map_path else None,
    }


def run_plan(
    route: str,
    gamma: float,
    out: Path | None,
    map_path: str | None = None,
    ds_m: float = 10.0,
    dv_mps: float = 0.1,
    n_inputs: int = 61,
    vehicle: VehicleParams | None = None,
) -> dict[str, Any]:
    """Plan a route, write the plan CSV (when ``out``) and return the ``plan`` JSON."""
    from vehicle_stack.io.plan_inputs import load_inputs
    from vehicle_stack.io.route_files import save_plan
    from vehicle_stack.planning import dp

    if out is not None and not out.parent.is_dir():
        raise InputError(f"{out}: directory {out.parent} does not exist")
    inputs = load_inputs(route, map_path)
    t0 = time.perf_counter()
    grid = dp.stage_grid(inputs.route, vehicle, inputs.grade_map, ds_m, dv_mps)
    result = dp.solve(grid, gamma, n_inputs)
    solve_s = time.perf_counter() - t0
    baseline = dp.traffic_flow_profile(grid, gamma)
    out_json = summary(result, baseline, solve_s, inputs)
    if out is not None:
        try:
            save_plan(out, result.plan)
        except OSError as exc:
            raise InputError(f"{out}: cannot write ({exc.strerror or exc})") from None
        out_json["out"] = str(out)
    return out_json
