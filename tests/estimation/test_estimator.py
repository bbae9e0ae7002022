"""The Estimator facade under bad or missing input (issue 4, item 5) and the global start
(item 6), on simulated drives fed straight into the Estimator (no CAN)."""

from __future__ import annotations

import math
from dataclasses import astuple

import numpy as np
import pytest

from tests.estimation_sim import estimator, feed, random_map, simulate
from vehicle_stack.messages import EstimatorMode

NO_BIAS = (0.0, 0.0)


def error(est, d, t: float) -> float:
    k = int(np.searchsorted(d.t, t))
    return est.estimate(float(d.t[k])).s_m - float(d.s[k])


def test_chi_square_gating_is_counted_and_leaves_the_state_alone() -> None:
    gm = random_map(4000.0, 1)
    d = simulate(gm, 1, duration=120.0, bias=NO_BIAS)
    est, twin = estimator(gm, kind="ekf"), estimator(gm, kind="ekf")
    feed(twin, d)  # the same drive without the spike
    feed(est, d, 0.0, 60.0)  # starts moving at 11 m/s: the filter starts at that speed
    assert est.gated["wheel_speed"] == 0
    updates = est.updates["wheel_speed"]
    x_before = est.filter.x.copy()
    est.on_wheel_speed(60.0, 45.0)  # a 30 m/s spike
    assert est.gated["wheel_speed"] == 1
    assert est.updates["wheel_speed"] == updates + 1
    assert est.last_v_innovation is not None and not est.last_v_innovation.accepted
    assert est.last_v_innovation.nis > est.filter.gate
    assert abs(est.filter.x[1] - x_before[1]) < 0.05  # predicted to t = 60, not updated
    feed(est, d, 60.001, 120.0)
    assert est.gated["wheel_speed"] == 1  # the good samples after it all pass
    assert abs(error(est, d, 119.9) - error(twin, d, 119.9)) < 0.05


