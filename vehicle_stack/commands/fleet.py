"""``vehicle-stack fleet``: many drives replayed on Dask, one task each, a results table
(Parquet + CSV), a report PNG and regression against a baseline table
(``fleet replay``); ``fleet baseline-set`` makes a ready baseline set.

Exit codes: 0 all drives replayed and no regression; 1 a regression against
``--baseline``; 3 some drives failed (their rows say why); 130 interrupted (the rows
finished so far are written); 2 bad input (no drives, unreachable scheduler)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, positive_float, positive_int
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers
    from vehicle_stack.fleet.drives import Drive

EXIT_REGRESSION = 1
EXIT_FAILED = 3
EXIT_INTERRUPTED = 130


def _add_cluster_options(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=2, help="LocalCluster processes (2)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing cluster")
    p.add_argument("--record", action="store_true", help="each drive's MCAP too")
    p.add_argument(
        "--timeout-s", type=positive_float, help="a drive's replay is cancelled after this"
    )
    add_json(p)


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("fleet", help="replay many drives on Dask; regression")
    sub = p.add_subparsers(dest="fleet_command", required=True)
    r = sub.add_parser("replay", help="every drive of a folder, glob or CSV list")
    r.add_argument("drives", help="folder or glob of logs, or a CSV with a log column")
    r.add_argument("--out", required=True, help="DIR: fleet.parquet/.csv/.png, drives/NAME/")
    _add_cluster_options(r)
    r.add_argument("--baseline", metavar="TABLE", help="compare with this table (.parquet/.csv)")
    r.add_argument(
        "--update-baseline",
        action="store_true",
        help="write this run's table as the baseline (--baseline, else DIR/baseline.parquet)",
    )
    r.set_defaults(func=run_replay)
    b = sub.add_parser("baseline-set", help="bundled + N seeded simulated drives, replayed")
    b.add_argument("dir", help="output DIR: the drives, their replays, baseline.parquet")
    b.add_argument(
        "--drives", type=positive_int, required=True, help="simulated drives (seeds 1..N)"
    )
    b.add_argument("--scenario", default="paper-sim", help="of the simulated drives")
    b.add_argument("--no-bundled", action="store_true", help="without the drives in replay/")
    _add_cluster_options(b)
    b.set_defaults(func=run_baseline_set)


def _progress_bar(total: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="drive", file=sys.stderr, desc="fleet", mininterval=0.5)


def fleet_json(
    args: argparse.Namespace,
    drives: list[Drive],
    out: Path,
    baseline: Path | None,
    update_baseline: bool,
) -> dict[str, Any]:
    from vehicle_stack.fleet.regression import compare, diff_table, reference_diffs
    from vehicle_stack.fleet.report import write_report
    from vehicle_stack.fleet.runner import FleetRun, run_fleet
    from vehicle_stack.fleet.table import normalize, outcome_row, read_table, write_table
    from vehicle_stack.fleet.task import Outcome

    if args.workers is not None and args.workers < 1:
        raise InputError("fleet: --workers must be >= 1")
    if args.timeout_s is not None and not args.timeout_s > 0:
        raise InputError("fleet: --timeout-s must be > 0")
    base_rows = read_table(baseline) if baseline is not None and not update_baseline else None
    out.mkdir(parents=True, exist_ok=True)
    bars: list[Any] = []  # the progress bar, once the cluster is up
    failed = 0

    def on_start(run: FleetRun) -> None:
        bars.append(_progress_bar(len(drives)))

    def on_outcome(outcome: Outcome) -> None:
        nonlocal failed
        failed += not outcome.ok
        bars[0].set_postfix(failed=failed, refresh=False)
        bars[0].update(1)

    try:
        run = run_fleet(
            drives,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            record=args.record,
            timeout_s=args.timeout_s,
            on_outcome=on_outcome,
            on_start=on_start,
        )
    finally:
        for bar in bars:
            bar.close()
    rows = normalize(outcome_row(o) for o in run.outcomes)
    result: dict[str, Any] = {
        "drives": len(drives),
        "replayed": sum(1 for r in rows if r["ok"]),
        "failed": {str(r["drive"]): r["error"] for r in rows if not r["ok"]},
        "interrupted": run.interrupted,
        "workers": run.workers,
        "scheduler": run.scheduler,
        "wall_s": run.wall_s,
    }
    if rows:
        parquet, csv_path = write_table(rows, out / "fleet")
        result["table"], result["csv"] = str(parquet), str(csv_path)
        result["report"] = str(write_report(rows, out / "fleet.png"))
    exit_code = 0
    references = {d.name: d.reference for d in drives if d.reference is not None}
    if (base_rows is not None or references) and not run.interrupted:
        diffs = compare(base_rows, rows) if base_rows is not None else []
        diffs += reference_diffs(references, rows)
        if base_rows is not None:
            result["baseline"] = str(baseline)
        result["regressions"] = [d.__dict__ for d in diffs]
        if diffs:
            print(diff_table(diffs), file=sys.stderr)
            exit_code = EXIT_REGRESSION
    if update_baseline and rows and not run.interrupted:
        target = baseline or out / "baseline.parquet"
        write_table(rows, target.with_suffix(""))  # TABLE.parquet and TABLE.csv
        result["baseline_written"] = str(target.with_suffix(".parquet"))
    if result["failed"]:
        exit_code = EXIT_FAILED
    if run.interrupted:
        exit_code = EXIT_INTERRUPTED
    result["exit_code"] = exit_code
    return result


def run_replay(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.fleet.drives import find_drives

    drives = find_drives(args.drives)
    baseline = Path(args.baseline) if args.baseline else None
    return fleet_json(args, drives, Path(args.out), baseline, args.update_baseline)


def run_baseline_set(args: argparse.Namespace) -> dict[str, Any]:
    """Simulated drives (seeds 1..N) beside the bundled ones, listed in DIR/drives.csv,
    replayed into DIR/run/, their table written as DIR/baseline.parquet (and .csv)."""
    import csv

    from vehicle_stack.fleet.drives import find_drives
    from vehicle_stack.sim.export import simulate_to_log

    if args.drives < 0:
        raise InputError("fleet baseline-set: --drives must be >= 0")
    folder = Path(args.dir)
    logs: list[Path] = []
    if not args.no_bundled:
        bundled = Path(__file__).resolve().parents[1] / "data" / "replay"
        logs += [d.log.resolve() for d in find_drives(str(bundled))]
    for seed in range(1, args.drives + 1):
        log = folder / "sim" / f"{args.scenario}-seed{seed}.log"
        if not log.exists():
            simulate_to_log(args.scenario, seed, log)
        logs.append(log.resolve())
    if not logs:
        raise InputError("fleet baseline-set: no drives (--drives 0 with --no-bundled)")
    folder.mkdir(parents=True, exist_ok=True)
    listing = folder / "drives.csv"
    with listing.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["log"])
        writer.writerows([str(p)] for p in logs)
    drives = find_drives(str(listing))
    result = fleet_json(args, drives, folder / "run", folder / "baseline.parquet", True)
    return {"drives_csv": str(listing), **result}
