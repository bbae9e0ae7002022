"""Safety gate between the controller and the bus: limits, rate limit, watchdog.

- every command is clamped to [u_min, u_max];
- in tracking, the change per period is limited to rate_limit * dt;
- the watchdog: with no fresh input for ``stale_periods`` control periods the command
  becomes SAFE_COAST (traction cut at once: removing drive force is always safe), and
  after ``coast_s`` SAFE_BRAKE, a gentle brake reached at the rate limit (braking
  already applied is never released while inputs are stale);
- a solver failure gives FALLBACK: no traction, the previous braking kept.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicle_stack.errors import require_positive
from vehicle_stack.messages import CommandMode
from vehicle_stack.model.vehicle import VehicleParams


@dataclass(frozen=True)
class SafetyConfig:
    rate_limit_n_per_s: float = 5000.0
    stale_periods: int = 2  # control periods without fresh input before the safe command
    coast_s: float = 1.0  # zero traction this long, then the gentle brake
    safe_brake_n: float = -800.0

    def __post_init__(self) -> None:
        require_positive(self, "rate_limit_n_per_s", "coast_s")
        if self.stale_periods < 1:
            raise ValueError("stale_periods must be >= 1")
        if not self.safe_brake_n <= 0.0:
            raise ValueError("safe_brake_n must be <= 0 (a brake)")


@dataclass
class SafetyGate:
    vehicle: VehicleParams
    config: SafetyConfig
    ts_s: float
    u_prev: float = 0.0
    stale_since: float | None = None
    clamped: int = 0
    rate_limited: int = 0

    def _ramp(self, target: float, dt: float) -> float:
        step = self.config.rate_limit_n_per_s * dt
        return min(max(target, self.u_prev - step), self.u_prev + step)

    def apply(
        self, t: float, dt: float, u_request: float | None, input_age_s: float
    ) -> tuple[float, CommandMode]:
        """The command to send at t given the controller's request (None: solver failed)."""
        p, cfg = self.vehicle, self.config
        stale = input_age_s > cfg.stale_periods * self.ts_s
        if stale:
            if self.stale_since is None:
                self.stale_since = t
            if t - self.stale_since < cfg.coast_s:
                u, mode = min(self.u_prev, 0.0), CommandMode.SAFE_COAST
            else:  # ramp into the gentle brake; a harder brake already applied is kept
                u = min(self.u_prev, self._ramp(min(cfg.safe_brake_n, 0.0), dt), 0.0)
                mode = CommandMode.SAFE_BRAKE
        elif u_request is None:
            self.stale_since = None
            u, mode = min(self.u_prev, 0.0), CommandMode.FALLBACK
        else:
            self.stale_since = None
            mode = CommandMode.TRACKING
            clamped = min(max(u_request, p.u_min_n), p.u_max_n)
            if clamped != u_request:
                self.clamped += 1
            u = self._ramp(clamped, dt)
            if u != clamped:
                self.rate_limited += 1
        u = min(max(u, p.u_min_n), p.u_max_n)
        self.u_prev = u
        return u, mode