@pytest.mark.parametrize("kind", ["ekf", "map_odometry"])
def test_late_and_out_of_order_samples_within_the_window(kind: str) -> None:
    """Each wheel speed arriving 10 ms late (after the next IMU sample, the pipeline's
    window is 50 ms): no crash, and the estimate within centimetres of the in-order one."""
    gm = random_map(4000.0, 2)
    d = simulate(gm, 2, duration=120.0, bias=NO_BIAS)
    in_order = estimator(gm, kind=kind)
    feed(in_order, d)
    late = estimator(gm, kind=kind)
    pending = None
    for k in range(d.t.size):
        late.on_accel(float(d.t[k]), float(d.a_sensor[k]))
        if pending is not None:
            late.on_wheel_speed(*pending)
            pending = None
        if k % 2 == 0:
            pending = (float(d.t[k]), float(d.v_wheel[k // 2]))
    t_end = float(d.t[-2])
    a, b = in_order.estimate(t_end), late.estimate(t_end)
    assert math.isfinite(b.s_m) and math.isfinite(b.p_ss)
    assert abs(a.s_m - b.s_m) < 0.2
    assert late.gated["wheel_speed"] == in_order.gated["wheel_speed"]


@pytest.mark.parametrize("kind", ["ekf", "map_odometry"])
def test_stale_wheels_flag_predict_only_and_recover(kind: str) -> None:
    gm = random_map(4000.0, 3)
    d = simulate(gm, 3, duration=130.0, bias=NO_BIAS)
    est, ref = estimator(gm, kind=kind), estimator(gm, kind=kind)
    feed(ref, d, 0.0, 101.5)  # the same drive without the gap
    feed(est, d, 0.0, 100.0)
    assert est.degraded(99.99) == ()
    keep = d.v_wheel.copy()
    d.v_wheel[(d.t[::2] >= 100.0) & (d.t[::2] < 101.5)] = np.nan  # wheels silent 1.5 s
    for k in np.flatnonzero((d.t >= 100.0) & (d.t < 101.5)).tolist():
        est.on_accel(float(d.t[k]), float(d.a_sensor[k]))  # the IMU goes on
    assert "wheels_stale" in est.degraded(101.4)
    if kind == "ekf":
        assert est.mode(101.4) == EstimatorMode.EKF_PREDICT_ONLY
    assert abs(error(est, d, 101.49) - error(ref, d, 101.49)) < 0.3  # predicted through it
    d.v_wheel[:] = keep
    feed(ref, d, 101.5, 130.0)
    feed(est, d, 101.5, 130.0)
    assert est.degraded(129.9) == ()
    assert est.mode(129.9) == (EstimatorMode.EKF if kind == "ekf" else EstimatorMode.MAP_ODOMETRY)
    assert abs(error(est, d, 129.9) - error(ref, d, 129.9)) < 0.3


def test_non_finite_inputs_are_rejected_and_change_nothing() -> None:
    gm = random_map(4000.0, 4)
    d = simulate(gm, 4, duration=60.0, bias=NO_BIAS)
    clean = estimator(gm, kind="ekf", estimate_bias=True)
    feed(clean, d)
    dirty = estimator(gm, kind="ekf", estimate_bias=True)
    for k in range(d.t.size):
        dirty.on_accel(float(d.t[k]), float(d.a_sensor[k]))
        if k % 2 == 0:
            dirty.on_wheel_speed(float(d.t[k]), float(d.v_wheel[k // 2]))
        if k % 1000 == 500:
            dirty.on_accel(float(d.t[k]), math.nan)
            dirty.on_wheel_speed(float(d.t[k]), math.inf)
            dirty.on_wheel_speed(math.nan, 10.0)
    assert dirty.rejected == {"non_finite_accel": 6, "non_finite_wheel_speed": 12}
    assert np.array_equal(dirty.filter.x, clean.filter.x)  # bit for bit
    assert np.array_equal(dirty.filter.P, clean.filter.P)


@pytest.mark.parametrize("kind", ["ekf", "map_odometry"])
def test_leaving_the_map_is_flagged_not_a_crash(kind: str) -> None:
    gm = random_map(1500.0, 5)
    d = simulate(gm, 5, duration=200.0, bias=NO_BIAS)  # ~2.2 km: past the map's end
    assert d.s[-1] > gm.s_max + 500.0
    est = estimator(gm, kind=kind)
    feed(est, d)
    t_end = float(d.t[-1])
    assert "off_map" in est.degraded(t_end)
    assert kind == "map_odometry" or est.left_map > 0
    e = est.estimate(t_end)
    assert math.isfinite(e.s_m) and math.isfinite(e.p_ss)
    assert abs(e.s_m - d.s[-1]) < 0.02 * d.s[-1]  # the odometer carries on


def test_covariance_stays_symmetric_positive_definite_over_a_whole_drive() -> None:
    gm = random_map(7000.0, 6)
    d = simulate(gm, 6, duration=250.0)
    est = estimator(
        gm,
        kind="ekf",
        estimate_bias=True,
        estimate_scale=True,
        estimate_grade_error=True,
        map_matching=True,
    )
    worst_asym, worst_eig, checks = 0.0, math.inf, 0
    for k in range(d.t.size):
        est.on_accel(float(d.t[k]), float(d.a_sensor[k]))
        if k % 2 == 0:
            est.on_wheel_speed(float(d.t[k]), float(d.v_wheel[k // 2]))
        if k % 10 == 0:
            P = est.filter.P
            worst_asym = max(worst_asym, float(np.max(np.abs(P - P.T))))
            worst_eig = min(worst_eig, float(np.linalg.eigvalsh(P)[0]))
            checks += 1
    assert checks > 2000 and est.filter.n == 6
    assert worst_asym <= 1e-12
    assert worst_eig > 0.0
    assert est.updates["position_fix"] > 3


@pytest.mark.parametrize(("kind", "s0"), [("map_odometry", 2500.0), ("ekf", 600.0)])
def test_global_start_finds_the_position_and_converges(kind: str, s0: float) -> None:
    """Started with no position (s0_m = 0, true start s0): a whole-map search locates the
    vehicle within about a kilometre, and the error then stays below 5 m."""
    gm = random_map(8000.0, 7)
    d = simulate(gm, 7, duration=420.0, bias=NO_BIAS, s0=s0)
    est = estimator(gm, kind=kind, start="global", map_matching=True)
    assert est.mode(0.0) == EstimatorMode.DEAD_RECKONING
    feed(est, d, 0.0, 30.0)
    assert "locating" in est.degraded(29.9)
    assert est.estimate(29.9).p_ss > 1e6  # honestly: anywhere on the map
    located_at = None
    for t0 in np.arange(30.0, 420.0, 10.0):
        feed(est, d, t0, t0 + 10.0)
        if est.located and located_at is None:
            located_at = float(np.interp(t0 + 10.0, d.t, d.s) - s0)
        if located_at is not None:
            assert abs(error(est, d, t0 + 9.9)) < 5.0
    assert located_at is not None and located_at < 1500.0
    assert est.degraded(419.9) == ()
    assert est.mode(419.9) != EstimatorMode.DEAD_RECKONING


@pytest.mark.parametrize("kind", ["ekf", "map_odometry"])
def test_a_long_silence_of_every_input_is_bridged_not_dropped(kind: str) -> None:
    """8 s with no frame at all (longer than max_predict_s): the distance driven in the gap
    is kept (about 90 m here, bridged at the speeds around it) and the reported sigma
    covers the error; dead reckoning bridges it too."""
    gm = random_map(4000.0, 5)
    d = simulate(gm, 5, duration=160.0, bias=NO_BIAS)
    est = estimator(gm, kind=kind)
    feed(est, d, 0.0, 100.0)
    feed(est, d, 108.0, 109.0)  # silence from 100 to 108 s, then one second of input
    driven = float(np.interp(108.0, d.t, d.s) - np.interp(100.0, d.t, d.s))
    assert driven > 60.0
    e = error(est, d, 108.99)
    sigma = math.sqrt(est.estimate(108.99).p_ss)
    assert abs(e) < 3.0 * sigma
    assert abs(e) < 0.25 * driven  # not dropped
    dr_error = est.dead_reckoning.position_at(108.99) - float(np.interp(108.99, d.t, d.s))
    assert abs(dr_error) < 0.25 * driven


# --------------------------------------------------------------- the facade's modes
@pytest.mark.parametrize(
    ("kind", "with_map", "mode"),
    [
        ("ekf", True, EstimatorMode.EKF),
        ("map_odometry", True, EstimatorMode.MAP_ODOMETRY),
        ("dead_reckoning", True, EstimatorMode.DEAD_RECKONING),
        ("ekf", False, EstimatorMode.DEAD_RECKONING),
        ("map_odometry", False, EstimatorMode.DEAD_RECKONING),
    ],
)
def test_the_mode_follows_the_kind_and_the_map(kind: str, with_map: bool, mode: EstimatorMode):
    """The configured filter runs only with a grade map; without one, or as
    ``dead_reckoning``, the estimate is the velocity integration (no variance)."""
    gm = random_map(4000.0, 8)
    d = simulate(gm, 8, duration=60.0, bias=NO_BIAS)
    est = estimator(gm if with_map else None, kind=kind)
    assert est.map_aided == (mode != EstimatorMode.DEAD_RECKONING)
    feed(est, d)
    t = float(d.t[-1])
    e = est.estimate(t)
    assert est.mode(t) == e.mode == mode
    assert est.degraded(t) == ()
    if mode == EstimatorMode.DEAD_RECKONING:
        assert e.s_m == est.dead_reckoning.position_at(t) and math.isnan(e.p_ss)
    else:
        assert math.isfinite(e.p_ss) and e.p_ss > 0.0
    assert abs(e.s_m - d.s[-1]) < 0.01 * d.s[-1]  # ~650 m driven


def test_before_any_input_everything_is_stale() -> None:
    est = estimator(random_map(4000.0, 8), kind="ekf")
    assert est.degraded(0.0) == ("wheels_stale", "imu_stale")
    assert est.mode(0.0) == EstimatorMode.EKF_PREDICT_ONLY
    e = est.estimate(0.0)
    assert (e.s_m, e.v_mps) == (0.0, 0.0)


@pytest.mark.parametrize("kind", ["ekf", "map_odometry"])
def test_stale_imu_is_flagged_and_the_wheels_carry_on(kind: str) -> None:
    """The IMU silent for 2 s while the wheel speeds go on: ``imu_stale`` only, the mode
    unchanged (the EKF predicts at constant speed with a larger process noise), the
    estimate still on the drive; nothing flagged once the IMU is back."""
    gm = random_map(4000.0, 9)
    d = simulate(gm, 9, duration=90.0, bias=NO_BIAS)
    est, ref = estimator(gm, kind=kind), estimator(gm, kind=kind)
    feed(ref, d, 0.0, 62.0)  # the same drive with the IMU
    feed(est, d, 0.0, 60.0)
    for k in np.flatnonzero((d.t >= 60.0) & (d.t < 62.0)).tolist():
        if k % 2 == 0:
            est.on_wheel_speed(float(d.t[k]), float(d.v_wheel[k // 2]))
    t = 61.98
    assert est.degraded(t) == ("imu_stale",)
    assert est.mode(t) == (EstimatorMode.EKF if kind == "ekf" else EstimatorMode.MAP_ODOMETRY)
    assert abs(error(est, d, t) - error(ref, d, t)) < 0.3
    feed(ref, d, 62.0, 90.0)
    feed(est, d, 62.0, 90.0)
    assert est.degraded(89.9) == ()
    assert abs(error(est, d, 89.9) - error(ref, d, 89.9)) < 0.3


@pytest.mark.parametrize("kind", ["map_odometry", "dead_reckoning"])
def test_non_finite_inputs_are_refused_and_counted_by_every_kind(kind: str) -> None:
    """As for the EKF above: refused, counted, and the estimate bit for bit that of the
    drive without them."""
    gm = random_map(4000.0, 4)
    d = simulate(gm, 4, duration=60.0, bias=NO_BIAS)
    clean, dirty = estimator(gm, kind=kind), estimator(gm, kind=kind)
    feed(clean, d)
    for k in range(d.t.size):
        dirty.on_accel(float(d.t[k]), float(d.a_sensor[k]))
        if k % 2 == 0:
            dirty.on_wheel_speed(float(d.t[k]), float(d.v_wheel[k // 2]))
        if k % 1000 == 500:
            dirty.on_accel(float(d.t[k]), math.inf)
            dirty.on_wheel_speed(float(d.t[k]), math.nan)
            dirty.on_wheel_speed(-math.inf, 10.0)
    assert dirty.rejected == {"non_finite_accel": 6, "non_finite_wheel_speed": 12}
    t = float(d.t[-1])
    np.testing.assert_equal(astuple(dirty.estimate(t)), astuple(clean.estimate(t)))
    assert dirty.mode(t) == clean.mode(t) and dirty.degraded(t) == clean.degraded(t) == ()
