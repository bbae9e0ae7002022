"""Input-health monitor: names what is wrong with the inputs and keeps outliers out.

Pure (numbers in, names and numbers out). The pipeline feeds it every frame time, every
rejection, every wheel-speed and accelerometer reading, and the inclination residual; it
answers with the speed and acceleration the estimator may use and, at any time, the list
of active faults (the health topic's ``faults``) and their bits (the status frame's
``FAULT_FLAGS``). A fault seen once stays active for ``hold_s``, longer than the status
period, so that the 1 Hz health message names every fault that happened.

Checks (beyond the frame checks of ``can/`` and the pipeline's clock):

- stale: no wheel speed / no accelerometer reading for ``stale_s``;
- IMU stuck: the same reading for ``stuck_s`` while the wheels say the car moves (a live
  sensor's noise and the car's vibration move the last bit; a parked car's may not);
  stuck readings are withheld, so the estimator runs as with a stale IMU;
- IMU spike: a reading beyond ``accel_limit_mps2`` (no car accelerates at 1.5 g along its
  axis) or ``spike_mps2`` away from the median of the last accepted ones; withheld;
- IMU bias: the inclination residual a_sensor - dv/dt - g p(s) (paper Eq. 3 against the
  map) averaged over ``bias_window_s`` beyond ``bias_mps2``: a bias step (a shifted
  mount) that no white-noise model explains; named, the readings are kept;
- one wheel off (a failed sensor reading zero, or one wheel far from the three others
  that agree): that wheel is left out of v_m (paper Eq. 6 over the three others);
- wheel slip: the axles disagree while each axle agrees with itself; under traction the
  slower axle is taken (a spinning wheel reads fast), under braking the faster one;
- frames: timestamps behind the clock (late, out of order), rejected as going backwards,
  a clock step, repeated rolling counters (duplicated frames).
"""

from __future__ import annotations

import math
import statistics
from collections import Counter, deque
from dataclasses import dataclass, field

# Fault names and their bit in the status frame's FAULT_FLAGS (16 bits).
FAULT_BITS: dict[str, int] = {
    "wheel_speed_stale": 0,
    "imu_stale": 1,
    "imu_stuck": 2,
    "imu_spike": 3,
    "imu_bias": 4,
    "wheel_failed": 5,
    "wheel_disagreement": 6,
    "wheel_slip": 7,
    "late_frames": 8,
    "timestamps_backwards": 9,
    "clock_step": 10,
    "duplicate_frames": 11,
    "timestamps_ahead": 12,
}
REJECTION_FAULTS = {
    "timestamp_backwards": "timestamps_backwards",
    "timestamp_ahead": "timestamps_ahead",
    "counter_repeat": "duplicate_frames",
}


