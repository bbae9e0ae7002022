"""The posterior Cramér-Rao lower bound (PCRLB) of position on a grade map.

No estimator of the position from the same signals, map and priors can have a mean
squared error below ``[J^-1]_ss``, J the Fisher information of the Tichavský-Muravchik-
Nehorai recursion (IEEE Trans. Signal Processing 46(5), 1998)

    J_{k+1} = D22 - D21 (J_k + D11)^-1 D12,

here evaluated along the true trajectory. For a process x' = f(x) + w, w ~ N(0, Q), and
measurements y = h(x) + e, e ~ N(0, R), the D terms are D11 = F^T Q^-1 F,
D12 = D21^T = -F^T Q^-1, D22 = Q^-1 + H^T R^-1 H (F, H the Jacobians at the true state),
and the matrix inversion lemma turns the recursion into

    J_{k+1} = (Q + F J_k^-1 F^T)^-1 + H^T R^-1 H,

which is carried here on P = J^-1 (``_predict``, ``_update``). That form allows what the
D form does not: a singular Q (the scale error and the bias rate are constants, the
position's noise is that of the speed) and exactly known priors (the start, P = 0). No
library provides the recursion (filterpy's filters estimate, they do not bound), so it is
written out; the test checks it against the D form and against a Kalman filter.

The model (the simulator's, ``sim/plant.py`` and ``sim/sensors.py``):

- state x = [s, v, eps] and, where the scenario draws them, b (the accelerometer bias),
  r (its drift rate, constant: the simulator's bias drifts linearly, b = b0 + r t) and d
  (the map's grade error at the vehicle);
- process: the accelerometer drives the speed, as the estimators use it, with the
  plant's trapezoid in s: over a step dt, with the accelerometer reading a_m (the mean
  acceleration over the step plus g p(s) + b + noise),
  v' = v + (a_m - g (p(s) + d) - b) dt,  s' = s + v dt + (a_m - g (p(s) + d) - b) dt^2 / 2;
  the accelerometer's noise (and quantization, as uniform noise of variance q^2 / 12)
  is the process noise. The grade's slope dp/ds (the true road's) is where the position
  information comes from: F[v, s] = -g dp/ds dt;
- measurement: the mean of the wheel speeds, (1 + eps) v + noise (each wheel's white
  noise plus its quantization q^2 / 12, over the number of wheels). At standstill the
  simulator's wheels read exactly 0: a measurement of v with ``STANDSTILL_STD``.
  The four wheels' own scale errors differ by 0.05 %; their mean is the one eps (the
  spread carries almost no information on v: leaving it out raises the bound by a
  negligible amount).
- theta_m (Eq. 3) is not a measurement here: it is made of the same accelerometer and
  wheel-speed samples (a_sensor - dv_m/dt, low-passed), which the model above already
  uses in full. Counting it as an independent sensor would count them twice and give a
  "bound" that no estimator can reach (estimation.md: why the default is not the EKF).
- the map error, where the prior map is not exact, is augmented as a state d: a
  first-order Gauss-Markov process along s (std ``grade_std``, correlation length
  ``corr_m``, d' = phi d + w, phi = exp(-|v| dt / L)). A state and not extra white
  measurement or process noise because the error is correlated over about 100 m, the
  same length over which the grade carries position information: as white noise it would
  average out over a window and make the bound too optimistic.

Pure numpy, arrays in, arrays out. Not called in the control loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.model.vehicle import G

Array = npt.NDArray[np.float64]

STANDSTILL_STD = 1e-3  # m/s: the simulator's wheels read exactly 0 at standstill
IS_S, IS_V, IS_EPS = 0, 1, 2


@dataclass(frozen=True)
class Sensors:
    """The sensors as the true model has them (white noise std per sample, the
    resolution, the sample rate)."""

    accel_std_mps2: float
    wheel_std_mps: float  # per wheel
    imu_rate_hz: float = 100.0
    wheel_rate_hz: float = 50.0
    accel_quantum_mps2: float = 0.0
    wheel_quantum_mps: float = 0.0
    n_wheels: int = 4  # wheel speeds averaged into one v_m

    @property
    def accel_var(self) -> float:
        """Variance of one accelerometer sample: white noise plus q^2 / 12."""
        return self.accel_std_mps2**2 + self.accel_quantum_mps2**2 / 12.0

    @property
    def wheel_var(self) -> float:
        """Variance of one mean wheel speed: each wheel's noise plus q^2 / 12, averaged."""
        return (self.wheel_std_mps**2 + self.wheel_quantum_mps**2 / 12.0) / self.n_wheels


