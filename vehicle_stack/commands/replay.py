"""``vehicle-stack replay LOG``: the stack on a recorded log, optionally sending its frames
on a bus. Its options and its JSON are ``demo``'s too (``add_replay_options``,
``replay_json``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_stack_inputs
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    import can

    from vehicle_stack.commands import Subparsers


def add_replay_options(p: argparse.ArgumentParser) -> None:
    from_manifest = " (default: the log's manifest)"
    add_stack_inputs(p, from_manifest, from_manifest)
    p.add_argument("--out-log", help="write the stack's frames to this log (any format)")
    p.add_argument("--skip-bad", action="store_true", help="continue past unreadable records")


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("replay", help="run the stack on a recorded log")
    p.add_argument("log")
    add_replay_options(p)
    p.add_argument("--record", metavar="F.mcap", help="publish on Zenoh to a recorder: MCAP")
    p.add_argument(
        "--realtime", action="store_true", help="pace the frames at their log times (MessageSync)"
    )
    p.add_argument("--interface", help="send the stack's frames on this python-can interface")
    p.add_argument("--channel", help="... and channel (vcan0, can0, ...)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def replay_json(
    args: argparse.Namespace,
    log_path: Path,
    record: Path | None = None,
    progress: Callable[[int], None] | None = None,
    realtime: bool = False,
    bus: can.BusABC | None = None,
) -> dict[str, Any]:
    from vehicle_stack.stack.replay import replay_log

    def path(value: str | None) -> Path | None:
        return Path(value) if value else None

    return replay_log(
        log_path,
        config_path=path(args.config),
        profile=args.profile,
        map_path=path(args.map),
        route_path=path(args.route),
        plan_path=path(args.plan),
        out_log=path(args.out_log),
        skip_bad=args.skip_bad,
        record=record or path(getattr(args, "record", None)),
        progress=progress,
        realtime=realtime,
        bus=bus,
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    if (args.interface is None) != (args.channel is None):
        raise InputError("replay: --interface and --channel name a bus together")
    if args.interface is None:
        return replay_json(args, Path(args.log), realtime=args.realtime)
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.stack.live import open_bus

    read_log(Path(args.log))  # a bad log is reported before the bus is opened
    bus = open_bus(args.interface, args.channel)
    try:
        return replay_json(args, Path(args.log), realtime=args.realtime, bus=bus)
    finally:
        bus.shutdown()
