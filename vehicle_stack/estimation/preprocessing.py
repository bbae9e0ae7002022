"""Streaming preprocessing of the inertial and wheel-speed signals (paper: Inertial
Sensor Noise Filtering and Bias Removal).

theta_m = asin((a_sensor - dv/dt) / g)  (Eq. 3) needs dv/dt from the wheel speeds, which
is far noisier than the accelerometer. Both signals therefore go through the *same*
low-pass response (a Butterworth designed with scipy.signal for each signal's own rate),
so that their difference is g sin(theta) seen through that filter, delayed by its group
delay tau; the EKF compares it with the map tau seconds back. dv/dt is the backward
difference of the filtered speed.

The filters are designed by scipy; the per-sample recursion is written out because
calling ``sosfilt`` once per sample costs ~10 us of overhead for a few multiply-adds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from vehicle_stack.model.vehicle import G


@dataclass
class StreamingLowPass:
    """Butterworth low-pass, second-order sections, state carried from sample to sample."""

    cutoff_hz: float
    rate_hz: float
    order: int = 2
    _sos: np.ndarray = field(init=False, repr=False)
    _z: list[list[float]] = field(init=False, repr=False)
    _primed: bool = field(default=False, init=False)
    _group_delay_s: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 < self.cutoff_hz < 0.5 * self.rate_hz:
            raise ValueError(
                f"cutoff {self.cutoff_hz} Hz must be in (0, rate/2 = {self.rate_hz / 2})"
            )
        self._sos = signal.butter(self.order, self.cutoff_hz, fs=self.rate_hz, output="sos")
        self._z = [[0.0, 0.0] for _ in range(self._sos.shape[0])]
        self._coef = [tuple(float(c) for c in row) for row in self._sos]
        b, a = signal.sos2tf(self._sos)
        _, gd = signal.group_delay((b, a), w=[1e-4], fs=self.rate_hz)
        self._group_delay_s = float(gd[0]) / self.rate_hz  # fixed by the design

    @property
    def group_delay_s(self) -> float:
        """Low-frequency group delay of the filter (its lag for slow signals)."""
        return self._group_delay_s

    def impulse_response(self) -> np.ndarray:
        n = int(40 * self.rate_hz / self.cutoff_hz)
        x = np.zeros(n)
        x[0] = 1.0
        return np.asarray(signal.sosfilt(self._sos, x))

    def reset(self, x0: float) -> None:
        """Start in steady state at x0 (no start-up transient)."""
        zi = signal.sosfilt_zi(self._sos) * x0
        self._z = [[float(r[0]), float(r[1])] for r in zi]
        self._primed = True

    def __call__(self, x: float) -> float:
        if not self._primed:
            self.reset(x)
        y = x
        for (b0, b1, b2, _a0, a1, a2), z in zip(self._coef, self._z, strict=True):
            out = b0 * y + z[0]
            z[0] = b1 * y - a1 * out + z[1]
            z[1] = b2 * y - a2 * out
            y = out
        return y


@dataclass
class InclinationMeter:
    """theta_m (Eq. 3) from the accelerometer and the wheel speeds, through matched filters.

    ``accel(t, a_sensor)`` at the IMU rate, ``speed(t, v_m)`` at the wheel rate; ``theta``
    is then available after each speed sample (None until both filters have run).
    """

    cutoff_hz: float
    imu_rate_hz: float
    wheel_rate_hz: float
    _acc: StreamingLowPass = field(init=False)
    _vel: StreamingLowPass = field(init=False)
    _a_f: float | None = field(default=None, init=False)
    _v_f: float | None = field(default=None, init=False)
    _t_first: float | None = field(default=None, init=False)  # first speed since a reset
    _gain_a2: float = field(default=0.0, init=False)
    _gain_dv2: float = field(default=0.0, init=False)
    _enbw_hz: float = field(default=1.0, init=False)
    _t_v: float | None = field(default=None, init=False)
    dv_dt: float | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self._acc = StreamingLowPass(self.cutoff_hz, self.imu_rate_hz)
        self._vel = StreamingLowPass(self.cutoff_hz, self.wheel_rate_hz)
        h_a = self._acc.impulse_response()
        h_v = self._vel.impulse_response()
        dh_v = np.diff(h_v, prepend=0.0) * self.wheel_rate_hz
        self._gain_a2 = float(h_a @ h_a)  # white-noise power gains
        self._gain_dv2 = float(dh_v @ dh_v)
        self._enbw_hz = 0.5 * self.wheel_rate_hz * float(h_v @ h_v)  # one-sided, DC gain 1

    def noise_std(self, accel_std: float, wheel_std: float, update_period_s: float) -> float:
        """Std of theta_m for white sensor noise, inflated for the filter's correlation.

        Each input's white noise passes the filter (and, for the speed, the difference);
        successive theta_m updates closer than the filter's correlation time carry the
        same noise, so the per-update std is inflated by sqrt(correlation / period).
        """
        var = (accel_std**2 * self._gain_a2 + wheel_std**2 * self._gain_dv2) / G**2
        return math.sqrt(var * self.inflation(update_period_s))

    def inflation(self, update_period_s: float) -> float:
        """Variance inflation for updates closer than the filter's correlation time."""
        return max(1.0, 1.0 / (2.0 * self._enbw_hz * update_period_s))

    @property
    def delay_s(self) -> float:
        """Lag of theta_m behind the road: the filters' group delay, plus half a wheel
        period for the backward difference."""
        return self._vel.group_delay_s + 0.5 / self.wheel_rate_hz

    def accel(self, a_sensor: float) -> None:
        self._a_f = self._acc(a_sensor)

    def speed(self, t: float, v_m: float) -> None:
        if self._t_first is None:
            self._t_first = t
        v_f = self._vel(v_m)
        if self._v_f is not None and self._t_v is not None and t > self._t_v:
            self.dv_dt = (v_f - self._v_f) / (t - self._t_v)
        self._v_f, self._t_v = v_f, t

    def reset(self) -> None:
        """Forget the filter state (after a gap in either signal)."""
        self._acc = StreamingLowPass(self.cutoff_hz, self.imu_rate_hz)
        self._vel = StreamingLowPass(self.cutoff_hz, self.wheel_rate_hz)
        self._a_f = self._v_f = self._t_v = self.dv_dt = self._t_first = None

    def settled(self, t: float) -> bool:
        """The filters' start-up transient is over at t: three time constants of the
        cutoff (6 s at 0.5 Hz) since the first speed after a (re)start. The filters start
        in steady state at their first input, so a car accelerating then reads its
        acceleration as grade until they catch up."""
        return self._t_first is not None and t - self._t_first >= 3.0 / self.cutoff_hz

    @property
    def theta(self) -> float | None:
        if self._a_f is None or self.dv_dt is None:
            return None
        return math.asin(min(max((self._a_f - self.dv_dt) / G, -1.0), 1.0))
