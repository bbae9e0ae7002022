"""``vehicle-stack play LOG -i IF -c CH``: a log's frames on a bus (canplayer's job), as
fast as the bus takes them or, with ``--realtime``, at their log times by the stack's own
pacing (``stack/play.py``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._bus import add_bus_options, bus_label, open_bus_from_args
from vehicle_stack.commands._options import add_json
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("play", help="send a CAN log's frames on a bus (canplayer)")
    p.add_argument(
        "log", metavar="LOG", help="the CAN log (.blf .asc .log .csv .trc .mf4, also .gz)"
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="at their log times (the stack's pacing: a pause plays as about 1 s)",
    )
    p.add_argument(
        "--loop", action="store_true", help="play the log again and again until SIGINT/SIGTERM"
    )
    p.add_argument("--skip-bad", action="store_true", help="continue past unreadable records")
    add_bus_options(p, "bus arguments (python-can's: the one bus the frames are sent on)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import signal
    import threading
    import time

    from vehicle_stack.io.logs import read_log
    from vehicle_stack.stack.live import stop_on_signals
    from vehicle_stack.stack.play import play

    if "interface" not in args:
        # python-can would take the interface from its config file: name the bus
        raise InputError("play: the bus is named with -i/--interface")
    log_path = Path(args.log)
    read_log(log_path, skip_bad=args.skip_bad)  # a bad log is reported before the bus opens
    bus = open_bus_from_args(args)
    stop = threading.Event()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stop_on_signals(stop)
    print(f"vehicle-stack: playing {log_path} on {bus_label(args)}", file=sys.stderr, flush=True)
    try:
        stats = play(
            lambda: read_log(log_path, skip_bad=args.skip_bad),
            bus,
            realtime=args.realtime,
            loop=args.loop,
            stop=stop,
        )
    finally:
        bus.shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    mon = stats.monitor
    return {
        "log": str(log_path),
        "frames": stats.frames,
        "sent": mon.sent,
        "not_sent": mon.suppressed + sum(mon.errors.values()),
        "passes": stats.passes,
        "wall_s": stats.wall_s,
        "realtime": bool(args.realtime),
        "loop": bool(args.loop),
        "bus": {"channel": str(bus.channel_info), **mon.snapshot(time.monotonic())},
    }
