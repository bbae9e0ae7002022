"""Options more than one command takes: what the stack runs with."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vehicle_stack.stack.evaluation import ReferenceOptions


def add_stack_inputs(p: argparse.ArgumentParser, map_default: str, route_default: str) -> None:
    """What the stack runs with: profile, grade map, route, plan, config."""
    p.add_argument("--profile", help="vehicle profile name or .toml path (default: config)")
    p.add_argument("--map", help=f"grade map CSV{map_default}")
    p.add_argument("--route", help=f"route CSV{route_default}")
    p.add_argument("--plan", help="plan CSV with v_ref(s) (default: route's v_max)")
    p.add_argument("--config", help="stack config TOML (every key optional)")


def add_reference_arguments(p: argparse.ArgumentParser) -> None:
    """The position reference for evaluation (never an input of the estimator):
    ``--reference``, ``--reference-offset``, ``--start-s`` (docs/reference.md)."""
    p.add_argument(
        "--reference",
        metavar="TRACK|bus",
        help="position reference for evaluation: a GPX with times, a CSV with t_s and s_m "
        "or lat_deg,lon_deg (times on the log's clock), or 'bus' (the profile's "
        "[reference]); the estimator starts at its first valid fix",
    )
    p.add_argument(
        "--reference-offset",
        type=finite_float,
        default=0.0,
        metavar="S",
        help="add S seconds to the reference's times (a track on another clock)",
    )
    p.add_argument(
        "--start-s",
        type=finite_float,
        metavar="S",
        help="the estimator starts at s = S at the first frame, not at the reference's "
        "first valid fix",
    )


def reference_options(args: argparse.Namespace) -> ReferenceOptions | None:
    """The options of ``add_reference_arguments`` (None: no ``--reference``)."""
    from vehicle_stack.errors import InputError
    from vehicle_stack.stack.evaluation import ReferenceOptions

    source = getattr(args, "reference", None)
    if source is None:
        offset = float(getattr(args, "reference_offset", 0.0))
        if getattr(args, "start_s", None) is not None or offset != 0.0:
            raise InputError(
                "--start-s and --reference-offset go with --reference (without it the "
                "config's [estimator] s0_m is the start)"
            )
        return None
    return ReferenceOptions(source, args.reference_offset, args.start_s)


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


def finite_float(text: str) -> float:
    """An argparse ``type``: any finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


nonneg_float = _number(float, 0.0, strict=False)
positive_float = _number(float, 0.0, strict=True)
nonneg_int = _number(int, 0, strict=False)
positive_int = _number(int, 0, strict=True)
