"""What a route's grade map is worth for localization, before anyone drives it
(``vehicle-stack map assess``).

For each stretch of the route (every ``STRETCH_M``), the GPS is lost at its start, the
position known there; the PCRLB of position (``bound.route_bound``) after each outage
length, driving through at a nominal speed, three ways:

- ``sigma_m``: with the map's stated grade error (the config's, ``model_from_config``);
- ``sigma_exact_map_m``: the same with the map exact: against ``sigma_m`` it says what
  the map's accuracy costs, i.e. what accuracy the route needs;
- velocity integration's: the same model on a flat road. Without grade nothing locates
  the car along the road; what is left is the odometer with its scale prior (the
  accelerometer, its bias unknown and the speed constant, adds nothing on the scale:
  the result equals sqrt(s_std^2 + (eps_std d)^2) to well under a percent, the test).
  With a constant nominal speed it is the same from every start: computed once.

The rule (``avoid``): an outage of the chosen length from a stretch is one the map does
not help with when its bound at the end is at least ``NO_HELP_RATIO`` (0.8) of velocity
integration's, i.e. the map removes less than a fifth of the odometer's sigma. Flat or
featureless roads (and roads whose features the map's error hides) are flagged by this,
from the sigma itself rather than a grade threshold: what counts is whether the grade's
changes carry position information against the sensors' noise and the map's error.

Pure numpy; the map, the sensors and the config are read by ``commands/map.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.bound import BoundModel, MapError, Priors, Sensors, route_bound
from vehicle_stack.estimation.estimator_config import EstimatorConfig

Array = npt.NDArray[np.float64]

STRETCH_M = 100.0
OUTAGE_LENGTHS_M = (500.0, 1000.0, 2000.0, 5000.0)
NO_HELP_RATIO = 0.8
# The bound's time step: the 0.1 s route_bound defaults to costs about 0.25 s a start over
# 5 km; 0.5 s moves the bound by at most about 1 % on the Omaha road (0.1 s against 0.5 s,
# with the 0.8 % / 100 m map error; 1 s is up to 40 % off, its 14 m steps too coarse for
# the 100 m correlation of the map's error). So a step is at most STEP_M of road, and at
# most MAX_STEP_S.
STEP_M = 7.0
MAX_STEP_S = 0.5
# the speed at the start is not known: the stack takes no GPS speed, the wheels give
# (1 + eps) v only (a speed known at the start would let the accelerometer tell eps)
START_SPEED_STD_MPS = 30.0


@dataclass(frozen=True)
class SensorSpec:
    """A car's inputs as its bus gives them (``can/sensor_spec.py`` reads a profile)."""

    profile: str
    wheel_rate_hz: float
    imu_rate_hz: float
    wheel_step_mps: float  # one raw count of a wheel speed
    accel_step_mps2: float  # one raw count of the acceleration
    wheel_signals: int  # distinct wheel-speed signals (OBD-II: one speed for all four)
    degraded: tuple[str, ...]  # Codec.input_limits' shortfalls


@dataclass(frozen=True)
class Stretch:
    """One stretch: where it starts, its grade, the bounds after each outage length from
    its start (NaN past the route's end) and whether the map helps there."""

    s_m: float
    grade_mean: float
    grade_range: float  # max - min of the grade over the stretch
    sigma_m: Array  # with the map's stated error, per outage length
    sigma_exact_map_m: Array  # with the map exact
    ratio_to_vi: float  # sigma_m / velocity integration's, at the chosen outage length
    avoid: bool  # ratio_to_vi >= NO_HELP_RATIO (False where the outage runs off the route)


@dataclass(frozen=True)
class Assessment:
    lengths_m: Array  # the outage lengths of every sigma array
    outage_m: float  # the chosen outage (one of lengths_m): the rule's and the plot's
    speed_mps: float
    step_s: float
    sigma_vi_m: Array  # velocity integration's sigma per outage length (every start)
    stretches: list[Stretch]


