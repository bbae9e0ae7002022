"""The grade-profile matcher: a known shift, a tilted map error, an honest fix std, no fix
on a flat road, the odometer scale, the global search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.estimation_sim import hilly_map
from vehicle_stack.estimation.map_matching import GradeProfileMatcher, MatchConfig
from vehicle_stack.maps.grade_map import GradeMap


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


def test_global_match_finds_the_hills_of_a_mostly_flat_map() -> None:
    """The flatness test judges the stretch matched, not the whole map: a drive through
    the one hilly section of a flat 20 km map is located by the global search."""
    from vehicle_stack.estimation.map_matching import GradeProfileMatcher, MatchConfig
    from vehicle_stack.maps.grade_map import GradeMap

    s = np.arange(0.0, 20000.0, 5.0)
    hills = (s > 8000) & (s < 11000)
    p = np.where(hills, 0.04 * np.sin(s / 60.0) + 0.03 * np.sin(s / 23.0), 5e-4 * np.sin(s / 500))
    gm = GradeMap(s, np.zeros_like(s), p)
    m = GradeProfileMatcher(gm, MatchConfig())
    for x in np.arange(0.0, 900.0, 1.0):
        m.add(float(x), float(np.arcsin(np.interp(9000.0 + x, s, p))))
    fix = m.match_global(899.0)
    assert fix is not None and abs(fix.shift_m - 9899.0) < 1.0
