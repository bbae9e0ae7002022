"""Options more than one command takes: what the stack runs with."""

from __future__ import annotations

import argparse
from typing import Any


def add_stack_inputs(p: argparse.ArgumentParser, map_default: str, route_default: str) -> None:
    """What the stack runs with: profile, grade map, route, plan, config."""
    p.add_argument("--profile", help="vehicle profile name or .toml path (default: config)")
    p.add_argument("--map", help=f"grade map CSV{map_default}")
    p.add_argument("--route", help=f"route CSV{route_default}")
    p.add_argument("--plan", help="plan CSV with v_ref(s) (default: route's v_max)")
    p.add_argument("--config", help="stack config TOML (every key optional)")


JSON_HELP = "print exactly one JSON object on stdout (keys: docs/cli.md); logs go to stderr"


def add_json(p: argparse.ArgumentParser, help: str = JSON_HELP) -> None:
    p.add_argument("--json", action="store_true", help=help)


def _number(kind: type[float] | type[int], low: float, strict: bool) -> Any:
    """An argparse ``type``: a number ``>= low`` (``> low`` when strict); the error is the
    value's, argparse names the option (``cli.main`` prints ``--gamma must be >= 0, got
    -1``)."""
    word = ">" if strict else ">="

    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if not (value > low if strict else value >= low) or value != value:
            raise argparse.ArgumentTypeError(f"must be {word} {low:g}, got {text}")
        return value

    parse.__name__ = kind.__name__  # argparse's "invalid <name> value" never shows: we raise
    return parse


nonneg_float = _number(float, 0.0, strict=False)
positive_float = _number(float, 0.0, strict=True)
nonneg_int = _number(int, 0, strict=False)
positive_int = _number(int, 0, strict=True)
