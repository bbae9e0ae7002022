"""Benchmark: fleet replay on Dask, 1 and 2 workers side by side in one run.

N simulated drives of 2 minutes each (paper-sim, seeds 1..4, each log cut to its first
120 s: real logs; the drives are copies of these four under their own names), replayed by
``fleet.runner.run_fleet`` on a ``LocalCluster`` of 1, then 2 single-threaded worker
processes (127.0.0.1, no dashboard). Figures:

- throughput (drives per second, from the cluster being up to the last drive's result)
  with 2 workers over 1 worker (target >= 1.7x);
- scheduler overhead per task: the median gap on a worker between the end of one task
  and the start of the next (scheduler, client round trip, (de)serialisation), and Dask's
  own per-task cost on 200 no-op tasks (target <= 50 ms);
- each worker's memory (RSS after each task) across its tasks: growth from its second task
  to its last (the first imports the stack), target flat (<= 10 % or 20 MB).

Usage: ``python -m vehicle_stack.bench.fleet [--quick]`` (quick: 8 drives of 30 s).
"""

from __future__ import annotations

import itertools
import json
import shutil
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.bench import benchlib
from vehicle_stack.fleet.drives import Drive
from vehicle_stack.fleet.runner import FleetRun, open_client, run_fleet
from vehicle_stack.fleet.task import Outcome
from vehicle_stack.sim.export import simulate_to_log

SEEDS = (1, 2, 3, 4)


def make_drives(folder: Path, n: int, seconds: float) -> list[Drive]:
    """``n`` drives: the first ``seconds`` of paper-sim logs (seeds 1..4), each with its
    manifest, map and route."""
    sources = []
    for seed in SEEDS[: max(1, min(n, len(SEEDS)))]:
        full = folder / "sim" / f"seed{seed}.log"
        simulate_to_log("paper-sim", seed, full)
        with full.open() as f:
            lines = f.readlines()
        t0 = float(lines[0].split()[0].strip("()"))
        sources.append(
            (full, [ln for ln in lines if float(ln.split()[0].strip("()")) - t0 < seconds])
        )
    drives = []
    for i in range(n):
        full, lines = sources[i % len(sources)]
        name = f"d{i:03d}"
        log = folder / "drives" / f"{name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text("".join(lines))
        manifest = json.loads(full.with_name(full.stem + ".manifest.json").read_text())
        for key in ("map", "route"):
            target = log.parent / f"{full.stem}.{key}.csv"
            if not target.exists():
                shutil.copy(full.parent / manifest[key], target)
            manifest[key] = target.name
        manifest.update(log=log.name, frames=len(lines))
        log.with_name(f"{name}.manifest.json").write_text(json.dumps(manifest))
        drives.append(Drive(name=name, log=log))
    return drives


def gaps_s(outcomes: list[Outcome]) -> list[float]:
    """On each worker, the idle time between one task's end and the next one's start."""
    by_worker: dict[str, list[Outcome]] = defaultdict(list)
    for o in outcomes:
        by_worker[o.worker].append(o)
    gaps = []
    for tasks in by_worker.values():
        tasks.sort(key=lambda o: o.started_unix)
        gaps += [b.started_unix - a.finished_unix for a, b in itertools.pairwise(tasks)]
    return gaps


def memory(outcomes: list[Outcome]) -> dict[str, dict[str, float]]:
    by_worker: dict[str, list[Outcome]] = defaultdict(list)
    for o in sorted(outcomes, key=lambda o: o.started_unix):
        by_worker[o.worker].append(o)
    out = {}
    for w, tasks in by_worker.items():
        rss = [o.worker_rss_mb for o in tasks]
        steady = rss[1:] or rss
        out[w] = {
            "tasks": len(rss),
            "first_mb": rss[0],
            "second_mb": steady[0],
            "last_mb": rss[-1],
            "max_mb": max(rss),
            "growth_mb": steady[-1] - steady[0],
        }
    return out


