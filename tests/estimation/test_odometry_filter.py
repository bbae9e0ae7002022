"""The odometry filter: the scale learnt from fixes, honest about correlated fixes."""

from __future__ import annotations

import math

import numpy as np
import pytest


def test_odometry_filter_learns_the_scale_from_fixes() -> None:
    from vehicle_stack.estimation.odometry_filter import OdometryFilter, OdometryNoise

    rng = np.random.default_rng(6)
    f = OdometryFilter(OdometryNoise(), 0.0)
    eps_true, s_true = 0.005, 0.0
    for k in range(1, 50001):  # 50 Hz, 10 m/s, 1000 s
        s_true += 0.2
        f.drive(0.2 * (1.0 + eps_true), 0.03, 0.02)
        if k % 250 == 0:  # a fix every 50 m, 2 m std
            f.update_position(s_true + rng.normal(0.0, 2.0) - f.x[0], 2.0)
    assert f.eps == pytest.approx(eps_true, rel=0.1)
    assert abs(f.x[0] - s_true) < 3.0 * math.sqrt(f.P[0, 0]) + 0.5
    # and where nothing corrects it, the covariance grows honestly with distance
    g = OdometryFilter(OdometryNoise(initial_eps_std=0.01), 0.0)
    for _ in range(5000):
        g.drive(1.0, 0.03, 0.1)
    assert math.sqrt(g.P[0, 0]) == pytest.approx(0.01 * 5000.0, rel=0.05)


def test_odometry_filter_is_honest_about_correlated_fixes() -> None:
    """Fixes 200 m apart from 800 m windows share three quarters of their error. Taken as
    independent, the filter's 2-sigma band soon stops covering the error; with the
    windows' overlap as the correlation of the fix-error state it does."""
    from vehicle_stack.estimation.odometry_filter import OdometryFilter, OdometryNoise

    rho, std, n_fix = 0.75, 5.0, 400
    coverage = {}
    for correlation in (0.0, rho):
        rng = np.random.default_rng(7)
        f = OdometryFilter(OdometryNoise(initial_eps_std=0.001), 0.0)
        err, s_true, inside = 0.0, 0.0, []
        for k in range(n_fix):
            err = rho * err + rng.normal(0.0, std * math.sqrt(1.0 - rho**2)) if k else 0.0
            for _ in range(20):  # 200 m at 10 m/s, 10 Hz
                s_true += 1.0
                f.drive(1.0, 0.02, 0.1)
            f.update_position(s_true + err - f.x[0], std, force=True, correlation=correlation)
            inside.append(abs(f.x[0] - s_true) <= 2.0 * math.sqrt(f.P[0, 0]))
        coverage[correlation] = float(np.mean(inside[50:]))
    assert coverage[rho] >= 0.9
    assert coverage[0.0] < 0.8


def test_drive_is_f_p_ft_plus_q() -> None:
    """drive() writes the process out in floats: each step is the numpy F P F^T + Q from
    the same state to rounding (numpy's products round differently, by an ulp)."""
    from vehicle_stack.estimation.odometry_filter import OdometryFilter, OdometryNoise

    rng = np.random.default_rng(3)
    noise = OdometryNoise()
    f = OdometryFilter(noise, 0.0)
    for k in range(2000):
        x, P = f.x.copy(), f.P.copy()
        ds, std, dt = float(rng.uniform(0.0, 0.5)), 0.03, 0.02
        F = np.eye(3)
        F[0, 1] = -ds / (1.0 + x[1]) ** 2
        x[0] += ds / (1.0 + x[1])
        P = F @ P @ F.T + np.diag([(std * dt) ** 2, noise.eps_rw_per_sqrt_m**2 * ds, 0.0])
        f.drive(ds, std, dt)
        assert np.array_equal(f.x, x)
        np.testing.assert_allclose(f.P, P, rtol=1e-12, atol=1e-18)
        if k % 100 == 99:  # a fix couples f, the third state, to s
            f.update_position(float(rng.normal(0.0, 1.0)), 2.0, force=True, correlation=0.75)
