"""The paper's EKF on a prior grade map (Localization: Eqs. 4-6, 8), with extensions.

State x = [s, v] (paper), optionally extended by
- b, r: the accelerometer bias and its drift rate, estimated online (so no calibration
  drive is needed): the paper's linear drift b0 + b1 t (Eq. 8) as states;
- eps: the wheel-speed scale error, v_m = (1 + eps) v (a tire-radius error: the reason
  velocity integration drifts);
- d: the map's grade error at the vehicle, a first-order Gauss-Markov process in
  distance (std ``grade_std``, correlation length ``grade_corr_m``). Elevation data are
  wrong by metres over hundreds of metres: the same error enters the process (through
  g p(s)) and the inclination measurement, and the state lets the filter tell it from a
  position error.

Process (Eq. 4, Euler, dt between IMU samples):
    s' = s + v dt
    v' = v + (a_sensor - b - g (p(s) + d)) dt + w dt
    b' = b + r dt + w_b,   r' = r,   eps' = eps,   d' = phi d + w_d,  phi = exp(-v dt / L)
Measurements:
    v_m     = (1 + eps) v + eta_v                                (Eq. 6)
    theta_m = asin(p(s - v tau) + d) + b / g + eta_theta        (Eqs. 6, 8)
theta_m comes out of a low-pass filter whose group delay is tau: it is compared with the
map where the vehicle was tau seconds ago. With the bias state off, theta_m and a_sensor
arrive bias-corrected (the paper's calibrated b t). With the grade-error state off, the
map error is allowed for as white process noise of the same power.

Updates use the Joseph form, so the covariance stays symmetric positive definite, and a
chi-square gate on the normalized innovation squared rejects outliers. The paper's filter
(n = 2, no extension state) predicts and updates in plain floats (kalman2.py: numpy's
per-call cost dominates on 2x2 matrices), the extended ones with numpy. Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation import kalman2
from vehicle_stack.estimation.dead_reckoning import DeadReckoning
from vehicle_stack.estimation.map_filter import (
    CHI2_1DOF_999,
    FilterState,
    Innovation,
    ThetaNoise,
)
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.messages import EstimatorMode
from vehicle_stack.model.vehicle import G

Array = npt.NDArray[np.float64]

IDX_S, IDX_V = 0, 1


@dataclass(frozen=True)
class EkfNoise:
    """Model noise of the filter. The sensors' white noise is not here: it is learned
    from the signals (estimation/noise.py) and passed to each step."""

    grade_std: float = 0.008  # map grade error (2 m RMSE elevation data: about 0.8 %)
    grade_corr_m: float = 100.0  # its correlation length along the road
    wheel_scale_std: float = 0.005  # tire-radius error allowed for when eps is no state
    bias_rw_mps2_per_sqrt_s: float = 2e-4  # random walk of the bias state
    initial_s_std_m: float = 0.5
    initial_v_std_mps: float = 0.5
    initial_bias_std_mps2: float = 0.1
    initial_bias_rate_std_mps3: float = 1e-4  # MEMS drift: up to a few 1e-5 m/s^2 per s
    initial_eps_std: float = 0.01

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not value >= 0.0:  # also rejects NaN
                raise ValueError(f"{name} must be >= 0")


class GradeMapEKF:
    """The estimator's :class:`~vehicle_stack.estimation.map_filter.MapFilter` of the paper:
    propagated in time by the accelerometer (Eq. 4), the wheel speed and theta_m as
    measurements (Eq. 6); the wheel distance (``drive``) is not used."""

    def __init__(
        self,
        grade_map: GradeMap,
        noise: EkfNoise,
        s0_m: float,
        v0_mps: float = 0.0,
        estimate_bias: bool = True,
        estimate_scale: bool = True,
        estimate_grade_error: bool = True,
        gate: float = CHI2_1DOF_999,
    ) -> None:
        self.map = grade_map
        self.noise = noise
        self.estimate_bias = estimate_bias
        self.estimate_scale = estimate_scale
        self.estimate_grade_error = estimate_grade_error
        var = [noise.initial_s_std_m**2, noise.initial_v_std_mps**2]
        self.i_b = self.i_r = self.i_eps = self.i_d = -1
        if estimate_bias:
            self.i_b, self.i_r = len(var), len(var) + 1
            var += [noise.initial_bias_std_mps2**2, noise.initial_bias_rate_std_mps3**2]
        if estimate_scale:
            self.i_eps = len(var)
            var.append(noise.initial_eps_std**2)
        if estimate_grade_error:
            self.i_d = len(var)
            var.append(noise.grade_std**2)
        self.n = len(var)
        self.x = np.zeros(self.n)
        self.x[IDX_S] = s0_m
        self.x[IDX_V] = v0_mps
        self.P = np.diag(var)
        self._eye = np.eye(self.n)  # read only
        self.gate = gate

    # -- helpers -------------------------------------------------------------------------
    @property
    def bias(self) -> float:
        return float(self.x[self.i_b]) if self.estimate_bias else 0.0

    @property
    def bias_rate(self) -> float:
        return float(self.x[self.i_r]) if self.estimate_bias else 0.0

    @property
    def eps(self) -> float:
        return float(self.x[self.i_eps]) if self.estimate_scale else 0.0

    @property
    def grade_error(self) -> float:
        return float(self.x[self.i_d]) if self.estimate_grade_error else 0.0

    def _grade(self, s: float) -> tuple[float, float]:
        return self.map.grade_and_slope_at(s)

    # -- process -------------------------------------------------------------------------
    def predict(self, dt: float, a_sensor: float, accel_std: float) -> None:
        """Eq. 4 over dt with the accelerometer reading (white noise std accel_std) as the
        known input."""
        if dt <= 0.0:
            return
        if self.n == 2:
            self._predict_paper(dt, a_sensor, accel_std)
            return
        self.x, F, Q = self._transition(dt, a_sensor, accel_std)
        self.P = F @ self.P @ F.T + Q

    def _predict_paper(self, dt: float, a_sensor: float, accel_std: float) -> None:
        """:meth:`predict` of the paper's filter (x = [s, v]) in plain floats: the model of
        :meth:`_transition` without the extension states."""
        s, v = self.x.tolist()
        p, dp = self._grade(s)
        F = (1.0, dt, -G * dp * dt, 1.0)
        Q = (0.0, 0.0, 0.0, self._q_v(v, dt, accel_std))
        x, P = self.x, self.P  # written in place: item by item is the cheapest
        x[IDX_S], x[IDX_V] = s + v * dt, v + (a_sensor - G * p) * dt
        P[0, 0], P[0, 1], P[1, 0], P[1, 1] = kalman2.propagate(P.ravel().tolist(), F, Q)

    def _q_v(self, v: float, dt: float, accel_std: float) -> float:
        """The speed's process noise over dt: the accelerometer's white noise and, without
        the grade-error state, the map's grade error as white noise of the same power (an
        acceleration error correlated over grade_corr_m, i.e. over tau_c = grade_corr_m /
        v)."""
        q_v = accel_std**2 * dt * dt
        if not self.estimate_grade_error:
            nz = self.noise
            tau_c = nz.grade_corr_m / max(abs(v), 1.0)
            q_v += (G * nz.grade_std) ** 2 * 2.0 * tau_c * dt
        return q_v

    def _transition(
        self, dt: float, a_sensor: float, accel_std: float
    ) -> tuple[Array, Array, Array]:
        """Eq. 4 over dt: the predicted state, the Jacobian F and the process noise Q (the
        model, shared by both backends)."""
        nz = self.noise
        x = self.x.copy()
        s, v = x[:2].tolist()  # floats: numpy scalars' arithmetic is several times slower
        p, dp = self._grade(s)
        F = self._eye.copy()
        Q = np.zeros((self.n, self.n))
        F[IDX_S, IDX_V] = dt
        F[IDX_V, IDX_S] = -G * dp * dt
        a = a_sensor - self.bias - G * (p + self.grade_error)
        if self.estimate_bias:
            F[IDX_V, self.i_b] = -dt
            F[self.i_b, self.i_r] = dt
            Q[self.i_b, self.i_b] = nz.bias_rw_mps2_per_sqrt_s**2 * dt
            x[self.i_b] += x[self.i_r] * dt
        if self.estimate_grade_error:
            F[IDX_V, self.i_d] = -G * dt
            phi = math.exp(-abs(v) * dt / nz.grade_corr_m)
            F[self.i_d, self.i_d] = phi
            Q[self.i_d, self.i_d] = nz.grade_std**2 * (1.0 - phi * phi)
            x[self.i_d] *= phi
        Q[IDX_V, IDX_V] = self._q_v(v, dt, accel_std)
        x[IDX_S] = s + v * dt
        x[IDX_V] = v + a * dt
        return x, F, Q

    def bridge(self, dt: float, accel_std: float) -> None:
        """Across a gap in every input: constant speed, an unknown acceleration of std
        accel_std as white noise (the continuous white-acceleration model: Q on [s, v] is
        accel_std^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]]), the bias walking as in predict.
        A speed update after the gap then moves s by about dt/2 times the speed change
        (the trapezoid), not dt times it."""
        if dt <= 0.0:
            return
        F = np.eye(self.n)
        F[IDX_S, IDX_V] = dt
        Q = np.zeros((self.n, self.n))
        q = accel_std**2
        Q[IDX_S, IDX_S] = q * dt**3 / 3.0
        Q[IDX_S, IDX_V] = Q[IDX_V, IDX_S] = q * dt**2 / 2.0
        Q[IDX_V, IDX_V] = q * dt
        if self.estimate_bias:
            F[self.i_b, self.i_r] = dt
            Q[self.i_b, self.i_b] = self.noise.bias_rw_mps2_per_sqrt_s**2 * dt
            self.x[self.i_b] += self.x[self.i_r] * dt
        self.x[IDX_S] += self.x[IDX_V] * dt
        self.P = F @ self.P @ F.T + Q

    def propagate(
        self,
        dt: float,
        a_sensor: float | None,
        accel_std: float,
        no_accel_std: float,
        max_step_s: float,
    ) -> None:
        """Eq. 4 over dt. Longer than ``max_step_s``: a gap in the inputs, bridged at
        constant speed with an unknown acceleration of std ``no_accel_std`` (the distance
        driven in it is not dropped), the reading applied to the last ``max_step_s`` only.
        Without a reading (``a_sensor`` None): constant speed, a_sensor = g p(s) + b, the
        speed's variance grown by (no_accel_std dt)^2."""
        if dt > max_step_s:
            self.bridge(dt - max_step_s, no_accel_std)
            dt = max_step_s
        if a_sensor is None:
            p = float(self.map.grade_at(self.x[IDX_S]))
            a_sensor = G * p + self.bias
            self.P[IDX_V, IDX_V] += (no_accel_std * dt) ** 2
        self.predict(dt, a_sensor, accel_std)

    def start(self, v_mps: float) -> None:
        """The filter starts at the first wheel speed."""
        self.x[IDX_V] = v_mps

    def drive(self, ds_m: float, wheel_std: float, dt: float) -> None:
        """Nothing: the wheel speed is a measurement here (``update_speed``)."""

    # -- measurements --------------------------------------------------------------------
    def _update(self, y: float, H: Array, r: float, force: bool = False) -> Innovation:
        if self.n == 2:
            return self._update_paper(y, H, r, force)
        PHt = self.P @ H
        s_var = float(H @ PHt) + r
        nis = y * y / s_var
        if nis > self.gate and not force:
            return Innovation(y, s_var, nis, False)
        K = PHt / s_var
        self.x = self.x + K * y
        Kc = K[:, None]  # K as a column: Kc * H is np.outer(K, H) without its checks
        IKH = self._eye - Kc * H
        self.P = IKH @ self.P @ IKH.T + r * (Kc * K)
        return Innovation(y, s_var, nis, True)

    def _update_paper(self, y: float, H: Array, r: float, force: bool) -> Innovation:
        """:meth:`_update` of the paper's filter (x = [s, v]) in plain floats (y and r may
        come as numpy scalars, whose arithmetic is several times slower)."""
        y, r = float(y), float(r)
        x, P = self.x, self.P
        p = P.ravel().tolist()
        h = H.tolist()
        (a0, a1), s_var = kalman2.innovation_variance(p, h, r)
        nis = y * y / s_var
        if nis > self.gate and not force:
            return Innovation(y, s_var, nis, False)
        k0, k1 = a0 / s_var, a1 / s_var
        s, v = x.tolist()
        x[IDX_S], x[IDX_V] = s + k0 * y, v + k1 * y
        P[0, 0], P[0, 1], P[1, 0], P[1, 1] = kalman2.joseph_update(p, (k0, k1), h, r)
        return Innovation(y, s_var, nis, True)

    def update_speed(self, v_m: float, wheel_std: float, force: bool = False) -> Innovation:
        """v_m = (1 + eps) v + eta_v (Eq. 6), eta_v of std wheel_std.

        ``force`` skips the gate: when the speed has been gated out for a while, the
        filter, not the wheels, is wrong."""
        v, eps = float(self.x[IDX_V]), self.eps
        H = np.zeros(self.n)
        H[IDX_V] = 1.0 + eps
        r = wheel_std**2
        if self.estimate_scale:
            H[self.i_eps] = v
        else:
            r += (self.noise.wheel_scale_std * v) ** 2
        return self._update(v_m - (1.0 + eps) * v, H, r, force)

    def anchor(self, s_m: float, var: float) -> None:
        """Position known from a fix (a global start's lock): s = s_m with variance var,
        uncorrelated with the other states."""
        self.x[IDX_S] = s_m
        self.P[IDX_S, :] = 0.0
        self.P[:, IDX_S] = 0.0
        self.P[IDX_S, IDX_S] = var

    def anchor_scaled(self, s_m: float, eps: float, cov: Array) -> None:
        """A growing window's fix (s, eps): the position only, as a fix (the EKF's own
        speed updates and process carry the scale, its fix is one more measurement)."""
        self.update_position(s_m - float(self.x[IDX_S]), math.sqrt(max(cov[0, 0], 0.0)))

    def update_position(
        self, shift_m: float, std_m: float, force: bool = False, correlation: float = 0.0
    ) -> Innovation:
        """A position fix: the true s is the estimate plus shift_m (std std_m). The fix's
        ``correlation`` with the previous one is not used: the paper's EKF has no state for
        a fix's error, so consecutive fixes count as independent."""
        H = np.zeros(self.n)
        H[IDX_S] = 1.0
        return self._update(shift_m, H, std_m**2, force)

    def theta_residual(self, theta_m: float, tau_s: float) -> tuple[float, Array]:
        """Innovation y and Jacobian H of theta_m = asin(p(s - v tau) + d) + b / g."""
        s, v = self.x[IDX_S], self.x[IDX_V]
        p, dp = self._grade(s - v * tau_s)
        p += self.grade_error
        dasin = 1.0 / math.sqrt(1.0 - p * p)
        H = np.zeros(self.n)
        H[IDX_S] = dp * dasin
        H[IDX_V] = -tau_s * dp * dasin
        h = math.asin(p)
        if self.estimate_grade_error:
            H[self.i_d] = dasin
        if self.estimate_bias:
            H[self.i_b] = 1.0 / G
            h += self.bias / G
        return theta_m - h, H

    def update_theta(self, theta_m: float, tau_s: float, theta_std: ThetaNoise) -> Innovation:
        """theta_m = asin(p(s - v tau) + d) + b / g + eta_theta (Eqs. 6, 8), eta_theta of
        std ``theta_std(y, H P H^T)``."""
        y, H = self.theta_residual(theta_m, tau_s)
        std = theta_std(y, float(H @ self.P @ H))
        return self._update(y, H, std**2)

    # -- the estimate --------------------------------------------------------------------
    def mode(self, wheels_stale: bool) -> EstimatorMode:
        """Predicting only while the wheel speeds are stale."""
        return EstimatorMode.EKF_PREDICT_ONLY if wheels_stale else EstimatorMode.EKF

    def state_at(
        self, t: float, t_predicted: float | None, odometer: DeadReckoning, wheel_var: float
    ) -> FilterState | None:
        """[s, v] predicted from ``t_predicted`` to t at constant speed (None before the
        first prediction); the odometer is not used."""
        if t_predicted is None:
            return None
        x, P = self.x, self.P
        dt = max(t - t_predicted, 0.0)
        p_ss = P[0, 0] + 2 * dt * P[0, 1] + dt * dt * P[1, 1]
        return FilterState(
            float(x[0] + x[1] * dt),
            float(x[1]),
            float(p_ss),
            float(P[0, 1] + dt * P[1, 1]),
            float(P[1, 1]),
        )


