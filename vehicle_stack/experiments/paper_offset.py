"""``experiment paper-offset``: the cost of a position error (the paper's Control Results).

The paper: on 8500-9500 m of its route, the MPC uses what the map says 60 m ahead of the
true position, and the energy grows from 0.20 to 0.23 kWh (+15 %). Here: the bundled
``urban-12km`` route, its DP plan at gamma = 10, the whole stack in closed loop
(``sim/closed_loop.py``). The stretch is driven from 8000 m (the first 500 m bring both
runs to their own steady behaviour) and the energy is counted from 8500 m to 9500 m.

Beyond the paper: the whole route with the controller's position from the truth, from
the stack's estimator (config ``estimator.kind``) and from velocity integration, energy
and tracking RMSE of v against v_ref(true s) each.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from vehicle_stack.config import Config
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.sim.closed_loop import (
    ClosedLoopRun,
    plan_for,
    run_closed_loop,
    summarize,
    urban_scenario,
)

NAME = "paper-offset"
SEGMENT = (8500.0, 9500.0)
WARM_UP_M = 500.0
OFFSET_M = 60.0
PAPER = {"true position": 0.20, "60 m ahead": 0.23}
GAMMA = 10.0


def _row(run: ClosedLoopRun, config: Config, s_from: float, s_to: float) -> dict[str, Any]:
    r = summarize(run, config)
    return {
        "energy_kwh": run.energy_kwh(s_from, s_to),
        "tracking_rmse_mps": run.tracking_rmse(s_from, s_to),
        "time_s": float(run.t[(run.s >= s_from) & (run.s < s_to)].size * 0.01),
        "max_abs_u_n": r["max_abs_u_n"],
        "max_du_dt_n_per_s": r["max_du_dt_n_per_s"],
        "modes": r["modes"],
        "wall_s": run.wall_s,
    }


def run(out_dir: Path, runs: int | None = None, seed: int = 1) -> dict[str, Any]:
    del runs  # one seeded run of each
    config = Config()
    scenario = urban_scenario(seed)
    plan = plan_for(scenario, GAMMA)
    wall0 = time.perf_counter()
    lo, hi = SEGMENT
    seg: dict[str, dict[str, Any]] = {}
    bar, of_run = runs_progress(f"experiment {NAME}", 5)  # closed-loop runs
    with bar:
        for i, (label, offset) in enumerate((("true position", 0.0), ("60 m ahead", OFFSET_M))):
            r = run_closed_loop(
                scenario,
                config,
                plan,
                "truth",
                offset,
                s_start=lo - WARM_UP_M,
                s_end=hi,
                progress=of_run(i),
            )
            seg[label] = {**_row(r, config, lo, hi), "paper_energy_kwh": PAPER[label]}
        e_true, e_off = seg["true position"]["energy_kwh"], seg["60 m ahead"]["energy_kwh"]
        increase = 100.0 * (e_off / e_true - 1.0)
        rows = [{"position": k, **v} for k, v in seg.items()]
        rows.append({"position": "increase [%]", "energy_pct": increase, "paper_energy_pct": 15.0})

        whole: dict[str, dict[str, Any]] = {}
        for i, pos in enumerate(("truth", "estimate", "dead_reckoning"), start=2):
            r = run_closed_loop(scenario, config, plan, pos, progress=of_run(i))
            s = summarize(r, config)
            whole[pos] = {
                "energy_kwh": s["energy_kwh"],
                "tracking_rmse_mps": s["tracking_rmse_mps"],
                "trip_time_s": s["trip_time_s"],
                "final_s_m": s["final_s_m"],
                "max_abs_u_n": s["max_abs_u_n"],
                "max_du_dt_n_per_s": s["max_du_dt_n_per_s"],
                "within_limits": s["within_limits"],
                "modes": s["modes"],
                "estimator_errors": s["estimator_errors"],
                "dead_reckoning_errors": s["dead_reckoning_errors"],
                "wall_s": s["wall_s"],
            }
    e_t = whole["truth"]["energy_kwh"]
    for w in whole.values():
        w["energy_vs_truth_pct"] = 100.0 * (w["energy_kwh"] / e_t - 1.0)
    est_off = abs(whole["estimate"]["energy_vs_truth_pct"])
    dr_off = abs(whole["dead_reckoning"]["energy_vs_truth_pct"])
    rate = config.safety.rate_limit_n_per_s
    acceptance = {
        "offset costs >= 5 % more energy on the segment": increase >= 5.0,
        "estimator's energy within 2 % of the true-position run": est_off <= 2.0,
        "dead reckoning further off than the estimator": dr_off > est_off,
        "tracking RMSE <= 0.5 m/s with the true position": whole["truth"]["tracking_rmse_mps"]
        <= 0.5,
        "commands within the limits and the rate limit": all(
            w["within_limits"] and w["max_du_dt_n_per_s"] <= rate + 0.5 / config.mpc.ts_s
            for w in whole.values()
        ),
    }
    result: dict[str, Any] = {
        "route": scenario.name,
        "seed": seed,
        "gamma": GAMMA,
        "estimator": config.estimator.kind,
        "segment_m": list(SEGMENT),
        "offset_m": OFFSET_M,
        "rows": rows,
        "whole_route": whole,
        "acceptance": acceptance,
        "wall_s": time.perf_counter() - wall0,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{NAME}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    result["out"] = str(path)
    return result


def render(result: dict[str, Any]) -> str:
    lo, hi = result["segment_m"]
    lines = [f"segment {lo:.0f}-{hi:.0f} m of {result['route']} (DP plan, gamma = 10)"]
    head = f"{'controller position':<22} {'energy [kWh]':>13} {'paper':>6} {'RMSE [m/s]':>11}"
    lines.append(head)
    for r in result["rows"]:
        if "energy_pct" in r:
            lines.append(
                f"{r['position']:<22} {r['energy_pct']:>12.1f}% {r['paper_energy_pct']:>5.1f}%"
            )
        else:
            lines.append(
                f"{r['position']:<22} {r['energy_kwh']:>13.3f} {r['paper_energy_kwh']:>6.2f} "
                f"{r['tracking_rmse_mps']:>11.3f}"
            )
    lines.append("")
    lines.append(
        f"whole route ({result['estimator']} estimator)   energy [kWh]  vs truth   "
        "RMSE [m/s]  trip [s]"
    )
    for pos, w in result["whole_route"].items():
        lines.append(
            f"{pos:<32} {w['energy_kwh']:>12.3f} {w['energy_vs_truth_pct']:>8.1f}% "
            f"{w['tracking_rmse_mps']:>11.3f} {w['trip_time_s']:>9.0f}"
        )
    lines.append("")
    for key, ok in result["acceptance"].items():
        lines.append(f"{'ok  ' if ok else 'FAIL'} {key}")
    return "\n".join(lines)
