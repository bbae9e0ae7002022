"""``experiment dp-optimum``: the default DP planner against its converged optimum.

On three real routes (``urban-12km``, ``rabat-ring-14km``, ``omaha-15km``), every plan
evaluated on one model (``planning/optimum.py``):

- the default DP (ds 10 m, dv 0.1 m/s, 61 inputs, the paper's cost) at the paper's two
  gammas and its solve time, in each of dp.py's stage models (``eq11``, the default, and
  ``mean``; every level of the refinement in the same model);
- at its trip time (matched within 0.1 %), the energy-optimal plan (gamma = 0, a time
  weight) on the default grid and on each refinement level: the gap to the finest level
  (``gap_pct``), split into what the paper's tracking cost gives up at that trip time
  (``cost_part_pct``: default grid, gamma against time weight) and the grid's own error
  (``grid_part_pct``: default grid against the finest, both energy-optimal), and whether
  the last two levels agree within 0.1 %;
- the Pareto fronts (energy against trip time): the default DP with gamma swept, the
  reference grid with the time weight swept, the paper's two points scaled to the route's
  traffic-flow profile; one PNG with the three routes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.experiments.paper_planner import GAMMAS, PAPER_IMPROVEMENT
from vehicle_stack.io.plan_inputs import load_inputs
from vehicle_stack.io.progress import track
from vehicle_stack.planning import dp, optimum

NAME = "dp-optimum"
ROUTES = ("urban-12km", "rabat-ring-14km", "omaha-15km")
FRONT_GAMMAS = (0.1, 1.0, 3.0, 10.0, 30.0, 100.0, 1000.0)
# log-spaced, denser than the gammas: the fast end of the front bends sharply
FRONT_TIME_WEIGHTS = tuple(float(w) for w in np.geomspace(2e3, 1e6, 13).round(-2))
GAP_MAX_PCT = 1.0
STAGE_MODELS: tuple[dp.StageModel, ...] = ("eq11", "mean")  # dp.py's default first
TIMING_RUNS = 3


def _ev(e: optimum.Evaluation) -> dict[str, float]:
    return {
        "energy_kwh": e.energy_kwh,
        "trip_time_min": e.trip_time_s / 60.0,
        "u_min_n": e.u_min_n,
        "u_max_n": e.u_max_n,
    }


def _timed_default(grid: dp.StageGrid, gamma: float) -> tuple[dp.DPResult, float]:
    """The default DP's plan and its best solve time of TIMING_RUNS (s)."""
    best = float("inf")
    res = None
    for _ in range(TIMING_RUNS):
        t0 = time.perf_counter()
        res = dp.solve(grid, gamma, optimum.DEFAULT.n_inputs)
        best = min(best, time.perf_counter() - t0)
    assert res is not None
    return res, best


def _front(
    inputs: Any, level: optimum.Level, weight: optimum.Weight, values: tuple[float, ...]
) -> list[dict[str, float]]:
    grid = optimum.grid_for(inputs.route, level, inputs.grade_map)
    out = []
    for w in values:
        res = optimum.solve_weighted(grid, level, weight, w)
        ev = optimum.evaluate(res.plan, inputs.route, inputs.grade_map)
        out.append({"weight": w, **_ev(ev)})
    return out


def _front_gaps(
    front: list[dict[str, float]], ref: list[dict[str, float]]
) -> list[dict[str, float]]:
    """Each front point's energy against the reference front's at its trip time, linear
    between the reference's points (a chord: on a convex front it is above the front, so
    these gaps are lower than at a matched point); points outside the reference's range
    are left out."""
    t = np.array([r["trip_time_min"] for r in ref])
    e = np.array([r["energy_kwh"] for r in ref])
    order = np.argsort(t)
    t, e = t[order], e[order]
    out = []
    for p in front:
        if t[0] <= p["trip_time_min"] <= t[-1]:
            e_ref = float(np.interp(p["trip_time_min"], t, e))
            out.append({"gamma": p["weight"], "gap_pct": 100.0 * (p["energy_kwh"] / e_ref - 1.0)})
    return out


