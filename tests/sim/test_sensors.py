"""Sensor models (sim/sensors.py): noise, tire-radius error, accelerometer bias, and the
sensors as they reach the bus in a simulated log."""

from __future__ import annotations

import can
import numpy as np
import pytest

from tests.conftest import PaperTruth, SimulatedLog
from vehicle_stack.can.codec import Codec
from vehicle_stack.model.vehicle import G
from vehicle_stack.sim.run import PLANT_DT
from vehicle_stack.sim.sensors import SensorModel, accel_bias, accelerometer, wheel_speeds


# ------------------------------------------------------------------------------ wheels
def test_wheel_speed_noise_std_and_tire_radius_scale() -> None:
    radius = (0.005, -0.01, 0.02, 0.0)
    model = SensorModel(wheel_noise_std_mps=0.3, tire_radius_error=radius)
    rng = np.random.default_rng(42)
    v = np.full(200_000, 12.0)
    w = wheel_speeds(model, v, rng)
    assert w.shape == (v.size, 4)
    scale = w.mean(axis=0) / 12.0
    np.testing.assert_allclose(scale - 1.0, radius, atol=2e-4)
    resid = w - 12.0 * (1.0 + np.asarray(radius))
    np.testing.assert_allclose(resid.std(axis=0), 0.3, rtol=0.1)
    # independent wheels: the mean of the four has half the noise
    assert resid.mean(axis=1).std() == pytest.approx(0.15, rel=0.1)


def test_wheel_speeds_never_negative_and_zero_at_standstill() -> None:
    model = SensorModel(wheel_noise_std_mps=1.0)
    rng = np.random.default_rng(5)
    v = np.concatenate([np.zeros(1000), np.full(1000, 0.2), np.full(1000, 20.0)])
    w = wheel_speeds(model, v, rng)
    assert np.all(w >= 0.0)
    assert np.all(w[:1000] == 0.0)
    assert np.any(w[1000:2000] > 0.0)


def test_wheel_speed_noise_is_seeded() -> None:
    model = SensorModel(wheel_noise_std_mps=0.5)
    v = np.linspace(0.0, 30.0, 500)
    a = wheel_speeds(model, v, np.random.default_rng(9))
    b = wheel_speeds(model, v, np.random.default_rng(9))
    c = wheel_speeds(model, v, np.random.default_rng(10))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


# ------------------------------------------------------------------------------ accelerometer
def test_accelerometer_bias_slope_offset_and_noise_recovered() -> None:
    model = SensorModel(
        accel_noise_std_mps2=0.08, accel_offset_mps2=0.03, accel_bias_rate_mps2_per_s=2e-5
    )
    t = np.arange(0.0, 3600.0, 0.01)
    zero = np.zeros_like(t)
    a = accelerometer(model, t, zero, zero, np.random.default_rng(2024))
    slope, offset = np.polyfit(t, a, 1)
    assert slope == pytest.approx(2e-5, rel=0.1)
    assert offset == pytest.approx(0.03, rel=0.1)
    resid = a - (offset + slope * t)
    assert resid.std() == pytest.approx(0.08, rel=0.1)
    np.testing.assert_allclose(accel_bias(model, np.array([0.0, 3600.0])), [0.03, 0.03 + 0.072])


def test_accelerometer_includes_gravity_along_the_grade() -> None:
    model = SensorModel(accel_noise_std_mps2=0.05)
    rng = np.random.default_rng(8)
    n = 50_000
    t = np.arange(n) * 0.01
    a_true = np.full(n, 0.4)
    grade = np.full(n, -0.03)
    a = accelerometer(model, t, a_true, grade, rng)
    assert a.mean() == pytest.approx(0.4 + G * -0.03, abs=0.002)
    assert a.std() == pytest.approx(0.05, rel=0.1)


