"""Sensor models: wheel speeds, longitudinal accelerometer, reference position unit.

All noise comes from the generator passed in (seeded by the scenario). Quantization is
the DBC's, applied when the readings are encoded into frames; a car whose own sensors are
coarser than the bundled DBC (``wheel_quantum_mps``, ``accel_quantum_mps2``: the
``outage`` family's real cars) is quantized here first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.model.vehicle import G

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SensorModel:
    wheel_rate_hz: float = 50.0
    wheel_noise_std_mps: float = 0.05  # per wheel, white
    tire_radius_error: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # FL FR RL RR
    imu_rate_hz: float = 100.0
    accel_noise_std_mps2: float = 0.05  # white, at the IMU rate
    accel_offset_mps2: float = 0.0  # constant offset (mounting, calibration)
    accel_bias_rate_mps2_per_s: float = 0.0  # bias drifting linearly in time (paper Eq. 8)
    ref_rate_hz: float = 10.0
    timestamp_jitter_s: float = 0.0002  # std of the frame timestamp jitter
    wheel_quantum_mps: float = 0.0  # the car's own wheel-speed resolution (0: the DBC's)
    accel_quantum_mps2: float = 0.0  # the car's own accelerometer resolution (0: the DBC's)


def quantize(x: Array, quantum: float) -> Array:
    """x rounded to whole multiples of quantum (0: unchanged)."""
    return x if quantum <= 0.0 else np.round(x / quantum) * quantum


def wheel_speeds(model: SensorModel, v_true: Array, rng: np.random.Generator) -> Array:
    """(n, 4) wheel speeds: v (1 + radius error) + noise, never negative, 0 at standstill."""
    scale = 1.0 + np.asarray(model.tire_radius_error, dtype=float)
    w = v_true[:, None] * scale[None, :]
    w = w + rng.normal(0.0, model.wheel_noise_std_mps, size=w.shape)
    w = np.maximum(w, 0.0)
    w[v_true <= 0.0] = 0.0
    return quantize(w, model.wheel_quantum_mps)


def accel_bias(model: SensorModel, t_rel: Array) -> Array:
    """Accelerometer bias b(t) = offset + rate * t, m/s^2."""
    return model.accel_offset_mps2 + model.accel_bias_rate_mps2_per_s * t_rel


def accelerometer(
    model: SensorModel, t_rel: Array, a_true: Array, grade: Array, rng: np.random.Generator
) -> Array:
    """a_sensor = a + g sin(theta) + b(t) + noise (paper Eq. 2 with bias)."""
    noise = rng.normal(0.0, model.accel_noise_std_mps2, size=a_true.shape)
    a = a_true + G * grade + accel_bias(model, t_rel) + noise
    return quantize(a, model.accel_quantum_mps2)