def _point(inputs: Any, gamma: float, stage_model: dp.StageModel) -> dict[str, Any]:
    """The default grid's plan of the paper's cost in ``stage_model`` against the
    energy-optimal plans of its trip time on every level (same stage model)."""
    grid = optimum.grid_for(inputs.route, optimum.DEFAULT, inputs.grade_map, None, stage_model)
    res, solve_s = _timed_default(grid, gamma)
    ev = optimum.evaluate(res.plan, inputs.route, inputs.grade_map)
    refined = optimum.refine(
        inputs.route,
        ev.trip_time_s,
        (optimum.DEFAULT, *optimum.LEVELS),
        inputs.grade_map,
        stage_model=stage_model,
    )
    levels = [
        {
            "level": lv.label(),
            "time_weight": m.value,
            "solves": m.solves,
            "trip_time_err_pct": 100.0 * m.trip_time_err,
            "own_energy_kwh": m.result.profile.energy_kwh,
            "default_gap_pct": optimum.energy_gap_pct(ev, m.evaluation),
            **_ev(m.evaluation),
        }
        for lv, m in zip(refined.levels, refined.plans, strict=True)
    ]
    return {
        "gamma": gamma,
        "stage_model": stage_model,
        "solve_s": solve_s,
        "own_energy_kwh": res.profile.energy_kwh,
        **_ev(ev),
        "refinement": levels,
        "last_change_pct": refined.last_change_pct,
        "converged": refined.converged,
        "gap_pct": optimum.energy_gap_pct(ev, refined.reference.evaluation),
        "cost_part_pct": optimum.energy_gap_pct(ev, refined.plans[0].evaluation),
        "grid_part_pct": optimum.energy_gap_pct(
            refined.plans[0].evaluation, refined.reference.evaluation
        ),
    }


def _route(name: str) -> dict[str, Any]:
    inputs = load_inputs(name)
    grid = optimum.grid_for(inputs.route, optimum.DEFAULT, inputs.grade_map)
    base = optimum.evaluate(dp.traffic_flow_profile(grid).plan, inputs.route, inputs.grade_map)
    points = [_point(inputs, g, sm) for sm in STAGE_MODELS for g in GAMMAS]
    default_front = _front(inputs, optimum.DEFAULT, "gamma", FRONT_GAMMAS)
    reference_front = _front(inputs, optimum.LEVELS[-1], "time", FRONT_TIME_WEIGHTS)
    paper = [
        {
            "gamma": g,
            "energy_kwh": base.energy_kwh * (1.0 - de / 100.0),
            "trip_time_min": base.trip_time_s / 60.0 * (1.0 - dt / 100.0),
        }
        for g, (de, dt) in PAPER_IMPROVEMENT.items()
    ]
    return {
        "route": name,
        "length_km": inputs.route.length_m / 1e3,
        "traffic_flow": _ev(base),
        "points": points,
        "default_front": default_front,
        "reference_front": reference_front,
        "front_gaps": _front_gaps(default_front, reference_front),
        "paper_points_scaled": paper,
    }


