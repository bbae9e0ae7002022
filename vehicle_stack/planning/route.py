"""A route: traffic-speed bounds v_max(s), v_min(s) and the grade along it.

Route file (io/route_files.py): ``s_m,v_max_mps,v_min_mps`` (+ optional ``grade``). A stop
(signal, stop sign) is a point where v_max is 0. v_min defaults to v_max / 2 as in the
paper's Control Results; it cannot hold at standstill, so wherever the input limits cannot
reach it (origin, stops, destination) the planner lets it give way (see planning/).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Route:
    s_m: Array
    v_max_mps: Array
    v_min_mps: Array
    grade: Array | None = None

    def __post_init__(self) -> None:
        n = self.s_m.size
        if n < 2 or self.v_max_mps.size != n or self.v_min_mps.size != n:
            raise InputError("route: s_m, v_max_mps, v_min_mps need the same length >= 2")
        if np.any(np.diff(self.s_m) <= 0):
            raise InputError("route: s_m must increase")
        if np.any(self.v_max_mps < 0) or np.any(self.v_min_mps > self.v_max_mps):
            raise InputError("route: need 0 <= v_min_mps <= v_max_mps")

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1] - self.s_m[0])

    def v_max_at(self, s: float | Array) -> float | Array:
        return np.interp(s, self.s_m, self.v_max_mps)

    def v_min_at(self, s: float | Array) -> float | Array:
        return np.interp(s, self.s_m, self.v_min_mps)

    def stops_m(self) -> Array:
        """Positions of the stops inside the route (v_max = 0), destination included."""
        return self.s_m[1:][self.v_max_mps[1:] == 0.0]

    @classmethod
    def from_limits(cls, s_m: Array, v_max_mps: Array, grade: Array | None = None) -> Route:
        """v_min = v_max / 2, as in the paper."""
        return cls(s_m, v_max_mps, 0.5 * v_max_mps, grade)
