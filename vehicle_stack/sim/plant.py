"""Plant: the paper's longitudinal dynamics (Eq. 7) on a road with grade, integrated in time."""

from __future__ import annotations

import math
from collections.abc import Callable

from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import VehicleParams


def plant_step(
    p: VehicleParams, s: float, v: float, u: float, grade: float, dt: float
) -> tuple[float, float, float]:
    """One step of m dv/dt = u - F_airdrag - F_rolling - F_gravity; returns (s, v, a).

    The vehicle does not roll backwards: at standstill the brakes and static friction hold
    it unless u beats gravity plus rolling resistance. ``a`` is the mean acceleration over
    the step, (v_next - v) / dt, which is what an accelerometer integrates to.
    """
    roll = p.mass_kg * p.g * p.rolling_coefficient * math.sqrt(1.0 - grade * grade)
    grav = p.mass_kg * p.g * grade
    if v <= 0.0 and u - grav <= roll:
        return s, 0.0, 0.0
    a = (u - p.drag_factor * v * v - roll - grav) / p.mass_kg
    v_next = v + a * dt
    if v_next < 0.0:
        v_next = 0.0
    s_next = s + 0.5 * (v + v_next) * dt
    return s_next, v_next, (v_next - v) / dt


def grade_lookup(road: GradeMap) -> Callable[[float], float]:
    """p(s) of the true road for the plant's scalar steps (``GradeMap.grade_and_slope_at``:
    ``grade_at``'s numbers without numpy's per-call overhead, 100 Hz for an hour)."""

    def grade_at(s: float) -> float:
        return road.grade_and_slope_at(s)[0]

    return grade_at
