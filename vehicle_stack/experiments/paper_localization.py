"""``experiment paper-localization``: the paper's simulation table (Position RMSE).

Ten runs (seeds 1..N) of the ``paper-sim`` scenario, each simulated to a CAN log and
replayed through the stack; per run the RMSE of velocity integration (the paper's
baseline), of the default map-aided estimator and of the paper's EKF ([s, v] with
theta_m, ``estimator.kind = "ekf"``). Paper: 0.83 m vs 0.14 m on average.

As in the paper's simulation the map is the road itself (exact), and the matcher is told
so: no grade error of the map (``matching.map_grade_std = 0``; the default assumes 2 m
RMSE elevation data) and the long hills' tilt kept (``matching.detrend = false``; the
default removes it, as suits a map from elevation data, whose error over a window is
mostly a tilt).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vehicle_stack.config import Config
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.experiments.bound import replay_bound_rmse
from vehicle_stack.experiments.estimators import EXACT_MAP, PAPER_EKF
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.sim.export import simulate_to_log
from vehicle_stack.sim.run import drive
from vehicle_stack.sim.scenarios import build_scenario
from vehicle_stack.stack.replay import resolve_inputs, run_replay

NAME = "paper-localization"
PAPER_MEAN = {"rmse_vi_m": 0.83, "rmse_ekf_m": 0.14}


def run(out_dir: Path, runs: int | None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 10)
    default = Config(estimator=EXACT_MAP)
    paper = Config(estimator=PAPER_EKF)
    rows = []
    bar, _ = runs_progress(f"experiment {NAME}", n)
    with bar:
        for seed in range(1, n + 1):
            log = out_dir / f"paper-sim-{seed}.log"
            simulate_to_log("paper-sim", seed, log)
            bar.update_to(seed - 1 + 1 / 3)
            ours = run_replay(resolve_inputs(log, default), default)
            bar.update_to(seed - 1 + 2 / 3)
            theirs = run_replay(resolve_inputs(log, paper), paper)
            bar.update_to(seed)
            sc = build_scenario("paper-sim", seed)
            bound = replay_bound_rmse(sc, drive(sc))
            row: dict[str, Any] = {
                "run": seed,
                "rmse_vi_m": ours["dead_reckoning"]["rmse_m"],
                "rmse_ekf_m": ours["ekf"]["rmse_m"],
                "rmse_paper_ekf_m": theirs["ekf"]["rmse_m"],
                "final_vi_m": ours["dead_reckoning"]["final_error_m"],
                "final_ekf_m": ours["ekf"]["final_error_m"],
                "bound_rmse_m": bound,
            }
            row["efficiency"] = {
                name: row[key] / bound
                for name, key in (
                    ("velocity_integration", "rmse_vi_m"),
                    ("map_odometry", "rmse_ekf_m"),
                    ("paper_ekf", "rmse_paper_ekf_m"),
                )
            }
            rows.append(row)

    def mean(key: str) -> float:
        return sum(r[key] for r in rows) / len(rows)

    return {
        "experiment": NAME,
        "scenario": "paper-sim",
        "estimator": default.estimator.kind,
        "rows": rows,
        "mean_rmse_vi_m": mean("rmse_vi_m"),
        "mean_rmse_ekf_m": mean("rmse_ekf_m"),
        "mean_rmse_paper_ekf_m": mean("rmse_paper_ekf_m"),
        "mean_bound_rmse_m": mean("bound_rmse_m"),
        "mean_efficiency": {
            name: sum(r["efficiency"][name] for r in rows) / len(rows)
            for name in rows[0]["efficiency"]
        },
        "paper": PAPER_MEAN,
        "logs": str(out_dir),
    }


def render(result: dict[str, Any]) -> str:
    lines = [
        f"Position RMSE [m] on paper-sim ({result['estimator']} is the stack's estimator)",
        f"{'run':>4} {'velocity integration':>21} {result['estimator']:>14} {'paper EKF':>10}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['run']:>4} {r['rmse_vi_m']:>21.2f} {r['rmse_ekf_m']:>14.2f} "
            f"{r['rmse_paper_ekf_m']:>10.2f}"
        )
    lines.append(
        f"{'mean':>4} {result['mean_rmse_vi_m']:>21.2f} {result['mean_rmse_ekf_m']:>14.2f} "
        f"{result['mean_rmse_paper_ekf_m']:>10.2f}"
    )
    lines.append(
        f"paper: velocity integration {PAPER_MEAN['rmse_vi_m']} m, EKF {PAPER_MEAN['rmse_ekf_m']} m"
    )
    return "\n".join(lines)