@dataclass(frozen=True)
class MonitorConfig:
    stale_s: float = 0.2  # an input older than this is stale (as the estimator's)
    stuck_s: float = 0.5  # the same accelerometer reading this long: stuck
    accel_limit_mps2: float = 15.0  # beyond this a longitudinal reading is not physical
    spike_mps2: float = 4.0  # this far from the recent median: a spike (50x the noise)
    spike_window: int = 5  # accepted readings in that median
    bias_mps2: float = 0.5  # mean inclination residual beyond this: a bias step
    bias_window_s: float = 3.0
    wheel_tol_mps: float = 0.6  # wheels disagree beyond tol + frac * speed (6x the noise)
    wheel_tol_frac: float = 0.05
    wheel_zero_mps: float = 0.05  # a wheel reading at most this while the others move
    moving_mps: float = 1.0  # wheel checks only above this speed
    hold_s: float = 1.5  # a fault stays named this long after it was last seen

    def __post_init__(self) -> None:
        for name in ("stale_s", "stuck_s", "accel_limit_mps2", "spike_mps2", "bias_mps2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not self.bias_window_s > 0.0 or not self.hold_s > 0.0:
            raise ValueError("bias_window_s and hold_s must be > 0")
        if self.spike_window < 1:
            raise ValueError("spike_window must be >= 1")
        for name in ("wheel_tol_mps", "wheel_tol_frac", "wheel_zero_mps", "moving_mps"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")


@dataclass
class InputMonitor:
    config: MonitorConfig = field(default_factory=MonitorConfig)
    events: Counter[str] = field(default_factory=Counter)  # readings/frames per fault
    gated: Counter[str] = field(default_factory=Counter)  # readings kept from the estimator
    _seen: dict[str, float] = field(default_factory=dict)  # fault -> last time seen
    _t_first: float | None = None
    _t_wheel: float = -math.inf
    _t_imu: float = -math.inf
    _last_a: float | None = None
    _moving = False  # the wheels' median speed is above moving_mps
    _same_since: float = -math.inf
    _recent: deque[float] = field(default_factory=deque)
    _residuals: deque[tuple[float, float]] = field(default_factory=deque)
    _residual_sum: float = 0.0

    def _flag(self, name: str, t: float) -> None:
        self.events[name] += 1
        self._seen[name] = max(self._seen.get(name, -math.inf), t)

    # -- frames --------------------------------------------------------------------------
    def frame_time(self, t: float, clock: float) -> None:
        """Every frame with a usable timestamp: one behind the clock is late."""
        if self._t_first is None:
            self._t_first = t
        if t < clock:
            self._flag("late_frames", clock)

    def rejected(self, reason: str, clock: float) -> None:
        name = REJECTION_FAULTS.get(reason)
        if name is not None:
            self._flag(name, clock)

    def clock_step(self, clock: float) -> None:
        self._flag("clock_step", clock)

    # -- accelerometer -------------------------------------------------------------------
    def accel(self, t: float, a: float) -> bool:
        """True: the estimator may use this reading."""
        cfg = self.config
        if a != self._last_a:
            self._last_a, self._same_since = a, t
        elif self._moving and t - self._same_since >= cfg.stuck_s:
            return self._gate("imu_stuck", t)
        recent = self._recent
        if t - self._t_imu > cfg.stale_s:
            recent.clear()  # after a gap the old readings say nothing
        if abs(a) > cfg.accel_limit_mps2 or (
            len(recent) >= min(3, cfg.spike_window)
            and abs(a - statistics.median(recent)) > cfg.spike_mps2
        ):
            return self._gate("imu_spike", t)
        recent.append(a)
        if len(recent) > cfg.spike_window:
            recent.popleft()
        self._t_imu = max(self._t_imu, t)
        return True

    def _gate(self, name: str, t: float) -> bool:
        self._flag(name, t)
        self.gated[name] += 1
        return False

    def inclination_residual(self, t: float, r: float) -> None:
        """a_sensor - dv/dt - g p(s) in m/s^2 (filtered signals against the map)."""
        cfg = self.config
        res = self._residuals
        res.append((t, r))
        self._residual_sum += r
        while res and res[0][0] < t - cfg.bias_window_s:
            self._residual_sum -= res.popleft()[1]
        span = t - res[0][0]
        if span >= 0.9 * cfg.bias_window_s and abs(self._residual_sum / len(res)) > cfg.bias_mps2:
            self._flag("imu_bias", t)

    def residuals_reset(self) -> None:
        """The inclination filters restarted: the window starts again."""
        self._residuals.clear()
        self._residual_sum = 0.0

    # -- wheel speeds --------------------------------------------------------------------
    def wheels(self, t: float, fl: float, fr: float, rl: float, rr: float, traction: bool) -> float:
        """The speed v_m the estimator may use: the four wheels' mean, or without the
        wheel(s) a check has found wrong."""
        self._t_wheel = max(self._t_wheel, t)
        w = (fl, fr, rl, rr)
        v = 0.25 * (fl + fr + rl + rr)  # = WheelSpeeds.v_m, bit for bit
        cfg = self.config
        med = statistics.median(w)
        self._moving = med > cfg.moving_mps
        if not self._moving:
            return v
        tol = cfg.wheel_tol_mps + cfg.wheel_tol_frac * med
        if max(w) - min(w) <= tol:
            return v
        for i, wi in enumerate(w):
            others = w[:i] + w[i + 1 :]
            if max(others) - min(others) <= tol and abs(wi - statistics.median(others)) > tol:
                name = "wheel_failed" if wi <= cfg.wheel_zero_mps else "wheel_disagreement"
                self._gate(name, t)
                return sum(others) / 3.0
        front, rear = 0.5 * (fl + fr), 0.5 * (rl + rr)
        if abs(fl - fr) <= tol and abs(rl - rr) <= tol:
            self._gate("wheel_slip", t)
            return min(front, rear) if traction else max(front, rear)
        self._gate("wheel_disagreement", t)
        return med

    # -- state ---------------------------------------------------------------------------
    def active(self, t: float) -> list[str]:
        """The faults active at t, in FAULT_BITS order."""
        cfg = self.config
        start = self._t_first if self._t_first is not None else t
        stale = {
            "wheel_speed_stale": t - max(self._t_wheel, start) > cfg.stale_s,
            "imu_stale": t - max(self._t_imu, start) > cfg.stale_s,
        }
        return [
            name
            for name in FAULT_BITS
            if stale.get(name, False) or t - self._seen.get(name, -math.inf) <= cfg.hold_s
        ]

    def flags(self, t: float) -> int:
        return sum(1 << FAULT_BITS[name] for name in self.active(t))
