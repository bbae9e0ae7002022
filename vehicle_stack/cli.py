"""The ``vehicle-stack`` command (also ``python -m vehicle_stack``).

Every command that computes something takes ``--json`` and then prints exactly one JSON
object on stdout; logs go to stderr. Exit code 0 on success, 2 on bad input with a
one-line reason on stderr. A command's JSON may carry ``exit_code`` (``fleet``: some
drives failed, a regression): the process exits with it after printing the JSON.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from vehicle_stack.errors import InputError

# vehicle_stack.commands.<module>, each with add_parser(subparsers) and run(args), in the
# order of --help
COMMANDS = (
    "demo",
    "simulate",
    "replay",
    "run",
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
    parser = argparse.ArgumentParser(prog="vehicle-stack", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    sub = parser.add_subparsers(dest="command", required=True)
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
    args = parser.parse_args(argv)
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
    if result is None:
        return 0
    _print_result(result, getattr(args, "json", False))
    return int(result.get("exit_code", 0))


if __name__ == "__main__":
    sys.exit(main())
