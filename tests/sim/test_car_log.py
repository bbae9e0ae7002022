"""A simulated drive in a production car's own DBC and its GNSS track (sim/car_log.py)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.messages import Acceleration, WheelSpeeds
from vehicle_stack.sim import outage
from vehicle_stack.sim.car_log import ALTITUDE_ERRORS, EPOCH_S, car_frames, gnss_track
from vehicle_stack.sim.run import drive
from vehicle_stack.sim.scenarios import build_scenario


@pytest.fixture(scope="module")
def outage_drive():  # type: ignore[no-untyped-def]
    sc = build_scenario("outage", 2)
    truth = drive(sc)
    assert sc.outage_start_m is not None
    t0 = float(np.interp(sc.outage_start_m, truth.s, truth.t))
    return sc, truth, t0, t0 + 20.0


@pytest.mark.parametrize("profile", ["toyota_rav4", "hyundai_kona"])
def test_the_frames_decode_through_the_profile_to_the_sensors_values(
    outage_drive, profile: str
) -> None:  # type: ignore[no-untyped-def]
    """Every frame passes the profile's own checks (the Kona's WHL_SPD11 counter and
    checksum), the measurements come at the profile's rates, and the decoded values are the
    truth's within the sensors' noise: the RAV4's negative KINEMATICS acceleration included."""
    sc, truth, t0, t1 = outage_drive
    codec = Codec(load_profile(profile))
    frames = car_frames(codec, sc.sensors, truth, t0, t1, np.random.default_rng(1))
    assert all(a.timestamp <= b.timestamp for a, b in itertools.pairwise(frames))
    assert frames[0].timestamp >= EPOCH_S + t0
    checks = RxChecks()
    accel, wheels = [], []
    for f in frames:
        rx, values = codec.receive(f, checks)
        for m in codec.measurements(rx, f.timestamp - EPOCH_S, values):
            if isinstance(m, Acceleration):
                accel.append((m.t, m.a_sensor))
            elif isinstance(m, WheelSpeeds):
                wheels.append((m.t, m.v_m))
    assert not checks.counter_gaps and not checks.lost_frames
    t_w, v = np.array(wheels).T
    assert len(wheels) == pytest.approx(20.0 * sc.sensors.wheel_rate_hz, abs=2)
    tire = 1.0 + float(np.mean(sc.sensors.tire_radius_error))
    assert np.abs(v - tire * np.interp(t_w, truth.t, truth.v)).max() < 0.2
    t_a, a = np.array(accel).T
    expected_rate = codec.rate_hz(codec.profile.acceleration.message, 100.0)
    assert len(accel) == pytest.approx(20.0 * expected_rate, abs=2)
    true_a = np.interp(t_a, truth.t, truth.a) + 9.81 * np.interp(t_a, truth.t, truth.grade)
    assert abs(float(np.mean(a - true_a)) - sc.sensors.accel_offset_mps2) < 0.1
    assert (a < 0).any() and (a > 0).any()


def test_the_gnss_track_is_the_road_plus_the_receivers_error(outage_drive) -> None:  # type: ignore[no-untyped-def]
    sc, truth, t0, t1 = outage_drive
    rng = np.random.default_rng(4)
    t, lat, lon, alt = gnss_track(sc.road, truth, t0, t1, ALTITUDE_ERRORS["exact"], rng)
    assert (
        t.size == pytest.approx(200, abs=1)
        and np.all(np.diff(t) > 0)
        and t[0] == pytest.approx(EPOCH_S + t0)
    )
    s = np.interp(t - EPOCH_S, truth.t, truth.s)
    assert np.allclose(alt, sc.road.altitude_at(s))
    assert np.all(np.diff(lat) >= 0) and np.ptp(lon) == 0.0
    assert (lat[-1] - lat[0]) * 111_132.0 == pytest.approx(s[-1] - s[0], abs=1e-5)
    _, _, _, noisy = gnss_track(sc.road, truth, t0, t1, ALTITUDE_ERRORS["gnss"], rng)
    assert 0.2 < float(np.std(noisy - alt)) < 5.0
    assert {c.name for c in outage.CARS} == {"hyundai", "toyota"}
