"""Odometry + map-matching filter: state [s, eps, f] (beyond the paper).

The wheels give the distance driven up to their scale error eps (v_m = (1 + eps) v); the
grade-profile matcher gives position fixes. A Kalman filter over [s, eps] drives the
odometer and corrects it with the fixes, so the scale error is learned from the map
alone. Unlike the paper's EKF, the accelerometer is not in the process model: learning a
0.5 % scale error from accelerometer integration needs the map's grade far better than
elevation data give it (a 0.5 % grade error over one 10 s acceleration is already a 4 %
error in the speed gained), so here it only feeds the inclination profile. The
covariance grows honestly with distance where the road is flat and nothing corrects it.

Process, per wheel-speed sample (ds_m the trapezoid distance of the wheel speeds):
    s' = s + ds_m / (1 + eps),   eps' = eps + w_eps
Measurement: a position fix, s_fix = s + f + n.

f is the fix's own error. Fixes are not independent: each compares the last 800 m of
road with the map, 200 m after the previous one, so consecutive fixes share three
quarters of their window, of its sensor noise and of the map's error along it. Taken as
independent, the filter counted the same error four times and followed it (its 2-sigma
band covered the error 56-80 % of the time on the hilly drive, seeds 1-3). So f is a state: at each
fix it decays by the windows' overlap rho (f' = rho f + w, var w = sigma^2 (1 - rho^2),
sigma the fix's std: a first-order Gauss-Markov error, rho = 1 - distance / window, the
correlation of two averages over windows that far apart), and a small white part n
(``fix_white_fraction`` of the variance) keeps the update regular. Pure:
numpy, the per-sample drive written out in floats; Joseph-form updates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.dead_reckoning import DeadReckoning
from vehicle_stack.estimation.map_filter import (
    CHI2_1DOF_999,
    FilterState,
    Innovation,
    ThetaNoise,
)
from vehicle_stack.messages import EstimatorMode


@dataclass(frozen=True)
class OdometryNoise:
    initial_s_std_m: float = 0.5
    initial_eps_std: float = 0.01  # tires: +-1 % is a worn or under-inflated tire
    eps_rw_per_sqrt_m: float = 1e-6  # slow change of the scale (pressure, temperature)
    fix_white_fraction: float = 0.05  # share of a fix's variance that is its own (white)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not value >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        if not 0.0 < self.fix_white_fraction <= 1.0:
            raise ValueError("fix_white_fraction must be in (0, 1]")


class OdometryFilter:
    """The estimator's :class:`~vehicle_stack.estimation.map_filter.MapFilter` of map
    odometry: driven by the wheel distance, corrected by position fixes; the accelerometer,
    the wheel speed as a measurement and theta_m are not used (theta_m feeds only the
    matcher's inclination profile)."""

    n = 3

    def __init__(self, noise: OdometryNoise, s0_m: float) -> None:
        self.noise = noise
        self.x = np.array([s0_m, 0.0, 0.0])
        self.P = np.diag([noise.initial_s_std_m**2, noise.initial_eps_std**2, 0.0])

    @property
    def eps(self) -> float:
        return float(self.x[1])

    def start(self, v_mps: float) -> None:
        """Nothing: the state has no speed."""

    def propagate(
        self,
        dt: float,
        a_sensor: float | None,
        accel_std: float,
        no_accel_std: float,
        max_step_s: float,
    ) -> None:
        """Nothing: the accelerometer is not in the process (the wheels drive it)."""

    def drive(self, ds_m: float, wheel_std: float, dt: float) -> None:
        """Drive the odometer distance ds_m (wheel noise wheel_std over dt seconds)."""
        if ds_m <= 0.0 and dt <= 0.0:
            return
        x, P = self.x, self.P
        eps = float(x[1])
        f = -ds_m / (1.0 + eps) ** 2  # F = I + f e_0 e_1^T: ds / (1 + eps) by eps
        x[0] += ds_m / (1.0 + eps)
        # F P F^T + Q written out in floats, in place (numpy costs about 1 us a call on
        # 3x3): F adds f times row 1 to row 0, F^T f times column 1 to column 0
        (p00, p01, p02), (p10, p11, p12), (p20, p21, _) = P.tolist()
        r00, r01 = p00 + f * p10, p01 + f * p11
        P[0, 0] = r00 + r01 * f + (wheel_std * dt) ** 2
        P[0, 1], P[0, 2] = r01, p02 + f * p12
        P[1, 0], P[2, 0] = p10 + p11 * f, p20 + p21 * f
        P[1, 1] = p11 + self.noise.eps_rw_per_sqrt_m**2 * abs(ds_m)

    def anchor(self, s_m: float, var: float) -> None:
        """Position known from a fix (a global start's lock): s = s_m, its error that
        fix's error, which the next fix, sharing most of its window, shares too."""
        self.x[0], self.x[2] = s_m, 0.0
        self.P[[0, 2], :] = 0.0
        self.P[:, [0, 2]] = 0.0
        self.P[0, 0] = self.P[2, 2] = var
        self.P[0, 2] = self.P[2, 0] = -var  # e_s = f_lock, e_f = -f_lock

    def anchor_scaled(self, s_m: float, eps: float, cov: npt.NDArray[np.float64]) -> None:
        """s and eps from a growing window's fix: the fix used every sample since the
        known start and the same priors, so it replaces [s, eps]; f, the sliding fixes'
        own error, starts at 0 (the next fix's window is new road)."""
        self.x[:] = (s_m, eps, 0.0)
        self.P[:] = 0.0
        self.P[:2, :2] = cov

    def update_speed(self, v_m: float, wheel_std: float, force: bool = False) -> Innovation | None:
        """None: the wheel speeds drive the process (``drive``), they are no measurement."""
        return None

    def update_theta(
        self, theta_m: float, tau_s: float, theta_std: ThetaNoise
    ) -> Innovation | None:
        """None: theta_m is not a measurement of this filter."""
        return None

    def update_position(
        self, shift_m: float, std_m: float, force: bool = False, correlation: float = 0.0
    ) -> Innovation:
        """A position fix: the true s is the estimate plus shift_m (std std_m), its error
        correlated by ``correlation`` (0..1) with the previous fix's."""
        rho = min(max(correlation, 0.0), 1.0)
        var = std_m**2
        white = self.noise.fix_white_fraction * var
        # the fix error's own step: f' = rho f + w
        x, P = self.x.copy(), self.P.copy()
        x[2] *= rho
        P[2, :] *= rho
        P[:, 2] *= rho
        P[2, 2] += (var - white) * (1.0 - rho**2)
        H = np.array([1.0, 0.0, 1.0])
        y = shift_m - x[2]
        PHt = P @ H
        s_var = float(H @ PHt) + white
        nis = y * y / s_var
        if nis > CHI2_1DOF_999 and not force:
            return Innovation(y, s_var, nis, False)
        K = PHt / s_var
        IKH = np.eye(3) - np.outer(K, H)
        self.x = x + K * y
        self.P = IKH @ P @ IKH.T + white * np.outer(K, K)
        return Innovation(y, s_var, nis, True)

    def mode(self, wheels_stale: bool) -> EstimatorMode:
        """Map odometry, whether the wheel speeds are stale or not."""
        return EstimatorMode.MAP_ODOMETRY

    def state_at(
        self, t: float, t_predicted: float | None, odometer: DeadReckoning, wheel_var: float
    ) -> FilterState | None:
        """s at the odometer's last wheel speed, extrapolated to t at that speed over
        1 + eps (variance ``wheel_var``, p_sv unknown); None before the first wheel speed.
        ``t_predicted`` is not used."""
        if odometer.t is None:
            return None
        v = odometer.v_mps / (1.0 + self.eps)
        dt = max(t - odometer.t, 0.0)
        return FilterState(
            float(self.x[0]) + v * dt,
            v,
            float(self.P[0, 0]) + wheel_var * dt * dt,
            math.nan,
            wheel_var,
        )
