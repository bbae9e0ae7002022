"""The ``vehicle-stack`` command (also ``python -m vehicle_stack``).

Every command that computes something takes ``--json`` and then prints exactly one JSON
object on stdout; logs go to stderr. Exit code 0 on success, 1 when an experiment's
acceptance check fails, 2 on bad input or a usage error with a one-line reason on stderr.
A command's JSON may carry ``exit_code`` (``fleet``: 3 some drives failed, 1 a
regression, 130 interrupted): the process exits with it after printing the JSON.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from vehicle_stack import __version__
from vehicle_stack.commands._parser import LazyParser, Parser
from vehicle_stack.errors import InputError

DESCRIPTION = (
    "vehicle-stack: grade-map localization and energy-optimal control on a CAN bus. "
    "Every command takes --help; with --json a command prints one JSON object on stdout. "
    "Exit codes: 0 ok, 1 an experiment's acceptance check failed, 2 bad input."
)

# vehicle_stack.commands.<module>, each with add_parser(subparsers) and run(args), in the
# order of --help
COMMANDS = (
    "demo",
    "simulate",
    "replay",
    "run",
    "play",
    "vehicle",
    "record",
    "report",
    "map",
    "calibrate_bias",
    "plan",
    "experiment",
    "bench",
    "fleet",
)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vehicle-stack", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"vehicle-stack {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    # the commands' parsers add some options at their first use (commands/_bus.py)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=LazyParser)
    for name in COMMANDS:
        importlib.import_module(f"vehicle_stack.commands.{name}").add_parser(sub)
    return parser


def _print_result(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, sort_keys=False))
        return
    for key, value in result.items():
        print(f"{key}: {json.dumps(value) if isinstance(value, dict | list) else value}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except InputError as exc:  # an option's value out of range
        print(f"vehicle-stack: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    func: Callable[[argparse.Namespace], dict[str, Any] | None] = args.func
    try:
        result = func(args)
    except InputError as exc:
        print(f"vehicle-stack: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    code: int = getattr(args, "exit_code", 0)  # experiment: 1 when a check failed
    if result is not None:
        _print_result(result, getattr(args, "json", False))
        code = int(result.get("exit_code", code))  # fleet: failed drives, a regression
    return code


if __name__ == "__main__":
    sys.exit(main())