@dataclass(frozen=True)
class Priors:
    """Std of the start distribution of each state (0: known exactly, and for the bias,
    its rate and the map error: not in the problem, no state)."""

    s_std_m: float = 0.0
    v_std_mps: float = 0.0
    eps_std: float = 0.0
    bias_std_mps2: float = 0.0
    bias_rate_std_mps3: float = 0.0


@dataclass(frozen=True)
class MapError:
    """The prior map's grade error (map - road) as a first-order Gauss-Markov process
    along s: std and correlation length. ``grade_std = 0``: the map is exact."""

    grade_std: float = 0.0
    corr_m: float = 100.0


@dataclass(frozen=True)
class BoundModel:
    """The true model the bound is for: the sensors, the start distributions and the
    map's error; the states in the problem follow from them (``layout``)."""

    sensors: Sensors
    priors: Priors
    map_error: MapError = MapError()

    def layout(self) -> tuple[int, int, int, int]:
        """(n, index of b, of r, of d); -1 where the state is not in the problem."""
        n = 3
        i_b = i_r = i_d = -1
        if self.priors.bias_std_mps2 > 0.0 or self.priors.bias_rate_std_mps3 > 0.0:
            i_b, n = n, n + 1
        if self.priors.bias_rate_std_mps3 > 0.0:
            i_r, n = n, n + 1
        if self.map_error.grade_std > 0.0:
            i_d, n = n, n + 1
        return n, i_b, i_r, i_d


def trajectory_bound(
    t: Array, s: Array, v: Array, slope: Array, eps: float, wheel: Array, model: BoundModel
) -> Array:
    """The bound on the position's std at each step of a true trajectory.

    ``t``, ``s``, ``v``: the process steps (one per accelerometer sample, s and v the true
    state at t); ``slope``: the true road's dp/ds at s; ``eps``: the true wheel-scale
    error (the mean of the wheels'); ``wheel``: True where a wheel speed is sampled at
    that step. The accelerometer's variance per step is that of one sample, so ``t``
    must step at the IMU rate (``route_bound`` aggregates longer steps). The start is
    t[0], with the priors of ``model``; a wheel speed there is applied. Returns
    sqrt([J^-1]_ss) after each step's update.
    """
    n, i_b, i_r, i_d = model.layout()
    pr = model.priors
    var0 = [pr.s_std_m**2, pr.v_std_mps**2, pr.eps_std**2]
    if i_b >= 0:
        var0.append(pr.bias_std_mps2**2)
    if i_r >= 0:
        var0.append(pr.bias_rate_std_mps3**2)
    if i_d >= 0:
        var0.append(model.map_error.grade_std**2)
    P = np.diag(var0)
    q_a = model.sensors.accel_var
    r_w = model.sensors.wheel_var
    out = np.empty(t.size)
    for k in range(t.size):
        if k > 0:
            P = _predict(P, float(t[k] - t[k - 1]), k - 1, v, slope, q_a, model)
        if wheel[k]:
            P = _update_speed(P, float(v[k]), eps, r_w, n)
        out[k] = math.sqrt(max(float(P[IS_S, IS_S]), 0.0))
    return out


def _predict(
    P: Array, dt: float, k: int, v: Array, slope: Array, q_a: float, model: BoundModel
) -> Array:
    """P' = F P F^T + Q over one step from the true state at k (module docstring)."""
    n, i_b, i_r, i_d = model.layout()
    F = np.eye(n)
    half = 0.5 * dt * dt
    F[IS_S, IS_V] = dt
    F[IS_V, IS_S] = -G * float(slope[k]) * dt
    F[IS_S, IS_S] -= G * float(slope[k]) * half
    g_noise = np.zeros(n)  # how the acceleration's noise enters: -(half, dt)
    g_noise[IS_S], g_noise[IS_V] = -half, -dt
    Q = q_a * np.outer(g_noise, g_noise)
    if i_b >= 0:
        F[IS_V, i_b], F[IS_S, i_b] = -dt, -half
    if i_r >= 0:
        F[i_b, i_r] = dt
    if i_d >= 0:
        me = model.map_error
        phi = math.exp(-abs(float(v[k])) * dt / me.corr_m)
        F[IS_V, i_d], F[IS_S, i_d] = -G * dt, -G * half
        F[i_d, i_d] = phi
        Q[i_d, i_d] = me.grade_std**2 * (1.0 - phi * phi)
    P = F @ P @ F.T + Q
    return 0.5 * (P + P.T)


