"""``vehicle-stack record``: Zenoh to MCAP until SIGINT/SIGTERM (the exit JSON is always
printed)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import positive_float

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("record", help="Zenoh to MCAP until SIGINT/SIGTERM")
    p.add_argument("--out", required=True, metavar="F.mcap", help="the MCAP file to write")
    p.add_argument("--connect", action="append", metavar="EP", help="endpoint (repeatable)")
    p.add_argument("--listen", action="append", metavar="EP", help="endpoint (repeatable)")
    p.add_argument("--key", help="key expression (default: config, vehicle/**)")
    p.add_argument(
        "--flush-s", type=positive_float, help="flush period, s (default 0.5, at most 1)"
    )
    p.add_argument(
        "--rotate-mb", type=positive_float, help="start NAME.001.mcap, ... past this size"
    )
    p.add_argument(
        "--rotate-s", type=positive_float, help="start a new file after this many seconds"
    )
    p.add_argument(
        "--status-s",
        type=float,
        default=10.0,
        metavar="S",
        help="a status line on stderr every S seconds (default 10; 0: none)",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        metavar="PID",
        help="also stop (finishing the file) once process PID is no longer this one's parent",
    )
    p.add_argument("--config", help="stack config TOML (the telemetry section)")
    p.add_argument("--json", action="store_true", help="(the exit JSON is always printed)")
    p.set_defaults(func=run, json=True)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.config import load_config
    from vehicle_stack.telemetry.recorder import record

    tel = load_config(Path(args.config) if args.config else None).telemetry
    return record(
        Path(args.out),
        args.key or tel.recorder_key,
        args.listen or [],
        args.connect or ([] if args.listen else list(tel.recorder_connect)),
        args.flush_s if args.flush_s is not None else tel.flush_s,
        args.rotate_mb,
        args.rotate_s,
        status_s=args.status_s,
        parent_pid=args.parent_pid,
    )
