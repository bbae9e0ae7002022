"""The ``outage`` family: GPS lost at a known position on a real road, a realistic car.

The paper's use case: the GNSS fix is lost (a tunnel, an urban canyon) at a known
position s0 and the car drives on for a few kilometres on wheel speeds, its accelerometer
and a grade map. Each seed draws

- the start s0 by the **start rule**: among the positions of the road's 5 m grid from
  which the car can run up ``RUN_UP_M`` before and drive ``OUTAGE_M`` plus
  ``TAIL_M`` after, those where the true road's grade changes by at least
  ``MIN_GRADE_CHANGE`` (2 %, max minus min of the grade) within the first
  ``RULE_WINDOW_M`` (500 m) after s0; s0 is drawn uniformly among them. Where the road is
  flat the grade carries no information: that case is the ``flat`` scenario, where the
  honest answer is velocity integration with a growing sigma.
- the car (``real_car``): a tire scale error of 0.5-1.5 % (sign random, the four wheels
  within 0.05 % of each other), the wheel speeds of a Hyundai (50 Hz, 0.03125 km/h) or
  a Toyota (80 Hz, 0.01 km/h), an accelerometer at 100 Hz with an offset of
  0.1-0.4 m/s^2 (sign random), vibration (white, 0.05-0.3 m/s^2) and a 0.01 m/s^2
  resolution.

The lengths 1, 2 and 3 km are read from the one 3 km drive: the estimators are causal,
so their error at 1 km of a 3 km drive is that of a 1 km drive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.sim.sensors import SensorModel

Array = npt.NDArray[np.float64]

OUTAGE_M = 3000.0  # the longest outage of the family (1 and 2 km are read from it)
OUTAGE_LENGTHS_M = (1000.0, 2000.0, 3000.0)
RUN_UP_M = 200.0  # driven before the GPS is lost: the car is moving at s0
TAIL_M = 200.0  # driven after the longest outage (to the stop at the destination)
RULE_WINDOW_M = 500.0
MIN_GRADE_CHANGE = 0.02
RULE_STEP_M = 5.0
KMH = 1.0 / 3.6


@dataclass(frozen=True)
class CarSpec:
    """A production car's wheel-speed signal: rate and resolution of its DBC."""

    name: str
    wheel_rate_hz: float
    wheel_quantum_mps: float


CARS = (
    CarSpec("hyundai", 50.0, 0.03125 * KMH),  # WHL_SPD_* 0.03125 km/h
    CarSpec("toyota", 80.0, 0.01 * KMH),  # WHEEL_SPEEDS 0.01 km/h
)


def informative_starts(
    road: GradeMap,
    run_up_m: float = RUN_UP_M,
    length_m: float = OUTAGE_M + TAIL_M,
    window_m: float = RULE_WINDOW_M,
    min_change: float = MIN_GRADE_CHANGE,
    step_m: float = RULE_STEP_M,
) -> Array:
    """The start positions the rule allows: on a ``step_m`` grid, run-up and length on the
    road, and max - min of the road's grade over [s0, s0 + window_m] >= min_change."""
    s = np.arange(road.s_min + run_up_m, road.s_max - length_m + 1e-9, step_m)
    n = round(window_m / step_m)
    grade = np.asarray(road.grade_at(np.arange(road.s_min, road.s_max + 1e-9, step_m)))
    first = round(run_up_m / step_m)
    change = np.array([np.ptp(grade[first + i : first + i + n + 1]) for i in range(s.size)])
    return s[change >= min_change]


def grade_change(road: GradeMap, s0: float, window_m: float = RULE_WINDOW_M) -> float:
    """max - min of the road's grade over [s0, s0 + window_m] (the start rule's measure)."""
    grade = road.grade_at(np.arange(s0, s0 + window_m + 1e-9, RULE_STEP_M))
    return float(np.ptp(grade))


def real_car(rng: np.random.Generator) -> SensorModel:
    """A production car's sensors (module docstring), drawn from ``rng``."""
    car = CARS[int(rng.integers(len(CARS)))]
    scale = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.015))
    radius = scale + rng.normal(0.0, 0.0005, size=4)
    return SensorModel(
        wheel_rate_hz=car.wheel_rate_hz,
        wheel_noise_std_mps=float(rng.uniform(0.01, 0.05)),
        tire_radius_error=(float(radius[0]), float(radius[1]), float(radius[2]), float(radius[3])),
        imu_rate_hz=100.0,
        accel_noise_std_mps2=float(rng.uniform(0.05, 0.3)),
        accel_offset_mps2=float(rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 0.4)),
        wheel_quantum_mps=car.wheel_quantum_mps,
        accel_quantum_mps2=0.01,
    )
