"""Unit tests of the estimator's parts: noise monitor, low-pass, profile matching, EKF."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from vehicle_stack.estimation.ekf import EkfNoise, GradeMapEKF
from vehicle_stack.estimation.map_matching import GradeProfileMatcher, MatchConfig
from vehicle_stack.estimation.noise import WhiteNoiseMonitor
from vehicle_stack.estimation.preprocessing import InclinationMeter, StreamingLowPass
from vehicle_stack.maps.grade_map import GradeMap


def hilly_map(length: float = 3000.0) -> GradeMap:
    s = np.arange(0.0, length + 1.0, 1.0)
    grade = 0.04 * np.sin(2 * np.pi * s / 300.0) + 0.02 * np.sin(2 * np.pi * s / 77.0 + 1.0)
    altitude = np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]))])
    return GradeMap(s, altitude, grade)


@pytest.mark.parametrize("std", [0.01, 0.05, 0.3])
def test_white_noise_monitor_recovers_the_noise_of_a_smooth_signal(std: float) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(20000) * 0.02
    x = 10.0 + 3.0 * np.sin(0.2 * t) + rng.normal(0.0, std, t.size)
    mon = WhiteNoiseMonitor(initial_std=1.0, floor_std=1e-4)
    for v in x:
        mon.add(float(v))
    assert mon.std == pytest.approx(std, rel=0.1)


def test_white_noise_monitor_floor_and_break() -> None:
    mon = WhiteNoiseMonitor(initial_std=0.1, floor_std=0.02)
    for v in np.full(500, 3.0):
        mon.add(float(v))
    assert mon.std == 0.02  # a constant signal has no noise: the floor holds
    mon.break_sequence()
    mon.add(100.0)  # a jump across a break is not a second difference
    assert mon.std == 0.02


def test_streaming_low_pass_matches_scipy_and_its_group_delay() -> None:
    f = StreamingLowPass(0.5, 50.0)
    x = np.random.default_rng(2).normal(size=2000)
    ours = np.array([f(float(v)) for v in x])
    zi = signal.sosfilt_zi(f._sos) * x[0]
    ref, _ = signal.sosfilt(f._sos, x, zi=zi)
    assert np.max(np.abs(ours - ref)) < 1e-12
    # a slow ramp comes out delayed by the group delay
    g = StreamingLowPass(0.5, 50.0)
    ramp = np.arange(5000) * 0.02
    out = np.array([g(float(v)) for v in ramp])
    assert ramp[-1] - out[-1] == pytest.approx(g.group_delay_s, rel=0.01)


def test_inclination_meter_measures_a_constant_slope() -> None:
    meter = InclinationMeter(0.5, 100.0, 50.0)
    grade, accel = 0.05, 0.3  # accelerating uphill
    for k in range(3000):
        t = k * 0.01
        meter.accel(accel + 9.81 * grade)
        if k % 2 == 0:
            meter.speed(t, 2.0 + accel * t)
    assert meter.theta == pytest.approx(math.asin(grade), abs=1e-4)


def test_profile_matcher_finds_a_known_shift() -> None:
    gm = hilly_map()
    rng = np.random.default_rng(3)
    matcher = GradeProfileMatcher(gm, MatchConfig(window_m=400.0, every_m=50.0))
    true_offset = 7.3  # the estimate is 7.3 m behind the truth
    fixes = []
    for s_true in np.arange(500.0, 1500.0, 0.5):
        theta = math.asin(gm.grade_at(s_true)) + 0.003 + rng.normal(0.0, 0.002)  # + a bias
        matcher.add(s_true, theta)
        if matcher.due():
            fix = matcher.match(s_true, s_true - true_offset)
            if fix is not None:
                fixes.append(fix)
    assert len(fixes) >= 5
    for fix in fixes:
        assert fix.shift_m == pytest.approx(true_offset, abs=max(3 * fix.std_m, 0.5))


def test_profile_matcher_removes_a_tilt_of_the_map_error() -> None:
    """An elevation-data map's error is smooth: over one window mostly an offset and a
    tilt of the grade. The default (detrend) ignores the tilt; mean removal alone is
    pulled off by it, and an exact map keeps its tilt when detrend is off."""
    s = np.arange(0.0, 3001.0, 1.0)
    grade = 0.04 * np.sin(2 * np.pi * s / 700.0)  # long hills: a window sees part of one
    truth = GradeMap(s, np.cumsum(grade), grade)
    tilted = GradeMap(s, truth.altitude_m, grade + 4e-6 * (s - 1000.0))  # +-0.4 % error
    shifts: dict[bool, list[float]] = {True: [], False: []}
    for detrend in shifts:
        config = MatchConfig(window_m=400.0, every_m=50.0, detrend=detrend)
        matcher = GradeProfileMatcher(tilted, config)
        for s_true in np.arange(500.0, 1500.0, 0.5):
            matcher.add(s_true, math.asin(truth.grade_at(s_true)))
            if matcher.due():
                fix = matcher.match(s_true, s_true)  # the estimate is right
                if fix is not None:
                    shifts[detrend].append(fix.shift_m)
    assert len(shifts[True]) >= 3 and len(shifts[False]) >= 3
    assert np.max(np.abs(shifts[True])) < 0.3
    assert np.max(np.abs(shifts[False])) > 1.0


@pytest.mark.parametrize("detrend", [False, True])
@pytest.mark.parametrize("wavelength", [600.0, 1300.0])
def test_profile_matcher_reports_an_honest_fix_std(detrend: bool, wavelength: float) -> None:
    """Monte Carlo on an exact map with white inclination noise: the spread of the fixes
    is the std the matcher reports (with the trend removed too: the information is that
    of the map's centred slope, not of the detrended profile's slope)."""
    s = np.arange(0.0, 4001.0, 1.0)
    grade = 0.04 * np.sin(2 * np.pi * s / wavelength)
    gm = GradeMap(s, np.cumsum(grade), grade)
    rng = np.random.default_rng(3)
    shifts, stds = [], []
    for _ in range(150):
        config = MatchConfig(map_grade_std=0.0, detrend=detrend, search_m=60.0)
        matcher = GradeProfileMatcher(gm, config)
        for x in np.arange(1290.0, 2100.01, 2.0):
            matcher.add(x, math.asin(gm.grade_at(x)) + rng.normal(0.0, 0.01))
        fix = matcher.match(2100.0, 2100.0)
        assert fix is not None
        shifts.append(fix.shift_m)
        stds.append(fix.std_m)
    ratio = np.std(shifts) / math.sqrt(np.mean(np.square(stds)))
    assert 0.75 < ratio < 1.3


def test_profile_matcher_gives_no_fix_on_a_flat_road() -> None:
    s = np.arange(0.0, 2001.0, 5.0)
    flat = GradeMap(s, np.zeros_like(s), np.zeros_like(s))
    matcher = GradeProfileMatcher(flat)
    rng = np.random.default_rng(4)
    for x in np.arange(0.0, 1500.0, 1.0):
        matcher.add(x, rng.normal(0.0, 0.002))
        if matcher.due():
            assert matcher.match(x, x) is None
    assert matcher.rejected["featureless"] > 0


def test_ekf_covariance_stays_symmetric_positive_definite() -> None:
    gm = hilly_map()
    ekf = GradeMapEKF(gm, EkfNoise(), 100.0, 10.0, True, True, True)
    rng = np.random.default_rng(5)
    for k in range(3000):
        ekf.predict(0.01, 9.81 * float(gm.grade_at(ekf.x[0])) + rng.normal(0, 0.05), 0.05)
        if k % 2 == 0:
            ekf.update_speed(10.0 + rng.normal(0, 0.05), 0.05)
        if k % 10 == 0:
            ekf.update_theta(math.asin(gm.grade_at(100 + 0.1 * k)), 0.45, 0.005)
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


def test_profile_matcher_accounts_for_the_odometer_scale() -> None:
    gm = hilly_map()
    eps = 0.01  # the odometer reads 1 % long
    fixes: dict[float, list[float]] = {0.0: [], eps: []}
    for assumed in fixes:
        matcher = GradeProfileMatcher(gm, MatchConfig(window_m=400.0, every_m=50.0))
        for s_true in np.arange(500.0, 1400.0, 0.5):
            s_odo = 100.0 + (1.0 + eps) * s_true
            matcher.add(s_odo, math.asin(gm.grade_at(s_true)))
            if matcher.due():
                fix = matcher.match(s_odo, s_true, eps=assumed)  # the estimate is right
                if fix is not None:
                    fixes[assumed].append(fix.shift_m)
    assert np.max(np.abs(fixes[eps])) < 0.3
    # ignoring the scale, the fix is off by about eps * window / 2 = 2 m
    assert np.mean(fixes[0.0]) > 1.0


def test_odometry_filter_learns_the_scale_from_fixes() -> None:
    from vehicle_stack.estimation.odometry_filter import OdometryFilter, OdometryNoise

    rng = np.random.default_rng(6)
    f = OdometryFilter(OdometryNoise(), 0.0)
    eps_true, s_true = 0.005, 0.0
    for k in range(1, 50001):  # 50 Hz, 10 m/s, 1000 s
        s_true += 0.2
        f.predict(0.2 * (1.0 + eps_true), 0.03, 0.02)
        if k % 250 == 0:  # a fix every 50 m, 2 m std
            f.update_position(s_true + rng.normal(0.0, 2.0) - f.x[0], 2.0)
    assert f.eps == pytest.approx(eps_true, rel=0.1)
    assert abs(f.x[0] - s_true) < 3.0 * math.sqrt(f.P[0, 0]) + 0.5
    # and where nothing corrects it, the covariance grows honestly with distance
    g = OdometryFilter(OdometryNoise(initial_eps_std=0.01), 0.0)
    for _ in range(5000):
        g.predict(1.0, 0.03, 0.1)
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
                f.predict(1.0, 0.02, 0.1)
            f.update_position(s_true + err - f.x[0], std, force=True, correlation=correlation)
            inside.append(abs(f.x[0] - s_true) <= 2.0 * math.sqrt(f.P[0, 0]))
        coverage[correlation] = float(np.mean(inside[50:]))
    assert coverage[rho] >= 0.9
    assert coverage[0.0] < 0.8


def test_experiment_paper_localization_rows(tmp_path, capsys) -> None:
    import json

    from vehicle_stack.cli import main

    assert (
        main(["experiment", "paper-localization", "--runs", "2", "--json", "--out", str(tmp_path)])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert [r["run"] for r in out["rows"]] == [1, 2]
    for key in ("rmse_vi_m", "rmse_ekf_m", "rmse_paper_ekf_m"):
        assert all(r[key] > 0 for r in out["rows"])
    assert out["mean_rmse_vi_m"] == pytest.approx(sum(r["rmse_vi_m"] for r in out["rows"]) / 2)
    assert main(["experiment", "paper-localization", "--runs", "0", "--out", str(tmp_path)]) == 2
