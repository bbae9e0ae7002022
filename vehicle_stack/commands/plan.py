"""The ``plan`` command's edge: bundled routes, input files, the plan CSV and its JSON.

The planner itself (``planning/dp.py``) is pure; this module reads the route and the grade
map, runs it, writes the plan and reports the DESIGN.md keys.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_route, save_plan
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import VehicleParams
from vehicle_stack.planning import dp
from vehicle_stack.planning.route import Route

ROUTES_DIR = Path(__file__).resolve().parents[1] / "data" / "routes"
DEFAULT_ROUTE = "urban-12km"


def bundled_routes() -> dict[str, Path]:
    """Bundled route name (file stem with '-' for '_') to its CSV."""
    return {p.stem.replace("_", "-"): p for p in sorted(ROUTES_DIR.glob("*.csv"))}


def resolve_route(name_or_path: str) -> Path:
    """A route CSV path, or the name of a bundled route (``urban-12km``)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix.lower() == ".csv" or "/" in name_or_path:
        return path
    routes = bundled_routes()
    key = name_or_path.replace("_", "-")
    if key in routes:
        return routes[key]
    raise InputError(
        f"{name_or_path}: no such route file or bundled route (bundled: {', '.join(routes)})"
    )


@dataclass(frozen=True)
class PlanInputs:
    route: Route
    grade_map: GradeMap | None
    route_path: Path
    map_path: Path | None


def load_inputs(route: str, map_path: str | None = None) -> PlanInputs:
    """Read the route (file or bundled name) and the optional grade map."""
    rpath = resolve_route(route)
    r = load_route(rpath)
    gm = None
    mpath = Path(map_path) if map_path else None
    if mpath is not None:
        gm = load_grade_map(mpath)
        if r.s_m[0] < gm.s_min - 1.0 or r.s_m[-1] > gm.s_max + 1.0:
            raise InputError(
                f"{mpath}: the map covers s = {gm.s_min:.1f}..{gm.s_max:.1f} m, the route "
                f"{rpath} spans {r.s_m[0]:.1f}..{r.s_m[-1]:.1f} m"
            )
    elif r.grade is None:
        raise InputError(f"{rpath}: the route has no grade column; give the grade with --map")
    return PlanInputs(r, gm, rpath, mpath)


def summary(
    result: dp.DPResult, baseline: dp.Profile, solve_s: float, inputs: PlanInputs
) -> dict[str, Any]:
    """The ``plan`` JSON: the DESIGN.md keys first, then what else is useful."""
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