def one(drives: list[Drive], out: Path, workers: int) -> dict[str, Any]:
    up: list[float] = []

    def on_start(run: FleetRun) -> None:
        up.append(time.perf_counter())

    done: list[float] = []
    run = run_fleet(
        drives,
        out,
        workers=workers,
        on_start=on_start,
        on_outcome=lambda o: done.append(time.perf_counter()),
    )
    failed = [o.drive for o in run.outcomes if not o.ok]
    if failed:
        raise RuntimeError(f"drives failed: {failed}")
    span = done[-1] - up[0]
    gaps = gaps_s(run.outcomes)
    return {
        "workers": workers,
        "drives": len(drives),
        "span_s": span,
        "drives_per_s": len(drives) / span,
        "task_wall_s_mean": float(np.mean([o.task_wall_s for o in run.outcomes])),
        "gap_ms_p50": float(np.median(gaps) * 1e3) if gaps else 0.0,
        "gap_ms_max": float(np.max(gaps) * 1e3) if gaps else 0.0,
        "memory": memory(run.outcomes),
        "sha256": sorted({str(o.replay["commands_sha256"]) for o in run.outcomes if o.replay}),
    }


def noop(i: int) -> int:
    return i


def dask_noop_ms(n: int = 200) -> float:
    """Dask's per-task cost: n no-op tasks on a 1-worker LocalCluster, wall per task."""
    client = open_client(1, None)
    try:
        client.submit(noop, -1, pure=False).result()
        t0 = time.perf_counter()
        client.gather(client.map(noop, range(n), pure=False))
        return (time.perf_counter() - t0) / n * 1e3
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    n, seconds = (8, 30.0) if args.quick else (40, 120.0)
    with tempfile.TemporaryDirectory() as tmp:
        drives = make_drives(Path(tmp), n, seconds)
        runs = {w: one(drives, Path(tmp) / f"out{w}", w) for w in (1, 2)}
    noop_ms = dask_noop_ms()
    ratio = runs[2]["drives_per_s"] / runs[1]["drives_per_s"]
    overhead_ms = max(runs[1]["gap_ms_p50"], runs[2]["gap_ms_p50"])
    growth = [m for r in runs.values() for m in r["memory"].values()]
    worst_growth = max(g["growth_mb"] for g in growth)
    flat = all(g["growth_mb"] <= max(20.0, 0.1 * g["second_mb"]) for g in growth)
    identical = runs[1]["sha256"] == runs[2]["sha256"]
    rows = [
        benchlib.row(
            "fleet replay throughput, 2 workers over 1 (2-core machine)",
            runs[2]["drives_per_s"],
            "drives/s",
            "1 worker",
            runs[1]["drives_per_s"],
            ">= 1.7x the 1-worker throughput",
            ratio >= 1.7,
            True,
            f"{n} drives of {seconds:.0f} s; load {benchlib.machine()['load_avg_1min']:.1f}",
        ),
        benchlib.row(
            "fleet scheduler overhead per task (median gap between a worker's tasks)",
            overhead_ms,
            "ms",
            "Dask no-op task",
            noop_ms,
            "<= 50 ms a task",
            overhead_ms <= 50.0,
            False,
            f"max gap {max(r['gap_ms_max'] for r in runs.values()):.1f} ms",
        ),
        benchlib.row(
            "fleet worker memory growth across its tasks (2nd to last)",
            max(worst_growth, 1e-3),
            "MB",
            "",
            None,
            "flat (<= 10 % or 20 MB)",
            flat,
            False,
            "RSS after each task",
        ),
    ]
    benchlib.emit(
        {
            "figure": "fleet",
            "runs": {str(k): v for k, v in runs.items()},
            "throughput_ratio": ratio,
            "dask_noop_ms": noop_ms,
            "same_hashes_1_and_2_workers": identical,
            "rows": rows,
        }
    )


if __name__ == "__main__":
    main()
