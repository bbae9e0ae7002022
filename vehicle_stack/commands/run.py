"""``vehicle-stack run``: the stack live on a CAN bus until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._bus import add_bus_options, bus_label, open_bus_from_args
from vehicle_stack.commands._options import (
    add_reference_arguments,
    add_stack_inputs,
    reference_options,
)

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers
    from vehicle_stack.telemetry.publisher import TelemetryPublisher

# a live run keeps the last this many commands and solve times (memory flat over days;
# the health message has its own 1 s windows)
LIVE_HISTORY = 1000


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("run", help="live on a CAN bus until SIGINT/SIGTERM")
    add_bus_options(p, "bus arguments (python-can's: the bus the stack runs on)")
    add_stack_inputs(p, "", " (no route: no commands are computed)")
    add_reference_arguments(p)
    p.add_argument("--health-log", metavar="F.jsonl", help="also append the health to a file")
    p.add_argument(
        "--status-s",
        type=float,
        default=10.0,
        metavar="S",
        help="a status line on stderr every S seconds (default 10; 0: none)",
    )
    p.add_argument("--json", action="store_true", help="print a summary JSON on exit")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    """Live on a bus until SIGINT/SIGTERM (health goes to Zenoh; ``--json``: a summary on
    exit)."""
    import threading
    import time

    from vehicle_stack.can.bus import BusMonitor, link_probe
    from vehicle_stack.config import AUTO_PROFILE, LIVE_PROFILE, load_config
    from vehicle_stack.io.progress import StatusLine
    from vehicle_stack.stack.build import build_pipeline, load_inputs, load_reference
    from vehicle_stack.stack.live import bus_health, run_loop, stop_on_signals
    from vehicle_stack.stack.what_ran import before_run
    from vehicle_stack.telemetry.publisher import make_publisher

    config = load_config(Path(args.config) if args.config else None)
    profile = args.profile or config.profile
    notes = []
    if profile == AUTO_PROFILE:  # a live bus is not fingerprinted (yet): the stack's own
        profile = LIVE_PROFILE
        notes.append(
            f"profile auto: {LIVE_PROFILE} (a live run does not fingerprint the bus; "
            "--profile names the car)"
        )
    inputs = load_inputs(
        profile,
        Path(args.map) if args.map else None,
        Path(args.route) if args.route else None,
        Path(args.plan) if args.plan else None,
    )
    reference = load_reference(reference_options(args), config, inputs, args.map)
    health_log = Path(args.health_log) if args.health_log else None
    publisher = make_publisher(config, config.topic_id(inputs.codec.profile.name), health_log)
    if publisher is not None:
        _wait_for_subscribers(publisher, config.telemetry.wait_subscribers_s)
    try:
        bus = open_bus_from_args(args)
    except BaseException:
        if publisher is not None:
            publisher.close(drain=False)
        raise
    monitor = BusMonitor(link=link_probe(bus))
    pipeline = build_pipeline(
        config,
        inputs,
        publish=publisher.publish if publisher else None,
        history=LIVE_HISTORY,
        bus_health=bus_health(monitor),
        reference=reference,
    )
    if publisher is not None:  # telemetry times in the frames' own time base too
        publisher.time_base_us = lambda: pipeline.frame_clock.t0_us
    stop = threading.Event()
    stop_on_signals(stop)
    print(f"vehicle-stack: running on {bus_label(args)}", file=sys.stderr, flush=True)
    for line in (*notes, *before_run(pipeline)):
        print(f"vehicle-stack: {line}", file=sys.stderr, flush=True)

    def counts() -> dict[str, Any]:
        return {
            "frames": pipeline.frames,
            "commands": pipeline.control.n_commands,
            "sent": monitor.sent,
            "dropped": publisher.dropped if publisher is not None else 0,
            "bus": monitor.state,
        }

    status = StatusLine("run", args.status_s, counts, _status_text).start()
    try:
        stats = run_loop(bus, pipeline, stop, monitor=monitor)
    finally:
        status.stop()
        bus.shutdown()
        if publisher is not None:
            publisher.close()
    summary = {
        "frames": pipeline.frames,
        "frames_used": pipeline.used,
        "frames_rejected": dict(sorted(pipeline.rejected.items())),
        "commands": pipeline.control.n_commands,
        "telemetry_dropped": publisher.dropped if publisher is not None else 0,
        "bus": stats.snapshot(time.monotonic()),
        "ekf": pipeline.ekf_errors.summary(),
        "dead_reckoning": pipeline.dr_errors.summary(),
    }
    if reference is not None:
        summary["reference"] = reference.summary()
    print(
        f"vehicle-stack: stopped: {stats.received} frames in, {stats.sent} out, "
        f"{stats.suppressed} not sent (bus down), bus errors {dict(stats.errors)}",
        file=sys.stderr,
    )
    return summary if args.json else None


def _status_text(now: dict[str, Any], last: dict[str, Any], dt: float) -> str:
    rate = (now["frames"] - last["frames"]) / dt
    return (
        f"{now['frames']:,} frames in ({rate:,.0f}/s), {now['commands']:,} commands, "
        f"{now['sent']:,} frames sent, telemetry dropped {now['dropped']}, bus {now['bus']}"
    )


def _wait_for_subscribers(publisher: TelemetryPublisher, timeout_s: float) -> None:
    """Bounded: a recorder up before the stack is routed before the first message (else
    the publishers' cache gives it the start)."""
    if not publisher.zenoh_on or timeout_s <= 0:
        return
    waited = publisher.wait_subscribers(timeout_s)
    if waited is None:
        print(
            f"vehicle-stack: telemetry: no subscriber after {timeout_s:g} s, starting "
            "(a recorder that joins later gets the cached start)",
            file=sys.stderr,
            flush=True,
        )
