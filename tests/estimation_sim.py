"""A simulated drive and test maps for the estimation tests: pure numpy, seeded, no CAN."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.maps.builder import map_from_altitude
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import G

B0, B1 = 0.04, 3e-5  # m/s^2 and m/s^3: the accelerometer reads b(t) = B0 + B1 t too much


def rolling_map(length: float = 9000.0) -> GradeMap:
    s = np.arange(0.0, length + 1.0, 1.0)
    grade = 0.04 * np.sin(2 * np.pi * s / 500.0) + 0.015 * np.sin(2 * np.pi * s / 130.0 + 1.0)
    altitude = np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]))])
    return GradeMap(s, altitude, grade)


@dataclass
class Drive:
    """A simulated drive: IMU at 100 Hz, mean wheel speed at 50 Hz, reference at 10 Hz."""

    t: np.ndarray  # 100 Hz
    s: np.ndarray
    v: np.ndarray
    a_sensor: np.ndarray
    v_wheel: np.ndarray  # at t[::2]


def random_map(length: float, seed: int) -> GradeMap:
    """A road with no repeating pattern: smoothed random altitude (grade up to ~5 %)."""
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, length + 1.0, 1.0)
    z = gaussian_filter1d(rng.normal(size=s.size), 60.0)
    z *= 3.0 / z.std()
    return map_from_altitude(s, z, spacing_m=1.0, smoothing_m=0.0)


def simulate(
    gm: GradeMap,
    seed: int,
    duration: float = 700.0,
    bias: tuple[float, float] = (B0, B1),
    s0: float = 0.0,
) -> Drive:
    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(0.0, duration, dt)
    v = 11.0 + 3.0 * np.sin(2 * np.pi * t / 47.0) + 1.5 * np.sin(2 * np.pi * t / 13.0)
    a = np.gradient(v, dt)
    s = s0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    grade = np.asarray(gm.grade_at(s))
    a_sensor = a + G * grade + bias[0] + bias[1] * t + rng.normal(0.0, 0.05, t.size)
    v_wheel = v[::2] + rng.normal(0.0, 0.05, v[::2].size)
    return Drive(t, s, v, a_sensor, v_wheel)


def stream(d: Drive) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arrival order: each IMU sample, and after every second one the wheel speed."""
    events = []
    for k in range(d.t.size):
        events.append((d.t[k], True, d.a_sensor[k]))
        if k % 2 == 0:
            events.append((d.t[k], False, d.v_wheel[k // 2]))
    t, is_accel, value = zip(*events, strict=True)
    return np.array(t), np.array(is_accel), np.array(value)


def feed(est: Estimator, d: Drive, start: float = 0.0, stop: float = math.inf) -> None:
    """The drive's samples between two times into the estimator, in arrival order."""
    for k in np.flatnonzero((d.t >= start) & (d.t < stop)).tolist():
        est.on_accel(float(d.t[k]), float(d.a_sensor[k]))
        if k % 2 == 0:
            est.on_wheel_speed(float(d.t[k]), float(d.v_wheel[k // 2]))


def estimator(gm: GradeMap | None, **config: Any) -> Estimator:
    return Estimator(EstimatorConfig(**config), gm, 100.0, 50.0)


def hilly_map(length: float = 3000.0) -> GradeMap:
    s = np.arange(0.0, length + 1.0, 1.0)
    grade = 0.04 * np.sin(2 * np.pi * s / 300.0) + 0.02 * np.sin(2 * np.pi * s / 77.0 + 1.0)
    altitude = np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]))])
    return GradeMap(s, altitude, grade)
