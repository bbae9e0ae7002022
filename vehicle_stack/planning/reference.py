"""Position-dependent references for the controller: v_ref(s), speed bounds, grade p(s).

The planner's output (plan file ``s_m,v_ref_mps,u_N,t_s``, io/route_files.py) gives v_ref(s);
with no plan the traffic-flow profile v_max(s) of the route is the reference (the paper's
baseline).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.planning.route import Route

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Plan:
    s_m: Array
    v_ref_mps: Array
    u_n: Array
    t_s: Array


@dataclass(frozen=True)
class Preview:
    v_ref: Array
    v_min: Array
    v_max: Array
    grade: Array


@dataclass(frozen=True)
class References:
    route: Route
    grade_map: GradeMap | None
    plan: Plan | None = None

    def v_ref_at(self, s: float | Array) -> float | Array:
        if self.plan is not None:
            return np.interp(s, self.plan.s_m, self.plan.v_ref_mps)
        return self.route.v_max_at(s)

    def grade_at(self, s: float | Array) -> float | Array:
        if self.grade_map is not None:
            return self.grade_map.grade_at(s)
        if self.route.grade is not None:
            return np.interp(s, self.route.s_m, self.route.grade)
        return np.zeros_like(np.asarray(s, dtype=float)) if np.ndim(s) else 0.0

    def preview(self, s: float, v: float, horizon: int, ts_s: float, v_floor: float) -> Preview:
        """Project the spatial profiles into time over the horizon at constant speed.

        Step k (k = 0..N-1) runs from s_k = s + k Ts max(v, v_floor); the speed v_{k+1} it
        ends with is compared with v_ref(s_{k+1}). The lower bound gives way to the
        reference where the plan itself goes below it (origin, stops, destination).
        """
        step = ts_s * max(v, v_floor)
        s_k: Array = s + step * np.arange(horizon + 1, dtype=np.float64)
        v_ref = np.asarray(self.v_ref_at(s_k[1:]), dtype=float)
        v_max = np.maximum(np.asarray(self.route.v_max_at(s_k[1:]), dtype=float), v_ref)
        v_min = np.minimum(np.asarray(self.route.v_min_at(s_k[1:]), dtype=float), v_ref)
        grade = np.asarray(self.grade_at(s_k[:-1]), dtype=float)
        return Preview(v_ref, v_min, v_max, grade)
