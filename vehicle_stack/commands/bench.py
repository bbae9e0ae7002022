"""``vehicle-stack bench``: the issue-7 benchmark suite (bench/suite.py of a source
checkout)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("bench", help="the benchmark suite: each figure with its baseline")
    p.add_argument("--quick", action="store_true", help="short variant (fewer repeats)")
    p.add_argument("--only", help="comma-separated figures (default: all)")
    p.add_argument("--out", help="results JSON to write (default: bench/results.json)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    """The issue-7 benchmark suite (bench/suite.py of a source checkout)."""
    import importlib.util

    suite_py = Path(__file__).resolve().parents[2] / "bench" / "suite.py"
    if not suite_py.is_file():
        raise InputError(f"{suite_py}: no bench/ here: run from a source checkout")
    sys.path.insert(0, str(suite_py.parent))  # the scripts import bench/benchlib.py
    spec = importlib.util.spec_from_file_location("vehicle_stack_bench_suite", suite_py)
    assert spec is not None and spec.loader is not None
    suite = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(suite)
    only = [n for n in (args.only or "").split(",") if n]
    try:
        out = Path(args.out) if args.out else suite_py.parent / "results.json"
        result: dict[str, Any] = suite.run(args.quick, only, out)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if args.json:
        return result
    print(suite.table(result))
    return None
