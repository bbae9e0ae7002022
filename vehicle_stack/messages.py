"""Typed, timestamped messages passed between the stages of the stack.

Times ``t`` are seconds on the stack's clock: the frame's own timestamp relative to the
first frame of the run (kernel rx time live, log time in replay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class CommandMode(IntEnum):
    """MODE signal of the force command (dbc/vehicle_stack.dbc)."""

    OFF = 0
    TRACKING = 1
    SAFE_COAST = 2
    SAFE_BRAKE = 3
    FALLBACK = 4


class EstimatorMode(IntEnum):
    NONE = 0
    DEAD_RECKONING = 1
    EKF = 2
    EKF_PREDICT_ONLY = 3
    MAP_ODOMETRY = 4


class StackState(IntEnum):
    INIT = 0
    RUNNING = 1
    DEGRADED = 2
    FAULT = 3


@dataclass(frozen=True, slots=True)
class WheelSpeeds:
    """Four wheel speeds in m/s; v_m of the paper's measurement model (Eq. 6) is their mean."""

    t: float
    fl: float
    fr: float
    rl: float
    rr: float

    @property
    def v_m(self) -> float:
        return 0.25 * (self.fl + self.fr + self.rl + self.rr)


@dataclass(frozen=True, slots=True)
class Acceleration:
    """Longitudinal accelerometer reading a_sensor = a + g sin(theta) (paper Eq. 2), m/s^2."""

    t: float
    a_sensor: float


@dataclass(frozen=True, slots=True)
class ReferencePosition:
    """Reference unit (OxTS-like): distance along the road and speed. Evaluation only."""

    t: float
    s_m: float
    v_mps: float
    valid: bool = True


@dataclass(frozen=True, slots=True)
class GnssFix:
    """A GNSS position on the bus (a logger's receiver): WGS84 latitude and longitude,
    whether the receiver flags it valid, its horizontal accuracy in m (NaN: not given).
    Evaluation only, like ``ReferencePosition``: projected onto the map's s
    (``maps/projection.py``), never an input of the estimator."""

    t: float
    lat_deg: float
    lon_deg: float
    valid: bool = True
    accuracy_m: float = math.nan


@dataclass(frozen=True, slots=True)
class Estimate:
    """Estimated state [s, v] with its covariance (row-major 2x2)."""

    t: float
    s_m: float
    v_mps: float
    p_ss: float
    p_sv: float
    p_vv: float
    mode: EstimatorMode


@dataclass(frozen=True, slots=True)
class ForceCommand:
    """Force command u = F_traction - F_brake (paper Eq. 7) as sent on the bus."""

    t: float
    force_n: float
    mode: CommandMode
    v_mps: float  # estimated speed when the command was computed
    v_ref_mps: float
    requested_n: float
    solve_us: float
    solver_status: str


Measurement = WheelSpeeds | Acceleration | ReferencePosition | GnssFix
