"""``vehicle-stack replay LOG``: the stack on a recorded log, optionally sending its frames
on a bus. Its options and its JSON are ``demo``'s too (``add_replay_options``,
``replay_json``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._bus import add_bus_options, bus_named, open_bus_from_args
from vehicle_stack.commands._options import (
    add_json,
    add_reference_arguments,
    add_stack_inputs,
    reference_options,
)
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    import can

    from vehicle_stack.commands import Subparsers
    from vehicle_stack.io.progress import Progress


def add_replay_options(p: argparse.ArgumentParser) -> None:
    from_manifest = " (default: the log's manifest)"
    add_stack_inputs(p, from_manifest, from_manifest)
    p.add_argument("--out-log", help="write the stack's frames to this log (any format)")
    p.add_argument("--skip-bad", action="store_true", help="continue past unreadable records")


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("replay", help="run the stack on a recorded log")
    p.add_argument(
        "log", metavar="LOG", help="the CAN log (.blf .asc .log .csv .trc .mf4, also .gz)"
    )
    add_replay_options(p)
    p.add_argument("--record", metavar="F.mcap", help="publish on Zenoh to a recorder: MCAP")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the frames at their log times (the stack's own clock)",
    )
    add_reference_arguments(p)
    add_bus_options(p, "bus arguments (python-can's; none: nothing is sent on any bus)")
    add_json(p)
    p.set_defaults(func=run)


def replay_json(
    args: argparse.Namespace,
    log_path: Path,
    record: Path | None = None,
    progress: Callable[[int], None] | None = None,
    realtime: bool = False,
    bus: can.BusABC | None = None,
    phase: Callable[[str], None] | None = None,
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
        phase=phase,
        reference=reference_options(args),
    )


def frames_progress(desc: str, log_path: Path) -> Progress:
    """A progress over the log's frames on stderr (the total from its manifest)."""
    from vehicle_stack.io.progress import Progress
    from vehicle_stack.stack.replay import read_manifest

    total = read_manifest(log_path).get("frames")
    return Progress(desc, total if isinstance(total, int) else None, "frames")


def run(args: argparse.Namespace) -> dict[str, Any]:
    named = bus_named(args)
    if named and "interface" not in args:
        # python-can would take the interface from its config file: a replay sends on a
        # bus only when the user names one
        raise InputError("replay: a bus is named with -i/--interface")
    from vehicle_stack.io.logs import read_log

    log_path = Path(args.log)
    read_log(log_path)  # a bad log is reported before the bus is opened
    bus = open_bus_from_args(args) if named else None
    try:
        with frames_progress("replay", log_path) as progress:
            return replay_json(
                args,
                log_path,
                realtime=args.realtime,
                bus=bus,
                progress=progress.update_to,
                phase=progress.phase,
            )
    finally:
        if bus is not None:
            bus.shutdown()
