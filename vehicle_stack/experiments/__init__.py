"""Reproductions of the paper's results: ``vehicle-stack experiment NAME``.

An experiment is a ``run(out_dir, runs) -> dict`` (its JSON, with ``rows`` as in the
paper's table) and a ``render(result) -> str`` (the table printed without ``--json``).
One that takes explicit seeds (``seeds = True``) has ``run(out_dir, runs, seeds)``.
Register new ones in ``EXPERIMENTS``; the modules are imported only when run.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError

DEFAULT_OUT = Path("out/experiments")


@dataclass(frozen=True)
class Experiment:
    module: str  # vehicle_stack.experiments.<module> with run() and render()
    summary: str
    seeds: bool = False  # run() takes a list of seeds (``--seeds``)


EXPERIMENTS: dict[str, Experiment] = {
    "paper-localization": Experiment(
        "paper_localization", "simulation table: position RMSE, velocity integration vs EKF"
    ),
    "paper-planner": Experiment(
        "paper_planner", "DP Results table: traffic flow vs optimal (gamma = 10, 0.1), Pareto"
    ),
    "paper-offset": Experiment(
        "paper_offset", "energy with the true position vs 60 m ahead; truth/estimate/DR"
    ),
    "global-start": Experiment(
        "global_start", "no position known: whole-map match, distance to lock and to < 5 m"
    ),
    "bound": Experiment(
        "bound",
        "RMSE against the PCRLB of position: efficiency of each estimator, sigma / bound",
        seeds=True,
    ),
    "map-assess": Experiment(
        "map_assess",
        "map assess's predicted sigma after 1 km against 20 simulated outages' RMSE",
        seeds=True,
    ),
    "dp-optimum": Experiment(
        "dp_optimum", "DP planner against its converged optimum: energy gap, solve time, fronts"
    ),
    "outage": Experiment(
        "outage",
        "GPS lost at a known position: map-aided vs velocity integration, 1-3 km",
        seeds=True,
    ),
    "track-outage": Experiment(
        "track_outage",
        "the held-out check's path: a car's log, map build from its GNSS track, --reference",
        seeds=True,
    ),
}


def output_and_runs(out_dir: Path, name: str, runs: int | None, default: int) -> tuple[Path, int]:
    """An experiment's own folder below ``out_dir`` (created) and its number of runs."""
    n = default if runs is None else runs
    if n < 1:
        raise InputError("--runs must be >= 1")
    folder = out_dir / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder, n


def run_experiment(
    name: str, out_dir: Path, runs: int | None = None, seeds: list[int] | None = None
) -> dict[str, Any]:
    experiment = EXPERIMENTS[name]
    if seeds is not None and not experiment.seeds:
        raise InputError(f"experiment {name} takes no --seeds (use --runs)")
    mod = importlib.import_module(f"vehicle_stack.experiments.{experiment.module}")
    result: dict[str, Any] = (
        mod.run(out_dir, runs, seeds) if experiment.seeds else mod.run(out_dir, runs)
    )
    return result


def render_experiment(name: str, result: dict[str, Any]) -> str:
    mod = importlib.import_module(f"vehicle_stack.experiments.{EXPERIMENTS[name].module}")
    text: str = mod.render(result)
    return text
