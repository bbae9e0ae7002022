"""The grade-map EKF: covariance symmetric positive definite, an outlier gated and counted,
the online bias state recovering a linear drift (against filterpy on a whole drive:
test_ekf_vs_filterpy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.estimation_sim import B0, B1, hilly_map, rolling_map, simulate
from vehicle_stack.estimation.ekf import EkfNoise, GradeMapEKF


def test_ekf_covariance_stays_symmetric_positive_definite() -> None:
    gm = hilly_map()
    ekf = GradeMapEKF(gm, EkfNoise(), 100.0, 10.0, True, True, True)
    rng = np.random.default_rng(5)
    for k in range(3000):
        ekf.predict(0.01, 9.81 * float(gm.grade_at(ekf.x[0])) + rng.normal(0, 0.05), 0.05)
        if k % 2 == 0:
            ekf.update_speed(10.0 + rng.normal(0, 0.05), 0.05)
        if k % 10 == 0:
            ekf.update_theta(math.asin(gm.grade_at(100 + 0.1 * k)), 0.45, lambda y, var: 0.005)
    assert np.allclose(ekf.P, ekf.P.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(ekf.P) > 0)


def test_ekf_gates_an_outlier_and_counts_it() -> None:
    ekf = GradeMapEKF(hilly_map(), EkfNoise(), 0.0, 10.0, False, False, False)
    for _ in range(50):
        ekf.predict(0.02, 9.81 * float(ekf.map.grade_at(ekf.x[0])), 0.05)
        assert ekf.update_speed(10.0, 0.05).accepted
    x_before = ekf.x.copy()
    inn = ekf.update_speed(60.0, 0.05)  # a 50 m/s spike
    assert not inn.accepted and inn.nis > ekf.gate
    assert np.array_equal(ekf.x, x_before)
    assert ekf.update_speed(60.0, 0.05, force=True).accepted  # gate recovery overrides


def test_online_bias_state_recovers_a_linear_drift() -> None:
    gm = rolling_map()
    d = simulate(gm, 3)
    exact = EkfNoise(grade_std=0.001)  # the map is the road here
    ekf = GradeMapEKF(gm, exact, 0.0, float(d.v_wheel[0]), True, False, False)
    for k in range(1, d.t.size):
        ekf.predict(0.01, float(d.a_sensor[k]), 0.05)
        if k % 2 == 0:
            ekf.update_speed(float(d.v_wheel[k // 2]), 0.05)
    assert ekf.bias == pytest.approx(B0 + B1 * d.t[-1], rel=0.1)
    assert ekf.bias_rate == pytest.approx(B1, rel=0.1)  # the drift itself, as a state
    assert abs(ekf.x[0] - d.s[-1]) < 5.0
