"""``vehicle-stack report RUN.mcap``: plots of a run, from its MCAP."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("report", help="plots of a run, from its MCAP")
    p.add_argument("mcap", metavar="RUN.mcap", help="a recording (record, replay --record, demo)")
    p.add_argument("--out", required=True, metavar="PNG", help="the figure to write")
    p.add_argument(
        "--drive",
        metavar="TEXT",
        help="the drive, for the title (default: LOG, profile P from a summary.json beside it)",
    )
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.telemetry.report import make_report

    return make_report(Path(args.mcap), Path(args.out), args.drive)