class FilterpyEKF(GradeMapEKF):
    """The same EKF with filterpy's ``ExtendedKalmanFilter`` doing the predict and update
    (``estimator.backend = "filterpy"``): the slow reference to cross-check the fast filter
    with on a user's own logs (the same estimates to 1e-9). The model (state transition,
    F, Q, the measurement Jacobians, the gate) is :class:`GradeMapEKF`'s; filterpy
    propagates the covariance and makes the Joseph-form update. filterpy is imported here
    only, when this backend is chosen."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        from filterpy.kalman import ExtendedKalmanFilter

        super().__init__(*args, **kwargs)
        self.kf = ExtendedKalmanFilter(dim_x=self.n, dim_z=1)

    def predict(self, dt: float, a_sensor: float, accel_std: float) -> None:
        if dt <= 0.0:
            return
        x_next, F, Q = self._transition(dt, a_sensor, accel_std)
        kf = self.kf
        kf.x = self.x.reshape(self.n, 1).copy()
        kf.P = self.P.copy()
        kf.F, kf.Q = F, Q

        def predict_x(u: object = 0) -> None:
            kf.x = x_next.reshape(self.n, 1)

        kf.predict_x = predict_x
        kf.predict()
        self.x = kf.x[:, 0].copy()
        self.P = np.array(kf.P)

    def _update(self, y: float, H: Array, r: float, force: bool = False) -> Innovation:
        s_var = float(H @ self.P @ H) + r
        nis = y * y / s_var
        if nis > self.gate and not force:
            return Innovation(y, s_var, nis, False)
        kf = self.kf
        kf.x = self.x.reshape(self.n, 1).copy()
        kf.P = self.P.copy()
        h_row = H.reshape(1, self.n)
        zero = np.zeros((1, 1))
        # the innovation y is given: z = y against a predicted measurement of 0
        kf.update(
            np.array([[y]]),
            HJacobian=lambda _x: h_row,
            Hx=lambda _x: zero,
            R=np.array([[r]]),
        )
        self.x = kf.x[:, 0].copy()
        self.P = np.array(kf.P)
        return Innovation(y, s_var, nis, True)
