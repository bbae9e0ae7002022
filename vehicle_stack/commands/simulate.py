"""``vehicle-stack simulate``: plant and sensors to a CAN log, or the closed loop with the
whole stack (``--closed-loop``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, nonneg_float, nonneg_int

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("simulate", help="plant + sensors to a CAN log")
    p.add_argument("--scenario", required=True, help="paper-sim, hilly-drive, flat or rfs")
    p.add_argument(
        "--seed", type=nonneg_int, default=0, help="seed of the sensor noise (default 0)"
    )
    p.add_argument("--out", required=True, help="log file; format from the extension")
    p.add_argument("--closed-loop", action="store_true", help="the whole stack in the loop")
    p.add_argument("--plan", help="closed loop: plan CSV with v_ref(s) (default: DP plan)")
    p.add_argument("--gamma", type=nonneg_float, help="closed loop: DP plan's gamma (default 10)")
    p.add_argument(
        "--position",
        choices=("estimate", "truth", "dead_reckoning"),
        default="estimate",
        help="closed loop: the controller's position source (default: the estimator)",
    )
    p.add_argument("--config", help="closed loop: stack config TOML")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.io.logs import check_writable

    check_writable(Path(args.out))  # before simulating, not after
    if args.closed_loop:
        from vehicle_stack.config import load_config
        from vehicle_stack.sim.closed_loop import simulate_closed_loop

        config = load_config(Path(args.config) if args.config else None)
        plan = Path(args.plan) if args.plan else None
        return simulate_closed_loop(
            args.scenario, args.seed, Path(args.out), config, plan, args.gamma, args.position
        )
    from vehicle_stack.sim.export import simulate_to_log

    return simulate_to_log(args.scenario, args.seed, Path(args.out))