def _update_speed(P: Array, v: float, eps: float, r: float, n: int) -> Array:
    """J += H^T R^-1 H for v_m = (1 + eps) v + noise, on P (the Kalman form of the same
    information update); at standstill the reading is exact (``STANDSTILL_STD``)."""
    H = np.zeros(n)
    H[IS_V] = 1.0 + eps
    H[IS_EPS] = v
    if v <= 0.0:
        r = STANDSTILL_STD**2
    PH = P @ H
    P = P - np.outer(PH, PH) / (float(H @ PH) + r)
    return 0.5 * (P + P.T)


def route_bound(
    s_m: Array,
    grade: Array,
    v_mps: Array,
    model: BoundModel,
    s0_m: float,
    lengths_m: Array,
    step_s: float = 0.1,
) -> Array:
    """The bound on the position's std after each of ``lengths_m`` of driving from a known
    start ``s0_m`` on a route's map, without a true trajectory (``map assess``).

    - ``s_m``, ``grade``: the route's grade profile p(s) (the grade taken as the truth;
      its error, if the map is not exact, is ``model.map_error``);
    - ``v_mps``: a nominal speed profile at ``s_m``, > 0 (a drive that stops carries
      more information on the bias at the stop: the bound is for driving through);
    - ``model``: sensors, priors and map error. ``s_std_m`` is the start's accuracy
      (normally 0). ``v_std_mps`` matters: a car driving through s0 has its speed
      unknown (a large std, e.g. 30 m/s: the wheel speeds then fix (1 + eps) v only);
      a speed known exactly at s0 lets the accelerometer tell the scale error;
    - the drive is stepped in time at ``step_s``: each step's accelerometer variance is
      one sample's over the samples it holds, each wheel update the mean of the wheel
      samples of the step (the same information, fewer steps: 0.1 s against 0.01 s moves
      the bound by well under a percent on the bundled roads, tests/estimation/test_bound).

    Returns the std [m] at s0 + each length (NaN past the route's end).
    """
    lengths = np.asarray(lengths_m, dtype=float)
    if np.any(np.asarray(v_mps) <= 0.0):
        raise ValueError("route_bound needs a nominal speed > 0 everywhere")
    s_end = s0_m + float(np.max(lengths))
    s_last = min(s_end, float(s_m[-1]))
    slope_all = np.gradient(grade, s_m)
    ss = [s0_m]
    while ss[-1] < s_last:
        ss.append(ss[-1] + float(np.interp(ss[-1], s_m, v_mps)) * step_s)
    s = np.asarray(ss)
    v = np.asarray(np.interp(s, s_m, v_mps), dtype=float)
    slope = np.asarray(np.interp(s, s_m, slope_all), dtype=float)
    t = step_s * np.arange(s.size, dtype=float)
    sn = model.sensors
    per_step = Sensors(
        accel_std_mps2=math.sqrt(sn.accel_var / max(sn.imu_rate_hz * step_s, 1.0)),
        wheel_std_mps=math.sqrt(sn.wheel_var / max(sn.wheel_rate_hz * step_s, 1.0)),
        n_wheels=1,
    )
    stepped = BoundModel(per_step, model.priors, model.map_error)
    every = max(1, round(1.0 / (sn.wheel_rate_hz * step_s)))  # steps shorter than a sample
    wheel = np.arange(s.size) % every == 0
    sigma = trajectory_bound(t, s, v, slope, 0.0, wheel, stepped)
    out = np.interp(s0_m + lengths, s, sigma)
    out[s0_m + lengths > s[-1] + 1e-9] = np.nan
    return np.asarray(out, dtype=float)


def grade_error_statistics(spacing_m: float, errors: Array) -> MapError:
    """A map error's std and correlation length from samples of it: ``errors`` (runs,
    samples) of map - road grade on a grid of ``spacing_m``. The length is the integral
    of the autocorrelation up to its first zero (a Gauss-Markov process's L)."""
    e = np.atleast_2d(np.asarray(errors, dtype=float))
    var = float(np.mean(e * e))
    if var <= 0.0:
        return MapError(0.0)
    length = 0.0
    for lag in range(e.shape[1]):
        rho = float(np.mean(e[:, : e.shape[1] - lag] * e[:, lag:])) / var
        if rho <= 0.0:
            break
        length += rho * spacing_m
    return MapError(math.sqrt(var), length)
