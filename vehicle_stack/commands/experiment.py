"""``vehicle-stack experiment NAME``: one of the paper's results (``experiments/``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, positive_int
from vehicle_stack.experiments import DEFAULT_OUT, EXPERIMENTS

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("experiment", help="reproduce one of the paper's results")
    p.add_argument("name", choices=sorted(EXPERIMENTS), help="the experiment")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output dir (default {DEFAULT_OUT})")
    p.add_argument("--runs", type=positive_int, help="repeats, for experiments that have them")
    p.add_argument(
        "--seeds",
        type=seed_list,
        help="seeds to run, e.g. 1-10 or 11-20 or 1,4,7 (experiments that take them: "
        "outage, track-outage, bound, map-assess)",
    )
    add_json(p)
    p.set_defaults(func=run)


def seed_list(text: str) -> list[int]:
    """``1-10``, ``3`` or ``1,4,7-9``: the seeds, in the order given (each >= 0)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            first, last = int(lo), int(hi or lo)
            if first < 0 or last < first:
                raise ValueError(part)
            seeds.extend(range(first, last + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a seed list: {text!r} (e.g. 1-10)") from None
    return seeds


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    from vehicle_stack.experiments import render_experiment, run_experiment

    # seeds only when given: run_experiment(name, out, runs) stays the call without them
    seeds = {} if args.seeds is None else {"seeds": args.seeds}
    result = run_experiment(args.name, Path(args.out), args.runs, **seeds)
    withdrawn = result.get("withdrawn_checks", ())  # shown, not judged
    failed = [k for k, ok in result.get("acceptance", {}).items() if not ok and k not in withdrawn]
    if failed:  # the result is printed all the same; the exit code says it failed
        args.exit_code = 1
        print(
            f"vehicle-stack: experiment {args.name}: acceptance failed: {', '.join(failed)}",
            file=sys.stderr,
        )
    if args.json:
        return result
    print(render_experiment(args.name, result))
    return None
