"""The estimator on a real car's sensors (issue 13 point 4): a 2 Hz OBD speed still forms
theta_m (staleness follows the input's rate), a quantized speed's noise is never below its
quantization, and from a known start the matcher's window grows from it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.estimation_sim import hilly_map
from vehicle_stack.config import load_config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.estimation.map_matching import GradeProfileMatcher, MatchConfig, resolve_grow
from vehicle_stack.estimation.noise import WhiteNoiseMonitor
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import G

KMH = 1.0 / 3.6


def test_a_2_hz_obd_speed_forms_theta_m_and_is_not_stale_between_samples() -> None:
    gm = hilly_map()
    est = Estimator(EstimatorConfig(kind="ekf"), gm, 100.0, 2.0)
    v = 12.0
    for k in range(6000):  # 60 s: IMU at 100 Hz, an OBD speed (1 km/h) every 0.5 s
        t = 0.01 * k
        est.on_accel(t, G * float(gm.grade_at(v * t)))
        if k % 50 == 0:
            est.on_wheel_speed(t, round(v / KMH) * KMH)
    assert not est.wheels_stale(59.99 + 0.4)  # 0.89 s after the last speed: not stale yet
    assert est.wheels_stale(59.99 + 2.0)
    assert est.meter.theta is not None
    assert est.updates["theta"] >= 20  # every 5th speed (2.5 s) after the filters settle


def test_the_noise_of_a_quantized_speed_is_at_least_its_quantization() -> None:
    q = 1.0 * KMH
    monitor = WhiteNoiseMonitor(initial_std=0.05, floor_std=0.005)
    for k in range(400):  # a slow ramp read at 1 km/h: held values, then one step
        monitor.add(round((10.0 + 0.002 * k) / q) * q)
    assert monitor.quantum == pytest.approx(q)
    assert monitor.std == pytest.approx(q / math.sqrt(12.0))
    fine = WhiteNoiseMonitor(initial_std=0.05, floor_std=0.005)
    rng = np.random.default_rng(1)
    for _ in range(400):  # continuous noise: no quantum to speak of, the learned noise
        fine.add(10.0 + 0.02 * rng.normal())
    assert 0.015 < fine.std < 0.025


@pytest.mark.parametrize("map_grade_std", [0.0, MatchConfig().map_grade_std])
def test_from_a_known_start_the_window_grows_and_finds_scale_and_position(
    map_grade_std: float,
) -> None:
    """A 1 % short odometer over 400 m of road from a known start: the growing window's
    fix gives the position to a metre and eps to 0.25 %, long before a sliding window of
    800 m is full."""
    gm = hilly_map()
    # an exact map, stated so or stated as 2 m elevation data (the fit's residual shows the
    # map is better than stated: the stated accuracy does not floor the fix)
    matcher = GradeProfileMatcher(gm, MatchConfig(grow=True, map_grade_std=map_grade_std))
    s0, eps = 500.0, -0.01
    matcher.start_at(s0)
    fix, s_fix = None, math.nan
    for odo in np.arange(s0, s0 + 400.0, 2.0):
        s_true = s0 + (odo - s0) / (1.0 + eps)
        matcher.add(float(odo), math.asin(float(gm.grade_at(s_true))) + 0.02)  # + a bias
        if matcher.due():
            fix, s_fix = matcher.match_from_start(float(odo), s0, 0.5, 0.0, 0.01), s_true
    assert fix is not None and matcher.growing
    assert abs(fix.s_m - s_fix) < 1.0
    assert abs(fix.eps - eps) < 0.0025
    assert fix.cov[0] > 0.0 and fix.cov[3] > 0.0


def test_an_uninformative_growing_window_gives_no_fix_and_hands_over() -> None:
    """A map off by 3 % of grade, as stated and as the fit's residual shows (a 3 % wave of
    120 m the map lacks): the growing window never knows eps better than its prior, so it
    gives no fix; once the sliding window is full the sliding fixes take over, on their own
    schedule (as without ``grow``)."""
    gm = hilly_map()
    matcher = GradeProfileMatcher(gm, MatchConfig(grow=True, map_grade_std=0.03))
    s0, eps = 500.0, -0.01
    matcher.start_at(s0)
    fixes = []
    for odo in np.arange(s0, s0 + 900.0, 2.0):
        s_true = s0 + (odo - s0) / (1.0 + eps)
        wave = 0.03 * math.sqrt(2.0) * math.sin(2.0 * math.pi * s_true / 120.0)
        matcher.add(float(odo), math.asin(float(gm.grade_at(s_true))) + 0.02 + wave)
        if matcher.due() and matcher.growing:
            fixes.append(matcher.match_from_start(float(odo), s0, 0.5, 0.0, 0.01))
        if odo - s0 == 780.0:
            assert matcher.growing
    assert fixes and all(f is None for f in fixes)
    assert matcher.rejected["uninformative"] == len(fixes)
    assert not matcher.growing and matcher.due()  # the sliding window's first fix is due


def test_grow_auto_is_on_only_at_a_gnss_fix_and_a_bad_value_is_an_error(tmp_path: Path) -> None:
    """``grow = "auto"`` (the default) resolves on at a start from a reference's fix, off
    otherwise; true and false stay as given; any other word is an InputError naming it."""
    auto = MatchConfig()
    assert auto.grow == "auto"
    assert resolve_grow(auto, at_fix=True).grow is True
    assert resolve_grow(auto, at_fix=False).grow is False
    assert resolve_grow(MatchConfig(grow=False), at_fix=True).grow is False
    assert resolve_grow(MatchConfig(grow=True), at_fix=False).grow is True
    matcher = GradeProfileMatcher(hilly_map(), auto)  # unresolved: no growing window
    matcher.start_at(100.0)
    assert matcher.origin is None
    for value, ok in (("true", True), ('"auto"', True), ('"sometimes"', False)):
        path = tmp_path / "c.toml"
        path.write_text(f"[estimator.matching]\ngrow = {value}\n")
        if ok:
            assert load_config(path).estimator.matching.grow in (True, "auto")
        else:
            with pytest.raises(InputError, match="grow must be true, false or"):
                load_config(path)


def _gentle_map() -> GradeMap:
    """A road whose grade varies by only 0.5 % RMS at 70-180 m: below the 1 % a stretch
    must carry against a 2 m elevation map's error."""
    s = np.arange(0.0, 2001.0, 1.0)
    grade = 0.005 * np.sin(2 * np.pi * s / 180.0) + 0.005 * np.sin(2 * np.pi * s / 70.0 + 1.0)
    altitude = np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]))])
    return GradeMap(s, altitude, grade)


