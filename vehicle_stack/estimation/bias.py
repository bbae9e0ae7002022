"""The paper's accelerometer bias calibration (Localization Results, after Eq. 8).

On a calibration stretch where the position is known (the paper: GPS still on), the
measured inclination theta_n(t) (Eq. 3, through the same matched low-passes as the
filter's theta_m) is compared with the map's theta_map(t) = asin(p(s(t - tau))), tau the
filters' lag. Their difference is the bias term of Eq. 8,

    e_slope(t) = theta_n(t) - theta_map(t) ~ b t            (the paper)
               ~ b0 + b t                                   (with an offset, the default)

and b (b0) is fitted by linear least squares. The stack's config takes the bias as an
acceleration, ``estimator.bias_calibration = [g b0, g b]`` (m/s^2, m/s^3): theta_n is
asin((a_sensor + bias - dv/dt) / g), so an accelerometer bias beta shifts it by
beta / (g cos theta), within 0.2 % of beta / g on grades up to 6 %.

The alternative, beyond the paper, is the bias as a third EKF state (``estimate_bias``):
no calibration stretch is needed. Pure numpy: arrays in, a fit out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.preprocessing import InclinationMeter
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import G

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BiasFit:
    b0_rad: float  # offset of e_slope (0 in the paper's form)
    b_rad_per_s: float  # the paper's b
    b0_std_rad: float  # standard errors of the fit (white residuals assumed)
    b_std_rad_per_s: float
    residual_rad: float  # RMS of e_slope - (b0 + b t)
    samples: int
    t_first_s: float
    t_last_s: float

    @property
    def accel_calibration(self) -> tuple[float, float]:
        """(b0, b1) for ``estimator.bias_calibration``: m/s^2 and m/s^3."""
        return G * self.b0_rad, G * self.b_rad_per_s


def fit_linear_bias(t: Array, e_slope: Array, with_offset: bool = True) -> BiasFit:
    """Least-squares fit of e_slope(t) ~ b0 + b t (b0 = 0 when ``with_offset`` is False)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e_slope, dtype=float)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError("t and e_slope must be 1-D arrays of the same length")
    keep = np.isfinite(t) & np.isfinite(e)
    t, e = t[keep], e[keep]
    n_par = 2 if with_offset else 1
    if t.size <= n_par or float(np.ptp(t)) <= 0.0:
        raise ValueError(f"need more than {n_par} finite samples over a time span to fit")
    A = np.column_stack([np.ones_like(t), t]) if with_offset else t[:, None]
    coef, *_ = np.linalg.lstsq(A, e, rcond=None)
    resid = e - A @ coef
    dof = t.size - n_par
    sigma2 = float(resid @ resid) / dof
    cov = sigma2 * np.linalg.inv(A.T @ A)
    b0, b0_std = (float(coef[0]), math.sqrt(cov[0, 0])) if with_offset else (0.0, 0.0)
    return BiasFit(
        b0_rad=b0,
        b_rad_per_s=float(coef[-1]),
        b0_std_rad=b0_std,
        b_std_rad_per_s=math.sqrt(float(cov[-1, -1])),
        residual_rad=math.sqrt(float(resid @ resid) / t.size),
        samples=int(t.size),
        t_first_s=float(t[0]),
        t_last_s=float(t[-1]),
    )


@dataclass(frozen=True)
class InclinationTrace:
    """theta_n(t) after each wheel-speed sample, the speed then, and the filters' lag."""

    t: Array
    theta: Array
    v: Array
    delay_s: float


def measured_inclination(
    t: Array,
    is_accel: Array,
    value: Array,
    meter: InclinationMeter,
) -> InclinationTrace:
    """Run the inclination meter over a stream of samples in arrival order: accelerometer
    readings (``is_accel``) and mean wheel speeds, each at time t."""
    ts: list[float] = []
    thetas: list[float] = []
    vs: list[float] = []
    for tk, acc, x in zip(t.tolist(), is_accel.tolist(), value.tolist(), strict=True):
        if acc:
            meter.accel(x)
            continue
        meter.speed(tk, x)
        theta = meter.theta
        if theta is not None:
            ts.append(tk)
            thetas.append(theta)
            vs.append(x)
    return InclinationTrace(np.asarray(ts), np.asarray(thetas), np.asarray(vs), meter.delay_s)


def slope_error(
    trace: InclinationTrace,
    t_ref: Array,
    s_ref: Array,
    grade_map: GradeMap,
    moving_mps: float = 1.0,
) -> tuple[Array, Array]:
    """e_slope(t) = theta_n(t) - asin(p(s(t - tau))) where the vehicle moves on the map;
    s(t) interpolated from the reference positions (t_ref increasing)."""
    t_lag = trace.t - trace.delay_s
    inside = (t_lag >= t_ref[0]) & (t_lag <= t_ref[-1]) & (trace.v > moving_mps)
    s = np.interp(t_lag[inside], t_ref, s_ref)
    on_map = (s >= grade_map.s_min) & (s <= grade_map.s_max)
    theta_map = np.arcsin(np.clip(np.asarray(grade_map.grade_at(s[on_map])), -1.0, 1.0))
    return trace.t[inside][on_map], trace.theta[inside][on_map] - theta_map
