"""Human-like drivers for open-loop simulation: they make the speed profile of a drive.

- ``RouteDriver`` follows a route's traffic speeds v_max(s), brakes for stops ahead at a
  comfortable deceleration, waits at each stop, and stops at the destination.
- ``CycleDriver`` follows a recorded speed-over-time cycle (e.g. the Genesis RFS runs).
Both return a force command u from (t, s, v, grade), with a speed-feedback gain and the
resistance of the vehicle model as feed-forward.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from vehicle_stack.model.vehicle import VehicleParams, resistive_force
from vehicle_stack.planning.route import Route

Array = npt.NDArray[np.float64]


@dataclass
class DriverLimits:
    a_max: float = 1.5  # m/s^2, accelerating
    b_comfort: float = 1.2  # m/s^2, planned deceleration for limits and stops ahead
    b_max: float = 3.0  # m/s^2, hardest braking the driver uses
    gain: float = 0.8  # 1/s, speed error to acceleration
    u_min_n: float = -8000.0
    u_max_n: float = 5000.0
    lookahead_m: float = 400.0


@dataclass
class RouteDriver:
    route: Route
    dwell_s: Array  # one dwell per stop (route.stops_m()), the destination's is ignored
    vehicle: VehicleParams
    limits: DriverLimits = field(default_factory=DriverLimits)
    next_stop: int = 0
    hold_until: float | None = None
    finished: bool = False

    def __post_init__(self) -> None:
        self._stops = self.route.stops_m()
        # Limits with every stop removed (the speed of the road around it).
        v = self.route.v_max_mps.copy()
        zero = np.flatnonzero(v == 0.0)
        for i in zero:
            neighbours = v[max(int(i) - 1, 0) : int(i) + 2]
            v[i] = neighbours.max()
        self._v_road = v

    def _target(self, s: float) -> float:
        r = self.route
        lo = int(np.searchsorted(r.s_m, s))
        hi = int(np.searchsorted(r.s_m, s + self.limits.lookahead_m))
        v_here = float(np.interp(s, r.s_m, self._v_road))
        target = v_here
        if hi > lo:
            ahead_s = r.s_m[lo:hi]
            ahead_v = self._v_road[lo:hi]
            env = np.sqrt(ahead_v**2 + 2.0 * self.limits.b_comfort * (ahead_s - s))
            target = min(target, float(env.min()))
        if self.next_stop < self._stops.size:
            d = self._stops[self.next_stop] - s
            if d < self.limits.lookahead_m:
                target = min(target, float(np.sqrt(2.0 * self.limits.b_comfort * max(d, 0.0))))
        return target

    def force(self, t: float, s: float, v: float, grade: float) -> float:
        lim = self.limits
        if self.hold_until is not None:
            if t < self.hold_until:
                return lim.u_min_n * 0.25
            self.hold_until = None
            self.next_stop += 1
        if self.next_stop < self._stops.size:
            d = self._stops[self.next_stop] - s
            if (d < 3.0 and v < 0.3) or d < -5.0:
                if self.next_stop == self._stops.size - 1:
                    self.finished = True
                    return lim.u_min_n * 0.25
                self.hold_until = t + float(self.dwell_s[self.next_stop])
                return lim.u_min_n * 0.25
        elif s >= self.route.s_m[-1]:
            self.finished = True
        a_des = float(np.clip(lim.gain * (self._target(s) - v), -lim.b_max, lim.a_max))
        u = self.vehicle.mass_kg * a_des + resistive_force(self.vehicle, v, grade)
        return float(np.clip(u, lim.u_min_n, lim.u_max_n))


@dataclass
class CycleDriver:
    """Follows v(t), a(t) of a recorded cycle; finished after its last sample."""

    t_s: Array
    v_mps: Array
    a_mps2: Array
    vehicle: VehicleParams
    limits: DriverLimits = field(default_factory=DriverLimits)
    finished: bool = False

    def force(self, t: float, s: float, v: float, grade: float) -> float:
        if t >= self.t_s[-1]:
            self.finished = True
        v_c = float(np.interp(t, self.t_s, self.v_mps))
        a_c = float(np.interp(t, self.t_s, self.a_mps2))
        a_des = a_c + 2.0 * self.limits.gain * (v_c - v)
        u = self.vehicle.mass_kg * a_des + resistive_force(self.vehicle, v, grade)
        return float(np.clip(u, self.limits.u_min_n, self.limits.u_max_n))