@pytest.mark.parametrize(("noise_rad", "fixes"), [(0.0005, True), (0.02, False)])
def test_a_gentle_road_is_a_feature_where_the_map_fits_to_the_sensors_noise(
    noise_rad: float, fixes: bool
) -> None:
    """0.5 % of grade is a feature where the fit's residual is 0.05 % (an exact map, clean
    sensors: growing fixes), not where it is 2 % (featureless, as against the stated 1 %)."""
    gm = _gentle_map()
    matcher = GradeProfileMatcher(gm, MatchConfig(grow=True))
    rng = np.random.default_rng(3)
    s0, eps = 300.0, 0.008
    matcher.start_at(s0)
    got = []
    for odo in np.arange(s0, s0 + 600.0, 2.0):
        s_true = s0 + (odo - s0) / (1.0 + eps)
        theta = math.asin(float(gm.grade_at(s_true))) + 0.01 + rng.normal(0.0, noise_rad)
        matcher.add(float(odo), theta)
        if matcher.due() and matcher.growing:
            got.append(matcher.match_from_start(float(odo), s0, 0.5, 0.0, 0.01))
    taken = [f for f in got if f is not None]
    if fixes:
        assert taken and abs(taken[-1].eps - eps) < 0.002
        assert matcher.rejected["featureless"] < len(got)
    else:
        assert not taken and matcher.rejected["featureless"] == len(got)
