"""Options more than one command takes: what the stack runs with."""

from __future__ import annotations

import argparse


def add_stack_inputs(p: argparse.ArgumentParser, map_default: str, route_default: str) -> None:
    """What the stack runs with: profile, grade map, route, plan, config."""
    p.add_argument("--profile", help="vehicle profile name or .toml path (default: config)")
    p.add_argument("--map", help=f"grade map CSV{map_default}")
    p.add_argument("--route", help=f"route CSV{route_default}")
    p.add_argument("--plan", help="plan CSV with v_ref(s) (default: route's v_max)")
    p.add_argument("--config", help="stack config TOML (every key optional)")
