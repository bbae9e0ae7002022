"""The ``outage`` family (sim/outage.py): seeded, its start rule, the real car's sensors."""

from __future__ import annotations

import numpy as np

from vehicle_stack.maps.builder import map_from_altitude
from vehicle_stack.sim import outage
from vehicle_stack.sim.scenarios import build_scenario
from vehicle_stack.sim.sensors import wheel_speeds


def test_the_same_seed_is_the_same_outage_and_seeds_differ() -> None:
    a, b, c = build_scenario("outage", 3), build_scenario("outage", 3), build_scenario("outage", 4)
    assert a.outage_start_m == b.outage_start_m
    assert a.sensors == b.sensors
    assert np.array_equal(a.prior_map.grade, b.prior_map.grade)
    assert np.array_equal(a.route.s_m, b.route.s_m)
    assert (a.outage_start_m, a.sensors) != (c.outage_start_m, c.sensors)


def test_every_start_obeys_the_rule_and_the_car_is_a_real_one() -> None:
    for seed in range(1, 21):
        sc = build_scenario("outage", seed)
        s0 = sc.outage_start_m
        assert s0 is not None
        assert outage.grade_change(sc.road, s0) >= outage.MIN_GRADE_CHANGE
        assert sc.road.s_min + outage.RUN_UP_M <= s0
        assert s0 + outage.OUTAGE_M + outage.TAIL_M <= sc.road.s_max
        assert sc.start_m == s0 - outage.RUN_UP_M
        tire = float(np.mean(sc.sensors.tire_radius_error))
        assert 0.004 <= abs(tire) <= 0.016
        assert 0.1 <= abs(sc.sensors.accel_offset_mps2) <= 0.4
        assert sc.sensors.wheel_rate_hz in (50.0, 80.0)
        # the map the stack gets is not the road
        s = np.arange(s0, s0 + 1000.0, 5.0)
        assert np.std(sc.prior_map.grade_at(s) - sc.road.grade_at(s)) > 0.002


def test_the_rule_refuses_a_flat_road_and_a_mild_one() -> None:
    s = np.arange(0.0, 6000.0, 5.0)
    flat = map_from_altitude(s, np.zeros_like(s), spacing_m=5.0, smoothing_m=0.0)
    assert outage.informative_starts(flat).size == 0
    mild = map_from_altitude(s, 0.004 * s, spacing_m=5.0, smoothing_m=0.0)  # 0.4 % all along
    assert outage.informative_starts(mild).size == 0
    step = map_from_altitude(
        s, np.where(s < 3000.0, 0.0, 0.03 * (s - 3000.0)), spacing_m=5.0, smoothing_m=0.0
    )
    starts = outage.informative_starts(step)  # a 3 % step at 3000 m
    assert starts.size > 0
    assert starts.min() >= 3000.0 - outage.RULE_WINDOW_M - 5.0 and starts.max() <= 3000.0


def test_wheel_speeds_carry_the_cars_own_resolution() -> None:
    sc = build_scenario("outage", 1)
    q = sc.sensors.wheel_quantum_mps
    w = wheel_speeds(sc.sensors, np.linspace(1.0, 20.0, 500), np.random.default_rng(0))
    assert np.allclose(w / q, np.round(w / q), atol=1e-6)
