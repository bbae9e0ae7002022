"""What the estimator asks of a map-aided filter of the position s along the grade map.

Two filters implement :class:`MapFilter`: the paper's EKF (ekf.py, ``GradeMapEKF``: the
accelerometer drives the process in time, the wheel speed and the inclination theta_m are
measurements) and map odometry (odometry_filter.py, ``OdometryFilter``: the distance the
wheels turn drives the process, and it has no speed state). Both take the grade-profile
matcher's position fixes and a global start's lock. Each input goes to both: one a filter
does not take is an explicit no-op there (documented on the filter), so that the estimator
needs no switch on the filter type. Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.dead_reckoning import DeadReckoning
from vehicle_stack.messages import EstimatorMode

Array = npt.NDArray[np.float64]

CHI2_1DOF_999 = 10.827566170662733  # scipy.stats.chi2.ppf(0.999, 1): the innovation gate

#: The theta_m noise std of an update, from its innovation y and that innovation's variance
#: H P H^T before the noise (the estimator's covariance matching).
ThetaNoise = Callable[[float, float], float]


@dataclass(frozen=True)
class Innovation:
    y: float
    s: float  # innovation variance
    nis: float  # normalized innovation squared
    accepted: bool


class FilterState(NamedTuple):
    """Position s (m) and speed v (m/s) at a time, with the covariances p_ss, p_sv, p_vv
    (NaN: the filter does not know it)."""

    s_m: float
    v_mps: float
    p_ss: float
    p_sv: float
    p_vv: float


class MapFilter(Protocol):
    """A filter of the position s along the grade map; ``x[0]`` is s (m), ``P`` the
    covariance of the state ``x``."""

    x: Array
    P: Array

    @property
    def eps(self) -> float:
        """The wheel-speed scale error, v_m = (1 + eps) v (0 when not estimated)."""
        ...

    def start(self, v_mps: float) -> None:
        """The first wheel speed: a filter with a speed state starts at it."""
        ...

    def propagate(
        self,
        dt: float,
        a_sensor: float | None,
        accel_std: float,
        no_accel_std: float,
        max_step_s: float,
    ) -> None:
        """``dt`` > 0 seconds pass up to an input, the accelerometer reading ``a_sensor``
        (None: stale) with white noise ``accel_std``; ``no_accel_std`` is the acceleration
        allowed for where none is known, across a gap longer than ``max_step_s`` or
        without an accelerometer."""
        ...

    def drive(self, ds_m: float, wheel_std: float, dt: float) -> None:
        """The wheels turned ``ds_m`` (odometer distance) in ``dt`` seconds, their speed of
        white noise ``wheel_std``."""
        ...

    def update_speed(self, v_m: float, wheel_std: float, force: bool = False) -> Innovation | None:
        """A wheel speed v_m (noise std ``wheel_std``) as a measurement, gated unless
        ``force``; None: the filter takes none."""
        ...

    def update_theta(
        self, theta_m: float, tau_s: float, theta_std: ThetaNoise
    ) -> Innovation | None:
        """An inclination theta_m, low-pass filtered with group delay ``tau_s``, its noise
        std given by ``theta_std``; None: the filter takes none."""
        ...

    def update_position(
        self, shift_m: float, std_m: float, force: bool = False, correlation: float = 0.0
    ) -> Innovation:
        """A position fix: the true s is the estimate plus ``shift_m`` (std ``std_m``);
        ``correlation`` (0..1): how much of its error the fix shares with the previous one
        (their windows overlap)."""
        ...

    def anchor(self, s_m: float, var: float) -> None:
        """Position known from a fix (a global start's lock): s = s_m with variance var."""
        ...

    def anchor_scaled(self, s_m: float, eps: float, cov: Array) -> None:
        """Position and wheel-speed scale error known jointly (a growing window's fix from
        a known start, which uses all the data since then): s = s_m, eps, their 2x2
        covariance ``cov``; a filter without a scale state takes the position only."""
        ...

    def mode(self, wheels_stale: bool) -> EstimatorMode:
        """What the estimate is, once located."""
        ...

    def state_at(
        self, t: float, t_predicted: float | None, odometer: DeadReckoning, wheel_var: float
    ) -> FilterState | None:
        """The state extrapolated to time t (no change to the filter); ``t_predicted``: the
        time the filter was last propagated to, ``odometer``: the wheels' velocity
        integration, ``wheel_var``: the wheel speed's noise variance. None: no state yet."""
        ...