def run(out_dir: Path, runs: int | None = None) -> dict[str, Any]:
    del runs  # deterministic: one run
    routes = [_route(r) for r in track(ROUTES, f"experiment {NAME}", unit="routes")]
    gaps = {
        sm: [p["gap_pct"] for r in routes for p in r["points"] if p["stage_model"] == sm]
        for sm in STAGE_MODELS
    }
    per_12km = [p["solve_s"] * 12.0 / r["length_km"] for r in routes for p in r["points"]]
    # the solve time is reported, not judged: the bench's dp_plan figure is its measurement
    acceptance = {
        "gap_at_most_1_pct": max(gaps[STAGE_MODELS[0]]) <= GAP_MAX_PCT,
        **{f"gap_at_most_1_pct_{sm}": max(gaps[sm]) <= GAP_MAX_PCT for sm in STAGE_MODELS[1:]},
        "reference_converged_0.1_pct": all(p["converged"] for r in routes for p in r["points"]),
    }
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot create ({exc.strerror or exc})") from None
    png = out_dir / f"{NAME}.png"
    _plot(png, routes)
    rows = [
        {"route": r["route"], **{k: v for k, v in p.items() if k != "refinement"}}
        for r in routes
        for p in r["points"]
    ]
    result = {
        "experiment": NAME,
        "rows": rows,
        "default_grid": optimum.DEFAULT.label(),
        "levels": [lv.label() for lv in (optimum.DEFAULT, *optimum.LEVELS)],
        "evaluation_ds_m": optimum.EVAL_DS_M,
        "routes": routes,
        "worst_gap_pct": max(gaps[STAGE_MODELS[0]]),
        "worst_gap_pct_by_stage_model": {sm: max(g) for sm, g in gaps.items()},
        "worst_solve_s_per_12_km": max(per_12km),
        "acceptance": acceptance,
        "png": str(png),
    }
    (out_dir / f"{NAME}.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def render(result: dict[str, Any]) -> str:
    lines = [
        f"default DP ({result['default_grid']}) against the energy-optimal plan of its trip "
        f"time on {' -> '.join(result['levels'])}, all on the {result['evaluation_ds_m']} m model",
        f"{'route':<16} {'model':<5} {'gamma':>5} {'solve [s]':>9} {'kWh':>7} {'min':>6} "
        f"{'gap %':>6} {'cost %':>6} {'grid %':>6}  {'energy-optimal by level [kWh]':<36} "
        f"{'last %':>6}",
    ]
    for r in result["routes"]:
        for p in r["points"]:
            e = " ".join(f"{lv['energy_kwh']:.4f}" for lv in p["refinement"])
            lines.append(
                f"{r['route']:<16} {p['stage_model']:<5} {p['gamma']:>5g} {p['solve_s']:>9.3f} "
                f"{p['energy_kwh']:>7.4f} {p['trip_time_min']:>6.2f} {p['gap_pct']:>+6.2f} "
                f"{p['cost_part_pct']:>+6.2f} {p['grid_part_pct']:>+6.2f}  {e:<36} "
                f"{p['last_change_pct']:>6.3f}"
            )
    lines.append("")
    for key, ok in result["acceptance"].items():
        lines.append(f"{'ok  ' if ok else 'FAIL'} {key}")
    lines.append(
        f"worst gap {result['worst_gap_pct']:+.2f} %, worst solve "
        f"{result['worst_solve_s_per_12_km']:.3f} s per 12 km (here; the bench's dp_plan "
        "figure judges the time)"
    )
    lines.append(f"fronts: {result['png']}")
    return "\n".join(lines)


def _plot(path: Path, routes: list[dict[str, Any]]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * len(routes), 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(
        "Energy against trip time on one model: the default DP (ds 10 m, labels: gamma) "
        "against the energy-optimal plans (ds 2 m)"
    )
    for ax, r in zip(fig.subplots(1, len(routes)), routes, strict=True):
        for key, style, label in (
            ("default_front", "o-", "default DP, gamma swept"),
            ("reference_front", "x--", "energy-optimal, ds 2 m (time weight swept)"),
        ):
            pts = r[key]
            ax.plot(
                [p["trip_time_min"] for p in pts],
                [p["energy_kwh"] for p in pts],
                style,
                label=label,
            )
        for p in r["default_front"]:
            ax.annotate(
                f"{p['weight']:g}",
                (p["trip_time_min"], p["energy_kwh"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
        tf = r["traffic_flow"]
        ax.plot([tf["trip_time_min"]], [tf["energy_kwh"]], "s", color="k", label="traffic flow")
        ax.plot(
            [p["trip_time_min"] for p in r["paper_points_scaled"]],
            [p["energy_kwh"] for p in r["paper_points_scaled"]],
            "D",
            color="tab:blue",
            label="paper's gamma 10, 0.1 (its % on this route)",
        )
        ax.set_title(f"{r['route']} ({r['length_km']:.1f} km)", fontsize=10)
        ax.set_xlabel("trip time [min]")
        ax.set_ylabel("traction energy [kWh]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=100)