# ------------------------------------------------------------------------------ on the bus
@pytest.fixture(scope="module")
def bus(paper_log: SimulatedLog, codec: Codec) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Decoded sensor frames of the simulated paper-sim log: name -> (timestamps, values)."""
    wheel, imu = [], []
    names = ("WHEEL_SPEED_FL", "WHEEL_SPEED_FR", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR")
    for frame in can.LogReader(str(paper_log.log)):
        rx = codec.lookup(frame)
        values = codec.decode(rx, frame.data)
        if rx.name == "VS_WHEEL_SPEEDS":
            wheel.append((frame.timestamp, *(values[n] for n in names)))
        elif rx.name == "VS_IMU":
            imu.append((frame.timestamp, values["ACCEL_LONG"]))
    w, i = np.asarray(wheel), np.asarray(imu)
    return {"wheel": (w[:, 0], w[:, 1:]), "imu": (i[:, 0], i[:, 1])}


def _truth_index(stamps: np.ndarray, truth: PaperTruth) -> np.ndarray:
    """The nearest plant sample of each frame."""
    t = truth.truth.t
    rel = stamps - truth.scenario.start_time
    idx = np.clip(np.searchsorted(t, rel), 1, t.size - 1)
    idx -= (rel - t[idx - 1]) < (t[idx] - rel)
    assert np.all(np.abs(t[idx] - rel) <= 0.5 * PLANT_DT)
    return idx


def test_logged_wheel_speeds_against_truth(bus: dict, paper_truth: PaperTruth) -> None:
    """The wheel speeds in the log are the truth through the scenario's sensor model (for
    paper-sim as documented: 1.0 m/s white noise per wheel, 0.5 m/s on their mean)."""
    sensors = paper_truth.scenario.sensors
    sigma = sensors.wheel_noise_std_mps
    scale = 1.0 + np.asarray(sensors.tire_radius_error)
    stamps, w = bus["wheel"]
    assert stamps.size == pytest.approx(paper_truth.truth.t.size / 2, abs=1)  # 50 Hz
    v_true = paper_truth.truth.v[_truth_index(stamps, paper_truth)]
    moving = v_true > 5.0 * sigma + 1.0  # far from the clipping at zero
    assert moving.sum() > 5000
    expected = v_true[moving, None] * scale[None, :]
    resid = w.mean(axis=1)[moving] - expected.mean(axis=1)
    assert resid.std() == pytest.approx(sigma / 2.0, rel=0.1)
    assert abs(resid.mean()) < 0.05 * sigma
    per_wheel = w[moving] - expected
    np.testing.assert_allclose(per_wheel.std(axis=0), sigma, rtol=0.1)
    assert np.all(w[v_true <= 0.0] == 0.0)


def test_logged_wheel_speeds_are_quantized_to_0_01(bus: dict) -> None:
    _, w = bus["wheel"]
    raw = w * 100.0
    np.testing.assert_allclose(raw, np.round(raw), atol=1e-6)
    # the resolution is 0.01, not coarser: about half the non-zero raw values are odd
    nonzero = np.round(raw[raw > 0]).astype(int)
    assert np.mean(nonzero % 2) == pytest.approx(0.5, abs=0.05)


def test_logged_accelerometer_against_truth(bus: dict, paper_truth: PaperTruth) -> None:
    stamps, a = bus["imu"]
    tr = paper_truth.truth
    assert stamps.size == tr.t.size  # 100 Hz: one frame per plant sample
    idx = _truth_index(stamps, paper_truth)
    expected = tr.a[idx] + G * tr.grade[idx]
    sensors = paper_truth.scenario.sensors
    expected += accel_bias(sensors, tr.t[idx])  # as sim.run.sensor_frames
    resid = a - expected
    assert resid.std() == pytest.approx(sensors.accel_noise_std_mps2, rel=0.1)
    assert abs(resid.mean()) < 0.1 * sensors.accel_noise_std_mps2
    raw = a * 1000.0
    np.testing.assert_allclose(raw, np.round(raw), atol=1e-6)  # 0.001 m/s^2 resolution
