"""``vehicle-stack bench``: the issue-7 benchmark suite (``vehicle_stack.bench.suite``).

The benchmarks are the subpackage ``vehicle_stack.bench``, imported by name, and the suite
runs each as ``python -m vehicle_stack.bench.NAME``. A top-level ``bench`` package of the
checkout would be importable only with the checkout on ``sys.path``, which neither the
``vehicle-stack`` script (the editable install maps ``vehicle_stack`` alone) nor a run from
another directory has: it would need the path insert and file loading this replaces. They
need nothing beyond the package's own dependencies. The results JSON stays the source
checkout's ``bench/results.json`` (the default ``--out``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("bench", help="the benchmark suite: each figure with its baseline")
    p.add_argument("--quick", action="store_true", help="short variant (fewer repeats)")
    p.add_argument("--only", help="comma-separated figures (default: all)")
    p.add_argument("--out", help="results JSON to write (default: bench/results.json)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    from vehicle_stack.bench import suite

    if args.out is None and not suite.RESULTS.parent.is_dir():
        here = suite.RESULTS.parent
        raise InputError(f"{here}: no bench/ here (not a source checkout): give --out")
    out = Path(args.out) if args.out else suite.RESULTS
    only = [n for n in (args.only or "").split(",") if n]
    try:
        result = suite.run(args.quick, only, out)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if args.json:
        return result
    print(suite.table(result))
    return None