def model_from_config(est: EstimatorConfig, spec: SensorSpec) -> BoundModel:
    """The bound's model from the stack's config and the car's bus.

    - noise: ``[estimator] initial_accel_std_mps2`` and ``initial_wheel_std_mps`` (the
      white noise the estimator starts from; the wheel figure is that of the mean wheel
      speed v_m it learns, so each of the n separately quantized wheel signals gets it
      times sqrt(n)); rates and resolutions from the profile's DBC (``spec``);
    - priors and the map error: ``[estimator.noise]``, the one section that states a
      prior for every state of the bound (``initial_s_std_m``, ``initial_eps_std``,
      ``initial_bias_std_mps2``, ``initial_bias_rate_std_mps3``) and the map's error as
      the process the bound models (``grade_std``, ``grade_corr_m``: the EKF's
      first-order Gauss-Markov state along s, the same transition). The matcher's
      ``map_grade_std`` / ``map_error_corr_m`` is a floor in a least-squares variance,
      not a process; its 150 m is also further from the elevation-source maps' own
      (about 0.86 % over 92 m, experiments/bound.py ``survey_map_error``) than 100 m.
    - the start speed: unknown (``START_SPEED_STD_MPS``), not the EKF's
      ``initial_v_std_mps``, which is its spread about the first wheel reading.
    """
    nz = est.noise
    sensors = Sensors(
        accel_std_mps2=est.initial_accel_std_mps2,
        wheel_std_mps=est.initial_wheel_std_mps * math.sqrt(spec.wheel_signals),
        imu_rate_hz=spec.imu_rate_hz,
        wheel_rate_hz=spec.wheel_rate_hz,
        accel_quantum_mps2=spec.accel_step_mps2,
        wheel_quantum_mps=spec.wheel_step_mps,
        n_wheels=spec.wheel_signals,
    )
    priors = Priors(
        s_std_m=nz.initial_s_std_m,
        v_std_mps=START_SPEED_STD_MPS,
        eps_std=nz.initial_eps_std,
        bias_std_mps2=nz.initial_bias_std_mps2,
        bias_rate_std_mps3=nz.initial_bias_rate_std_mps3,
    )
    return BoundModel(sensors, priors, MapError(nz.grade_std, nz.grade_corr_m))


def step_for(speed_mps: float) -> float:
    """route_bound's time step at a speed: ``STEP_M`` of road, at most ``MAX_STEP_S``."""
    return min(MAX_STEP_S, STEP_M / speed_mps)


def assess_route(
    s_m: Array,
    grade: Array,
    model: BoundModel,
    speed_mps: float,
    outage_m: float,
    lengths_m: Sequence[float] = OUTAGE_LENGTHS_M,
    stretch_m: float = STRETCH_M,
) -> Assessment:
    """The route's assessment (module docstring): ``s_m``, ``grade`` its grade profile,
    ``model`` the sensors, priors and the map's stated error, ``speed_mps`` the nominal
    speed (> 0), ``outage_m`` the outage the rule is judged at (added to ``lengths_m``
    if not among them). Stretches start every ``stretch_m`` from the route's start."""
    if not speed_mps > 0.0:
        raise ValueError("the nominal speed must be > 0")
    s_m = np.asarray(s_m, dtype=float)
    grade = np.asarray(grade, dtype=float)
    lengths = np.unique(np.append(np.asarray(lengths_m, dtype=float), outage_m))
    k_out = int(np.searchsorted(lengths, outage_m))
    step = step_for(speed_mps)
    v = np.full(s_m.size, speed_mps)
    exact = BoundModel(model.sensors, model.priors, MapError())
    s_first, s_last = float(s_m[0]), float(s_m[-1])
    s_flat = np.array([0.0, float(lengths[-1])])  # a flat road as long as the longest outage
    sigma_vi = route_bound(s_flat, np.zeros(2), np.full(2, speed_mps), exact, 0.0, lengths, step)
    stretches = []
    nan = np.full(lengths.size, math.nan)
    for s0 in np.arange(s_first, s_last, stretch_m):
        g = np.interp(np.linspace(s0, min(s0 + stretch_m, s_last), 21), s_m, grade)
        if s0 + lengths[0] > s_last:  # no outage length fits: nothing to bound
            sig = sig_exact = nan
        else:
            sig_exact = route_bound(s_m, grade, v, exact, float(s0), lengths, step)
            sig = (
                sig_exact
                if model.map_error.grade_std == 0.0
                else route_bound(s_m, grade, v, model, float(s0), lengths, step)
            )
        ratio = float(sig[k_out] / sigma_vi[k_out])
        stretches.append(
            Stretch(
                float(s0),
                float(np.mean(g)),
                float(np.ptp(g)),
                sig,
                sig_exact,
                ratio,
                bool(ratio >= NO_HELP_RATIO),  # NaN compares False: not judged
            )
        )
    return Assessment(lengths, float(lengths[k_out]), speed_mps, step, sigma_vi, stretches)
