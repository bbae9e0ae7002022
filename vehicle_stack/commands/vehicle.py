"""``vehicle-stack vehicle -i IF -c CH --scenario S``: the simulated plant and sensors on a
bus in real time, answering the stack's force commands (``sim/vehicle.py``); with
``vehicle-stack run`` on the same bus, a closed loop over a real bus."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._bus import add_bus_options, bus_label, open_bus_from_args
from vehicle_stack.commands._options import add_json, nonneg_float, nonneg_int, positive_float

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "vehicle", help="the simulated vehicle on a CAN bus, answering the stack's commands"
    )
    p.add_argument(
        "--scenario",
        default="urban-12km",
        help="a route scenario (urban-12km, paper-sim, hilly-drive, flat; default urban-12km)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="noise seed (default 0)")
    p.add_argument(
        "--from-s",
        type=nonneg_float,
        metavar="M",
        help="start here, m (default: the route's start)",
    )
    p.add_argument(
        "--to-s", type=positive_float, metavar="M", help="stop once past this, m (default: the end)"
    )
    p.add_argument(
        "--max-duration-s",
        type=positive_float,
        default=3600.0,
        metavar="S",
        help="stop after this much plant time (default 3600 s)",
    )
    p.add_argument(
        "--stack-inputs",
        metavar="STEM",
        help="write what `run` needs beside STEM: STEM.map.csv, .route.csv, .plan.csv, .toml",
    )
    p.add_argument(
        "--status-s",
        type=nonneg_float,
        default=10.0,
        metavar="S",
        help="a status line on stderr every S seconds (default 10; 0: none)",
    )
    add_bus_options(p, "bus arguments (python-can's: the bus the vehicle is on)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import signal
    import threading

    from vehicle_stack.io.progress import StatusLine
    from vehicle_stack.sim.closed_loop import DEFAULT_GAMMA, closed_loop_scenario
    from vehicle_stack.sim.vehicle import VehicleRun, drive_on_bus, write_stack_inputs
    from vehicle_stack.stack.live import stop_on_signals

    scenario = closed_loop_scenario(args.scenario, args.seed)
    assert scenario.route is not None
    s_from = float(scenario.route.s_m[0]) if args.from_s is None else args.from_s
    inputs = None
    if args.stack_inputs:
        inputs = write_stack_inputs(scenario, Path(args.stack_inputs), s_from, DEFAULT_GAMMA)
        line = " ".join(f"--{k} {v}" for k, v in inputs.items())
        print(f"vehicle-stack: vehicle: run the stack with {line}", file=sys.stderr, flush=True)
    bus = open_bus_from_args(args)
    stop = threading.Event()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stop_on_signals(stop)
    latest: dict[str, Any] = {"s": s_from, "v": 0.0, "commands": 0, "sent": 0}

    def status(r: VehicleRun) -> None:
        latest.update(s=r.s_m, v=r.v_mps, commands=r.commands, sent=r.monitor.sent)

    def text(now: dict[str, Any], last: dict[str, Any], dt: float) -> str:
        return (
            f"s {now['s']:,.1f} m, v {now['v']:.2f} m/s, {now['commands']:,} commands in, "
            f"{now['sent']:,} frames sent"
        )

    status_line = StatusLine("vehicle", args.status_s, lambda: dict(latest), text).start()
    print(
        f"vehicle-stack: vehicle: {scenario.name} on {bus_label(args)}, standing at "
        f"{s_from:g} m until the first command",
        file=sys.stderr,
        flush=True,
    )
    try:
        result = drive_on_bus(
            scenario,
            bus,
            s_from=args.from_s,
            s_to=args.to_s,
            max_duration_s=args.max_duration_s,
            stop=stop,
            status=status,
        )
    finally:
        status_line.stop()
        bus.shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    out = {"scenario": scenario.name, "seed": args.seed, **result.summary()}
    if inputs is not None:
        out["stack_inputs"] = inputs
    return out
