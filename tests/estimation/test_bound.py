"""The PCRLB of position (estimation/bound.py): exact where the problem is linear-Gaussian,
reached by the model-consistent filter in Monte Carlo, and the route-level function."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from vehicle_stack.estimation.bound import (
    BoundModel,
    MapError,
    Priors,
    Sensors,
    grade_error_statistics,
    route_bound,
    trajectory_bound,
)
from vehicle_stack.experiments.bound import monte_carlo
from vehicle_stack.model.vehicle import G
from vehicle_stack.sim.scenarios import paper_sim_road


def test_linear_gaussian_bound_is_the_kalman_covariance() -> None:
    """Constant speed on a road of constant slope (grade linear in s), the scale error
    known: the model is linear-Gaussian, so the bound is the Kalman filter's covariance
    (filterpy's KalmanFilter on the model's F, Q, H, R written out here)."""
    dt, v, c, eps = 0.01, 12.0, 2e-3, 0.004
    n = 3000
    sensors = Sensors(accel_std_mps2=0.08, wheel_std_mps=0.05, wheel_rate_hz=50.0)
    priors = Priors(s_std_m=0.3, v_std_mps=0.5, bias_std_mps2=0.05, bias_rate_std_mps3=2e-5)
    map_error = MapError(grade_std=0.008, corr_m=100.0)
    model = BoundModel(sensors, priors, map_error)
    t = dt * np.arange(n)
    s = v * t
    wheel = np.arange(n) % 2 == 0
    sigma = trajectory_bound(t, s, np.full(n, v), np.full(n, c), eps, wheel, model)

    # x = [s, v, eps, b, r, d]
    h = 0.5 * dt * dt
    F = np.eye(6)
    F[0, 0] -= G * c * h
    F[0, 1] = dt
    F[1, 0] = -G * c * dt
    F[0, 3], F[1, 3] = -h, -dt
    F[3, 4] = dt
    phi = math.exp(-v * dt / map_error.corr_m)
    F[0, 5], F[1, 5], F[5, 5] = -G * h, -G * dt, phi
    Q = sensors.accel_var * np.outer([h, dt, 0, 0, 0, 0], [h, dt, 0, 0, 0, 0])
    Q[5, 5] = map_error.grade_std**2 * (1.0 - phi * phi)
    kf = KalmanFilter(dim_x=6, dim_z=1)
    kf.F, kf.Q = F, Q
    kf.H = np.array([[0.0, 1.0 + eps, v, 0.0, 0.0, 0.0]])
    kf.R = np.array([[sensors.wheel_var]])
    kf.P = np.diag([0.3**2, 0.5**2, 0.0, 0.05**2, 2e-5**2, 0.008**2])
    expected = np.empty(n)
    for k in range(n):
        if k > 0:
            kf.predict()
        if wheel[k]:
            kf.update(np.zeros((1, 1)))
        expected[k] = math.sqrt(kf.P[0, 0])
    np.testing.assert_allclose(sigma, expected, rtol=1e-9, atol=1e-12)


def test_model_consistent_filter_reaches_the_bound() -> None:
    """Monte Carlo: the stack's EKF with the bound's model on a 30 s paper-sim drive. 40
    seeds here (the experiment runs 200 over 60 s: docs/bound.md), so the tolerance is
    15 % rather than 10 %: a bound off by its Q, R, the plant's discretization or a prior
    moves the ratio by more than that."""
    mc = monte_carlo(seeds=40, duration_s=30.0)
    assert 0.85 <= mc["ratio"] <= 1.15, mc


def test_a_map_error_and_an_unknown_bias_only_raise_the_bound() -> None:
    road = paper_sim_road()
    n = 6000
    t = 0.01 * np.arange(n)
    s = 15.0 * t
    slope = np.asarray(road.dgrade_ds_at(s))
    v = np.full(n, 15.0)
    wheel = np.arange(n) % 2 == 0
    sensors = Sensors(0.05, 0.1)
    exact = trajectory_bound(t, s, v, slope, 0.0, wheel, BoundModel(sensors, Priors(eps_std=1e-3)))
    worse = trajectory_bound(
        t,
        s,
        v,
        slope,
        0.0,
        wheel,
        BoundModel(sensors, Priors(eps_std=1e-3, bias_std_mps2=0.05), MapError(0.008, 100.0)),
    )
    assert np.all(worse >= exact - 1e-12)
    assert worse[-1] > 1.5 * exact[-1]


def test_route_bound_on_a_flat_road_grows_as_velocity_integration() -> None:
    """No grade and the speed at s0 unknown: nothing tells the scale error, so sigma
    after L is eps_std L (plus the noise's part, small)."""
    s = np.arange(0.0, 6001.0, 5.0)
    model = BoundModel(Sensors(0.05, 0.05), Priors(v_std_mps=30.0, eps_std=0.005))
    sigma = route_bound(
        s, np.zeros_like(s), np.full(s.size, 14.0), model, 100.0, np.array([500.0, 2000.0, 9000.0])
    )
    np.testing.assert_allclose(sigma[:2], [2.5, 10.0], rtol=0.02)
    assert math.isnan(sigma[2])


def test_route_bound_hardly_depends_on_its_step() -> None:
    road = paper_sim_road()
    model = BoundModel(Sensors(0.05, 0.1), Priors(v_std_mps=30.0, eps_std=0.0005))
    v = np.full(road.s_m.size, 15.0)
    lengths = np.array([500.0, 1000.0, 2000.0])
    coarse = route_bound(road.s_m, road.grade, v, model, 200.0, lengths, step_s=0.1)
    fine = route_bound(road.s_m, road.grade, v, model, 200.0, lengths, step_s=0.01)
    np.testing.assert_allclose(coarse, fine, rtol=0.01)


def test_route_bound_needs_a_moving_car() -> None:
    s = np.arange(0.0, 1000.0, 5.0)
    model = BoundModel(Sensors(0.05, 0.05), Priors())
    with pytest.raises(ValueError, match="speed"):
        route_bound(s, np.zeros_like(s), np.zeros_like(s), model, 0.0, np.array([500.0]))


def test_grade_error_statistics_of_a_gauss_markov_process() -> None:
    rng = np.random.default_rng(3)
    spacing, length, std = 5.0, 100.0, 0.008
    phi = math.exp(-spacing / length)
    e = np.zeros((40, 4000))
    e[:, 0] = rng.normal(0.0, std, 40)
    for k in range(1, e.shape[1]):
        e[:, k] = phi * e[:, k - 1] + rng.normal(0.0, std * math.sqrt(1 - phi * phi), 40)
    stats = grade_error_statistics(spacing, e)
    assert stats.grade_std == pytest.approx(std, rel=0.05)
    assert stats.corr_m == pytest.approx(length, rel=0.15)
