"""``experiment global-start``: the estimator started with no position known (beyond the
paper), on ``hilly-drive``.

Seeds 1..N (default 3) of the 12 km drive, each log entered at 0, 300 and 600 s with
``estimator.start = "global"``: the distance driven until the whole-map match locates the
vehicle, the error then, the distance until the error is first below 5 m, and the RMSE
from the lock on, all against the reference unit.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.io.logs import read_log
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.messages import ReferencePosition
from vehicle_stack.sim.export import simulate_to_log
from vehicle_stack.stack.build import StackInputs, build_pipeline
from vehicle_stack.stack.replay import resolve_inputs

NAME = "global-start"
ENTRIES_S = (0.0, 300.0, 600.0)
CONVERGED_M = 5.0


def run(out_dir: Path, runs: int | None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 3)
    config = Config()
    config = replace(config, estimator=replace(config.estimator, start="global"))
    rows = []
    bar, _ = runs_progress(f"experiment {NAME}", n * len(ENTRIES_S))
    with bar:
        for seed in range(1, n + 1):
            log = out_dir / f"hilly-drive-{seed}.blf"
            if not log.exists():
                simulate_to_log("hilly-drive", seed, log)
            for entry in ENTRIES_S:
                rows.append({"run": seed, "entered_at_s": entry, **drive(log, entry, config)})
                bar.advance()
    located = [r["located_after_m"] for r in rows if r["located_after_m"] is not None]
    return {
        "experiment": NAME,
        "scenario": "hilly-drive",
        "estimator": config.estimator.kind,
        "rows": rows,
        "located": len(located),
        "max_located_after_m": max(located) if located else None,
        "logs": str(out_dir),
    }


def drive(log: Path, entry_s: float, config: Config) -> dict[str, Any]:
    """Replay the log from ``entry_s`` on; errors at each reference frame."""
    inputs = resolve_inputs(log, config)
    refs: list[ReferencePosition] = []

    def collect(_topic: str, m: object) -> None:
        if isinstance(m, ReferencePosition):
            refs.append(m)

    # estimation only (no route: no control)
    pipeline = build_pipeline(config, StackInputs(inputs.codec, inputs.grade_map), publish=collect)
    errors = pipeline.ekf_errors.errors
    trace: list[tuple[float, float, bool]] = []  # s_ref, error, located
    t0 = None
    for frame in read_log(inputs.log):
        t0 = frame.timestamp if t0 is None else t0
        if frame.timestamp - t0 < entry_s:
            continue
        n = len(errors)
        pipeline.process(frame)
        if len(errors) > n:
            trace.append((refs[-1].s_m, errors[-1], pipeline.estimator.located))
    if not trace:
        raise InputError(f"{log}: no reference positions after {entry_s} s")
    return summarize(np.asarray(trace, dtype=float))


def summarize(trace: np.ndarray) -> dict[str, Any]:
    """Distances from the entry point: to the lock, to the first error below 5 m."""
    s, e, located = trace[:, 0], trace[:, 1], trace[:, 2] > 0
    start = float(s[0])
    lock = np.flatnonzero(located)
    good = np.flatnonzero(located & (np.abs(e) < CONVERGED_M))
    return {
        "start_s_m": start,
        "located_after_m": float(s[lock[0]] - start) if lock.size else None,
        "error_at_lock_m": float(e[lock[0]]) if lock.size else None,
        "below_5m_after_m": float(s[good[0]] - start) if good.size else None,
        "rmse_after_lock_m": float(np.sqrt(np.mean(e[lock[0] :] ** 2))) if lock.size else None,
        "final_error_m": abs(float(e[-1])),
    }


def _m(x: float | None) -> str:
    return "-" if x is None else f"{x:.0f}"


def render(result: dict[str, Any]) -> str:
    lines = [
        f"Global start on hilly-drive ({result['estimator']}): distances from the entry point",
        f"{'run':>4} {'entered s':>10} {'located after m':>16} {'error m':>8} "
        f"{'< 5 m after m':>14} {'RMSE m':>7} {'final m':>8}",
    ]
    for r in result["rows"]:
        err = "-" if r["error_at_lock_m"] is None else f"{abs(r['error_at_lock_m']):.1f}"
        lines.append(
            f"{r['run']:>4} {r['entered_at_s']:>10.0f} {_m(r['located_after_m']):>16} "
            f"{err:>8} {_m(r['below_5m_after_m']):>14} {_m(r['rmse_after_lock_m']):>7} "
            f"{r['final_error_m']:>8.1f}"
        )
    return "\n".join(lines)
