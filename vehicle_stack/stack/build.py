"""The one place the stack is put together, for replay, live and the closed loop alike:
``load_inputs`` reads what the stack runs on (the codec of a CAN profile, a grade map, a
route and plan), ``load_reference`` the position reference of ``--reference``,
``build_pipeline`` assembles a ``Pipeline`` on them (no I/O).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.reference_files import load_reference_track
from vehicle_stack.io.route_files import load_plan, load_route
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.maps.projection import MapProjection
from vehicle_stack.planning.reference import Plan, References
from vehicle_stack.planning.route import Route
from vehicle_stack.stack.evaluation import BUS, Reference, ReferenceOptions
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


def load_reference(
    options: ReferenceOptions | None, config: Config, inputs: StackInputs, map_name: str | None
) -> Reference | None:
    """The position reference of ``--reference`` (None: none given): a file, or ``bus``
    (the profile's ``[reference]``); a latitude/longitude one is projected onto the map
    ``map_name``, which must carry its samples' positions (``map build`` writes them)."""
    if options is None:
        return None
    profile = inputs.codec.profile
    track = None
    if options.source == BUS:
        if profile.reference is None:
            raise InputError(
                f"--reference bus: profile {profile.name!r} ({profile.path}) has no "
                "[reference] section"
            )
        positions = profile.reference.gnss
    else:
        track = load_reference_track(options.source)
        positions = track.positions
    projection = None
    if positions:
        gm = inputs.grade_map
        what = f"{options.source}: a latitude/longitude reference"
        if gm is None:
            raise InputError(f"{what} is projected onto a map: give --map")
        if gm.lat_deg is None or gm.lon_deg is None:
            raise InputError(
                f"{map_name}: no lat_deg,lon_deg columns ({what} needs a map built by "
                "'map build' from a GPS track; an s_m reference works with any map)"
            )
        projection = MapProjection(gm.s_m, gm.lat_deg, gm.lon_deg)
    return Reference(options, config.reference, track, projection)


#: ``input_limits`` flags under which the wheel speed does not resolve the road's grade
GRADE_UNRESOLVED = ("wheel_speed_rate", "wheel_speed_step")


def grade_unresolved(codec: Codec) -> list[str]:
    """Why the profile's wheel speed cannot resolve the grade (empty: it can): its rate
    below 10 Hz or its step above 0.1 m/s (``Codec.input_limits``). At 2 Hz in 1 km/h
    steps d(speed)/dt jumps by 0.56 m/s^2 from one count, more than a 5 % grade's whole
    effect on the accelerometer (docs/real-logs.md)."""
    degraded = codec.input_limits().degraded
    return [flag for flag in GRADE_UNRESOLVED if flag in degraded]


def resolve_grade_fixes(config: Config, codec: Codec) -> Config:
    """``estimator.grade_fixes = "auto"`` made "on" or "off" for this profile: off where
    its wheel speed cannot resolve the grade (``grade_unresolved``), so that the estimate
    is velocity integration with a sigma that grows as it should, not a confidence these
    sensors do not support. A global start needs the grade, and keeps it."""
    est = config.estimator
    if est.grade_fixes != "auto":
        return config
    off = bool(grade_unresolved(codec)) and est.start == "known"
    estimator = dataclasses.replace(est, grade_fixes="off" if off else "on")
    return dataclasses.replace(config, estimator=estimator)


def build_pipeline(
    config: Config,
    inputs: StackInputs,
    *,
    publish: Callable[[str, object], None] | None = None,
    history: int | None = None,
    position_source: PositionSource | None = None,
    bus_health: Callable[[], dict[str, object]] | None = None,
    reference: Reference | None = None,
) -> Pipeline:
    """The stack on these inputs (arguments as ``Pipeline``'s)."""
    if reference is not None:
        config = reference.configure(config)
    config = resolve_grade_fixes(config, inputs.codec)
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
        reference=reference,
    )
