"""The one place the stack is put together, for replay, live and the closed loop alike:
``load_inputs`` reads what the stack runs on (the codec of a CAN profile, a grade map, a
route and plan), ``build_pipeline`` assembles a ``Pipeline`` on them (no I/O).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_plan, load_route
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.planning.reference import Plan, References
from vehicle_stack.planning.route import Route
from vehicle_stack.stack.pipeline import Pipeline, PositionSource


@dataclass(frozen=True)
class StackInputs:
    """What the stack runs on besides its frames. Without a route there is no control
    (estimation only); the map is the estimator's and, with the route, the references'."""

    codec: Codec
    grade_map: GradeMap | None = None
    route: Route | None = None
    plan: Plan | None = None


def load_inputs(
    profile: str,
    map_path: Path | None = None,
    route_path: Path | None = None,
    plan_path: Path | None = None,
) -> StackInputs:
    """The inputs from their files (a file not given: none); the profile (a name or a
    path) first."""
    return StackInputs(
        codec=Codec(load_profile(profile)),
        grade_map=load_grade_map(map_path) if map_path else None,
        route=load_route(route_path) if route_path else None,
        plan=load_plan(plan_path) if plan_path else None,
    )


def build_pipeline(
    config: Config,
    inputs: StackInputs,
    *,
    publish: Callable[[str, object], None] | None = None,
    history: int | None = None,
    position_source: PositionSource | None = None,
    bus_health: Callable[[], dict[str, object]] | None = None,
) -> Pipeline:
    """The stack on these inputs (arguments as ``Pipeline``'s)."""
    refs = None
    if inputs.route is not None:
        refs = References(inputs.route, inputs.grade_map, inputs.plan)
    return Pipeline(
        config,
        inputs.codec,
        inputs.grade_map,
        refs,
        publish=publish,
        history=history,
        position_source=position_source,
        bus_health=bus_health,
    )
