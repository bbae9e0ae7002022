"""``experiment paper-planner``: the paper's DP Results table on the bundled urban route.

Rows as in the paper's table (traffic flow, optimal at gamma = 10 and 0.1, improvements
in %), the acceptance checks of issue 5, a gamma sweep and two PNGs in the output
directory: the Pareto front (energy against trip time) and the speed profiles.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError
from vehicle_stack.io.plan_inputs import DEFAULT_ROUTE, load_inputs
from vehicle_stack.io.progress import track
from vehicle_stack.io.route_files import save_plan
from vehicle_stack.planning import dp

NAME = "paper-planner"
GAMMAS = (10.0, 0.1)
# The gamma = 10 pair of issue 5 (>= 40 % saving at <= +30 % trip time), withdrawn by issue
# 18: it depends on the route and on gamma's unit, neither of which the paper gives in a
# usable form. The checks are still computed and shown, but do not fail the experiment.
WITHDRAWN = ("gamma_10_saving_at_least_40_pct", "gamma_10_time_increase_at_most_30_pct")
SWEEP = (0.1, 0.3, 1.0, 3.0, 10.0, 20.0, 30.0, 50.0, 100.0, 300.0, 1000.0, 3000.0)
# the paper's DP Results table: traffic flow, gamma = 10, gamma = 0.1 (kWh, min)
PAPER = {None: (0.9, 20.4), 10.0: (0.47, 25.7), 0.1: (0.40, 31.4)}
PAPER_IMPROVEMENT = {10.0: (47.8, -26.0), 0.1: (55.5, -53.9)}  # energy %, trip time %
GAMMA_UNITS = "cost per metre v_kmh * u_p[N] + gamma * (v_kmh - v_max_kmh)^2 (v in km/h, u in N)"


def _point(p: dp.Profile, base: dp.Profile) -> dict[str, float]:
    return {
        "energy_kwh": p.energy_kwh,
        "trip_time_min": p.trip_time_s / 60.0,
        "energy_saving_pct": 100.0 * (1.0 - p.energy_kwh / base.energy_kwh),
        "trip_time_increase_pct": 100.0 * (p.trip_time_s / base.trip_time_s - 1.0),
    }


def _table_row(profile: str, gamma: float | None, p: dp.Profile) -> dict[str, Any]:
    """A row of the paper's DP Results table: ours and the paper's energy and trip time."""
    return {
        "profile": profile,
        "gamma": gamma,
        "energy_kwh": p.energy_kwh,
        "trip_time_min": p.trip_time_s / 60.0,
        "paper_energy_kwh": PAPER[gamma][0],
        "paper_trip_time_min": PAPER[gamma][1],
    }


def _front_at(
    grid: dp.StageGrid, base: dp.Profile, sweep: list[dict[str, Any]], time_pct: float
) -> dict[str, float] | None:
    """The point of the Pareto front with this trip-time increase: gamma bisected (in log)
    between the two sweep points around it until the plan's increase is within 0.05 % of
    it (the increase falls as gamma grows); None outside the sweep."""
    pts = sorted(sweep, key=lambda r: r["gamma"])
    for lo, hi in itertools.pairwise(pts):
        if hi["trip_time_increase_pct"] <= time_pct <= lo["trip_time_increase_pct"]:
            break
    else:
        return None
    g_lo, g_hi = math.log(lo["gamma"]), math.log(hi["gamma"])
    point = lo
    for _ in range(30):
        g = 0.5 * (g_lo + g_hi)
        point = {"gamma": math.exp(g), **_point(dp.solve(grid, math.exp(g)).profile, base)}
        err = point["trip_time_increase_pct"] - time_pct
        if abs(err) < 0.05:
            break
        g_lo, g_hi = (g, g_hi) if err > 0 else (g_lo, g)
    return point


def run(out_dir: Path, runs: int | None = None, route: str = DEFAULT_ROUTE) -> dict[str, Any]:
    del runs  # deterministic: one run
    inputs = load_inputs(route)
    grid = dp.stage_grid(inputs.route, None, inputs.grade_map)
    base = dp.traffic_flow_profile(grid)
    results: dict[float, dp.DPResult] = {}
    solve_s: dict[str, float] = {}
    for g in track(GAMMAS, f"experiment {NAME}: DP", unit="solves"):
        t0 = time.perf_counter()
        results[g] = dp.solve(grid, g)
        solve_s[f"{g:g}"] = time.perf_counter() - t0
    rows = [_table_row("traffic flow", None, base)]
    rows += [_table_row("optimal", g, results[g].profile) for g in GAMMAS]
    for g in GAMMAS:
        pt = _point(results[g].profile, base)
        rows.append(
            {
                "profile": "improvement",
                "gamma": g,
                "energy_pct": pt["energy_saving_pct"],
                "trip_time_pct": -pt["trip_time_increase_pct"],
                "paper_energy_pct": PAPER_IMPROVEMENT[g][0],
                "paper_trip_time_pct": PAPER_IMPROVEMENT[g][1],
            }
        )
    sweep = []
    for g in track(SWEEP, f"experiment {NAME}: Pareto sweep", unit="solves"):
        res = results[g] if g in results else dp.solve(grid, g)
        sweep.append({"gamma": g, **_point(res.profile, base)})
    p10, p01 = (_point(results[g].profile, base) for g in GAMMAS)
    acceptance = {
        "gamma_10_saving_at_least_40_pct": p10["energy_saving_pct"] >= 40.0,
        "gamma_10_time_increase_at_most_30_pct": p10["trip_time_increase_pct"] <= 30.0,
        "gamma_0.1_saves_more_and_takes_longer": (
            p01["energy_saving_pct"] > p10["energy_saving_pct"]
            and p01["trip_time_increase_pct"] > p10["trip_time_increase_pct"]
        ),
        "bounds_hold": all(dp.bounds_hold(grid, r.plan.v_ref_mps) for r in results.values()),
    }
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot create ({exc.strerror or exc})") from None
    plans = {}
    for g in GAMMAS:
        path = out_dir / f"{NAME}_plan_gamma{g:g}.csv"
        save_plan(path, results[g].plan)
        plans[f"{g:g}"] = str(path)
    pareto = out_dir / f"{NAME}_pareto.png"
    profiles = out_dir / f"{NAME}_profiles.png"
    ran = (
        f"experiment {NAME}: DP planner on route {route} "
        f"({(grid.s_m[-1] - grid.s_m[0]) / 1e3:.1f} km), against the traffic-flow profile; "
        f"gamma sweep {SWEEP[0]:g}-{SWEEP[-1]:g}"
    )
    worst = worst_case(rows, acceptance)
    _plot_pareto(pareto, sweep, base, f"{ran}\n{worst}")
    _plot_profiles(profiles, grid, base, results, ran)
    result = {
        "experiment": NAME,
        "route": str(inputs.route_path),
        "length_m": float(grid.s_m[-1] - grid.s_m[0]),
        "gamma_units": GAMMA_UNITS,
        "power_billed_at": "mean step speed (v + v_next) / 2",
        "rows": rows,
        "acceptance": acceptance,
        "withdrawn_checks": list(WITHDRAWN),
        "worst_case": worst,
        "paper_time_increase_at": _front_at(grid, base, sweep, -PAPER_IMPROVEMENT[10.0][1]),
        "front_at_30_pct_time_increase": _front_at(grid, base, sweep, 30.0),
        "sweep": sweep,
        "solve_s": solve_s,
        "pareto_png": str(pareto),
        "profiles_png": str(profiles),
        "plans": plans,
    }
    (out_dir / f"{NAME}.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def worst_case(rows: list[dict[str, Any]], acceptance: dict[str, bool]) -> str:
    """The improvement farthest from the paper's (in % points), and the failed checks (a
    withdrawn check that is off is named apart: it does not fail the experiment)."""
    worst = max(
        (
            (abs(r[f"{k}_pct"] - r[f"paper_{k}_pct"]), r["gamma"], k, r)
            for r in rows
            if r["profile"] == "improvement"
            for k in ("energy", "trip_time")
        ),
        key=lambda w: w[0],
    )
    _, gamma, key, r = worst
    if key == "energy":
        what = f"energy saving {r['energy_pct']:.1f} % (paper {r['paper_energy_pct']:.1f} %)"
    else:  # the table's trip time "improvement" is minus the increase
        what = f"trip time +{-r['trip_time_pct']:.1f} % (paper +{-r['paper_trip_time_pct']:.1f} %)"
    text = f"worst against the paper: gamma = {gamma:g}, {what}"
    failed = [k for k, ok in acceptance.items() if not ok and k not in WITHDRAWN]
    off = [k for k, ok in acceptance.items() if not ok and k in WITHDRAWN]
    text += f"; acceptance FAILED: {', '.join(failed)}" if failed else "; acceptance ok"
    return text + (f" (withdrawn, shown only: {', '.join(off)} off)" if off else "")


def render(result: dict[str, Any]) -> str:
    """The paper's table, ours beside the paper's values."""
    lines = [
        f"{'velocity profile':<26} {'energy [kWh]':>13} {'paper':>6}   "
        f"{'trip time [min]':>15} {'paper':>6}"
    ]
    for r in result["rows"]:
        label = r["profile"] if r["gamma"] is None else f"{r['profile']} (gamma={r['gamma']:g})"
        if r["profile"] == "improvement":
            label = f"improvement [%] (gamma={r['gamma']:g})"
            lines.append(
                f"{label:<26} {r['energy_pct']:>12.1f}% {r['paper_energy_pct']:>5.1f}%   "
                f"{r['trip_time_pct']:>14.1f}% {r['paper_trip_time_pct']:>5.1f}%"
            )
        else:
            lines.append(
                f"{label:<26} {r['energy_kwh']:>13.3f} {r['paper_energy_kwh']:>6.2f}   "
                f"{r['trip_time_min']:>15.1f} {r['paper_trip_time_min']:>6.1f}"
            )
    lines.append("")
    for key, ok in result["acceptance"].items():
        mark = "ok  " if ok else ("off " if key in WITHDRAWN else "FAIL")
        lines.append(
            f"{mark} {key}" + (" (withdrawn: shown, not judged)" if key in WITHDRAWN else "")
        )
    lines.append(result["worst_case"])
    paper_t = result["paper_time_increase_at"]
    if paper_t:
        lines.append(
            f"the paper's +{paper_t['trip_time_increase_pct']:.1f} % trip time is reached at "
            f"gamma = {paper_t['gamma']:.1f} here, saving {paper_t['energy_saving_pct']:.1f} %"
        )
    lines.append(f"pareto: {result['pareto_png']}")
    lines.append(f"profiles: {result['profiles_png']}")
    return "\n".join(lines)


def _plot_pareto(path: Path, sweep: list[dict[str, Any]], base: dp.Profile, caption: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    fig = Figure(figsize=(11, 5.2), layout=ConstrainedLayoutEngine(rect=(0.0, 0.07, 1.0, 0.93)))
    FigureCanvasAgg(fig)
    fig.suptitle("Energy against trip time: the DP planner's Pareto front", fontsize=12)
    fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=8.5)
    ax, rel = fig.subplots(1, 2)
    t = [r["trip_time_min"] for r in sweep]
    e = [r["energy_kwh"] for r in sweep]
    ax.plot(t, e, "o-", color="tab:red", label="DP optimum (labels: gamma)")
    for r in sweep:
        ax.annotate(
            f"{r['gamma']:g}",
            (r["trip_time_min"], r["energy_kwh"]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
    ax.plot([base.trip_time_s / 60.0], [base.energy_kwh], "s", color="k", label="traffic flow")
    ax.set_xlabel("trip time [min]")
    ax.set_ylabel("traction energy [kWh]")
    ax.set_title("absolute (this route)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    rel.plot(
        [r["trip_time_increase_pct"] for r in sweep],
        [r["energy_saving_pct"] for r in sweep],
        "o-",
        color="tab:red",
        label="this route (DP sweep)",
    )
    for r in sweep:
        if r["gamma"] in GAMMAS:  # the paper's two gammas, here, beside the paper's points
            rel.annotate(
                f"here {r['gamma']:g}",
                (r["trip_time_increase_pct"], r["energy_saving_pct"]),
                fontsize=7,
                xytext=(-8, 8),
                textcoords="offset points",
                ha="right",
                color="tab:red",
            )
    paper = list(PAPER_IMPROVEMENT.items())
    rel.plot(
        [-p[1][1] for p in paper],
        [p[1][0] for p in paper],
        "D",
        color="tab:blue",
        label="paper (its route)",
    )
    for g, (de, dt) in paper:
        rel.annotate(
            f"paper {g:g}", (-dt, de), fontsize=7, xytext=(3, -9), textcoords="offset points"
        )
    rel.axhline(40.0, color="0.6", lw=0.8, ls="--", label="acceptance: saving >= 40 %")
    rel.axvline(30.0, color="0.6", lw=0.8, ls=":", label="acceptance: time <= +30 %")
    rel.set_xlabel("trip time increase [%]")
    rel.set_ylabel("energy saving [%]")
    rel.set_title("relative to the traffic-flow profile (labels: gamma)")
    rel.grid(alpha=0.3)
    rel.legend(fontsize=8, loc="lower right")
    fig.savefig(path, dpi=110)


def _plot_profiles(
    path: Path,
    grid: dp.StageGrid,
    base: dp.Profile,
    results: dict[float, dp.DPResult],
    caption: str,
) -> None:
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    fig = Figure(figsize=(12, 6.6), layout=ConstrainedLayoutEngine(rect=(0.0, 0.07, 1.0, 0.93)))
    FigureCanvasAgg(fig)
    fig.suptitle("Speed profiles: traffic flow against the DP optimum", fontsize=12)
    km = grid.s_m / 1000.0
    kmh = 3.6
    # the worst case: where an optimal profile is farthest below the traffic flow's
    below = {g: (base.plan.v_ref_mps - r.plan.v_ref_mps) * kmh for g, r in results.items()}
    g_w = max(below, key=lambda g: float(np.max(below[g])))
    i_w = int(np.argmax(below[g_w]))
    worst = (
        f"largest slow-down: gamma = {g_w:g} at {km[i_w]:.2f} km, "
        f"{below[g_w][i_w]:.0f} km/h below the traffic-flow profile"
    )
    fig.text(0.5, 0.005, f"{caption}\n{worst}", ha="center", va="bottom", fontsize=8.5)
    ax, axg = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    ax.fill_between(
        km,
        grid.v_lo_mps * kmh,
        grid.v_hi_mps * kmh,
        color="0.9",
        step=None,
        label="bounds (after give-way)",
    )
    ax.plot(km, grid.v_max_mps * kmh, color="k", lw=0.7, label="v_max (traffic flow)")
    ax.plot(km, base.plan.v_ref_mps * kmh, color="tab:blue", lw=0.8, label="traffic-flow profile")
    for (g, r), c in zip(results.items(), ("tab:red", "tab:purple"), strict=False):
        ax.plot(km, r.plan.v_ref_mps * kmh, color=c, lw=1.0, label=f"optimal, gamma = {g:g}")
    ax.annotate(
        f"largest slow-down\n(gamma = {g_w:g})",
        (km[i_w], results[g_w].plan.v_ref_mps[i_w] * kmh),
        xytext=(0, -38),
        textcoords="offset points",
        ha="center",
        fontsize=8,
        arrowprops={"arrowstyle": "->", "lw": 0.8},
    )
    ax.set_ylabel("speed [km/h]")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.grid(alpha=0.3)
    axg.plot(km, 100.0 * grid.grade, color="tab:green", lw=0.8)
    axg.set_ylabel("grade [%]")
    axg.set_xlabel("distance along the route [km]")
    axg.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
