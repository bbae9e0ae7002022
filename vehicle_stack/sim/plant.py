"""Plant: the paper's longitudinal dynamics (Eq. 7) on a road with grade, integrated in time."""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable

from vehicle_stack.grade_map import GradeMap
from vehicle_stack.vehicle import VehicleParams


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
    """p(s) of the true road for the plant's scalar steps: the same linear interpolation
    as ``GradeMap.grade_at``, without numpy's per-call overhead (100 Hz for an hour)."""
    road_s = road.s_m.tolist()
    road_g = road.grade.tolist()

    def grade_at(s: float) -> float:
        i = bisect.bisect_right(road_s, s)
        if i <= 0:
            return float(road_g[0])
        if i >= len(road_s):
            return float(road_g[-1])
        w = (s - road_s[i - 1]) / (road_s[i] - road_s[i - 1])
        return float(road_g[i - 1] + w * (road_g[i] - road_g[i - 1]))

    return grade_at
