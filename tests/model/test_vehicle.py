"""The paper's longitudinal model (vehicle.py) and the plant (sim/plant.py) against numbers
computed by hand from the paper's Model Parameters table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vehicle_stack.model.vehicle import (
    J_PER_KWH,
    VehicleParams,
    acceleration,
    air_drag,
    gravity_force,
    resistive_force,
    rolling_resistance,
    traction_energy_kwh,
)
from vehicle_stack.sim.plant import plant_step

P = VehicleParams()
ROLL_FLAT = 1360 * 9.81 * 0.01  # 133.416 N
DRAG_20 = 0.5 * 1.225 * 0.24 * 2.30 * 400  # 135.24 N


def test_paper_parameters() -> None:
    assert (P.mass_kg, P.frontal_area_m2, P.air_density) == (1360.0, 2.30, 1.225)
    assert (P.drag_coefficient, P.rolling_coefficient, P.g) == (0.24, 0.01, 9.81)
    assert (P.u_min_n, P.u_max_n) == (-3000.0, 3000.0)
    assert P.drag_factor == pytest.approx(0.33810, rel=1e-12)


def test_forces_by_hand() -> None:
    assert math.isclose(DRAG_20, 135.24, rel_tol=1e-12)
    assert math.isclose(ROLL_FLAT, 133.416, rel_tol=1e-12)
    assert air_drag(P, 20.0) == pytest.approx(135.24, rel=1e-12)
    assert air_drag(P, 0.0) == 0.0
    assert rolling_resistance(P, 0.0) == pytest.approx(133.416, rel=1e-12)
    assert gravity_force(P, 0.05) == pytest.approx(667.08, rel=1e-12)
    assert gravity_force(P, -0.05) == pytest.approx(-667.08, rel=1e-12)
    assert rolling_resistance(P, 0.05) == pytest.approx(133.416 * math.sqrt(1 - 0.0025), rel=1e-12)
    assert resistive_force(P, 20.0, 0.05) == pytest.approx(
        135.24 + 133.416 * math.sqrt(0.9975) + 667.08, rel=1e-12
    )


def test_forces_on_arrays() -> None:
    v = np.array([0.0, 10.0, 20.0])
    grade = np.array([0.0, 0.05, -0.05])
    np.testing.assert_allclose(air_drag(P, v), [0.0, 33.81, 135.24], rtol=1e-12)
    np.testing.assert_allclose(
        rolling_resistance(P, grade), 133.416 * np.sqrt([1.0, 0.9975, 0.9975]), rtol=1e-12
    )
    np.testing.assert_allclose(gravity_force(P, grade), [0.0, 667.08, -667.08], rtol=1e-12)


@pytest.mark.parametrize(
    ("u", "v", "grade"),
    [(0.0, 20.0, 0.0), (1000.0, 20.0, 0.05), (-3000.0, 5.0, -0.05), (3000.0, 0.0, 0.02)],
)
def test_acceleration_is_eq7(u: float, v: float, grade: float) -> None:
    drag = 0.5 * 1.225 * 0.24 * 2.30 * v * v
    roll = 1360 * 9.81 * 0.01 * math.sqrt(1 - grade * grade)
    grav = 1360 * 9.81 * grade
    expected = (u - drag - roll - grav) / 1360
    assert acceleration(P, u, v, grade) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_acceleration_coasting_at_20_on_flat() -> None:
    assert acceleration(P, 0.0, 20.0, 0.0) == pytest.approx(-(135.24 + 133.416) / 1360)


def test_holding_speed_needs_the_resistive_force() -> None:
    u = resistive_force(P, 15.0, 0.03)
    assert acceleration(P, u, 15.0, 0.03) == pytest.approx(0.0, abs=1e-12)


def test_traction_energy_bills_only_positive_force() -> None:
    e = traction_energy_kwh([1000.0, -1000.0], [10.0, 10.0], 1.0)
    assert e == pytest.approx(1.0 / 360.0, rel=1e-12)  # 10000 J
    assert e * J_PER_KWH == pytest.approx(10000.0)
    assert traction_energy_kwh([-500.0, -1.0], [10.0, 20.0], 0.2) == 0.0
    assert traction_energy_kwh([2000.0, 1000.0], [5.0, 10.0], [0.5, 2.0]) == pytest.approx(
        (2000 * 5 * 0.5 + 1000 * 10 * 2.0) / 3.6e6
    )


# ------------------------------------------------------------------------------ plant
def test_standstill_holds_below_gravity_plus_rolling() -> None:
    grade = 0.05
    hold = 667.08 + 133.416 * math.sqrt(1 - grade * grade)  # 800.33 N
    for u in (-3000.0, 0.0, 500.0, hold - 1.0):
        assert plant_step(P, 12.0, 0.0, u, grade, 0.01) == (12.0, 0.0, 0.0)
    s, v, a = plant_step(P, 12.0, 0.0, hold + 100.0, grade, 0.01)
    assert v > 0.0 and s > 12.0
    assert a == pytest.approx(100.0 / 1360, rel=1e-9)
    # on the flat: rolling resistance alone holds it
    assert plant_step(P, 0.0, 0.0, 133.0, 0.0, 0.01) == (0.0, 0.0, 0.0)


def test_no_backwards_rolling() -> None:
    s, v = 100.0, 0.5
    for _ in range(200):  # hard braking uphill
        s_next, v_next, a = plant_step(P, s, v, -3000.0, 0.05, 0.05)
        assert v_next >= 0.0
        assert s_next >= s
        assert a == pytest.approx((v_next - v) / 0.05)
        s, v = s_next, v_next
    assert v == 0.0
    decel = (3000.0 + 667.08 + 133.416 * math.sqrt(0.9975)) / 1360  # drag negligible
    assert s - 100.0 == pytest.approx(0.5**2 / (2 * decel), abs=0.01)  # stopping distance


def test_plant_step_is_one_euler_step_of_eq7() -> None:
    s, v, u, grade, dt = 50.0, 12.0, 800.0, 0.02, 0.01
    a = acceleration(P, u, v, grade)
    s1, v1, a1 = plant_step(P, s, v, u, grade, dt)
    assert v1 == pytest.approx(v + a * dt, rel=1e-12)
    assert s1 == pytest.approx(s + 0.5 * (v + v1) * dt, rel=1e-12)
    assert a1 == pytest.approx(a, rel=1e-9)


def test_coast_down_matches_a_fine_ode_integration() -> None:
    k, roll, m = P.drag_factor, ROLL_FLAT, P.mass_kg

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        return [y[1], (-k * y[1] ** 2 - roll) / m]

    ref = solve_ivp(rhs, (0.0, 10.0), [0.0, 20.0], method="DOP853", rtol=1e-11, atol=1e-11)
    s_ref, v_ref = ref.y[0, -1], ref.y[1, -1]
    # closed form: v(t) = sqrt(R/k) tan(atan(v0 sqrt(k/R)) - t sqrt(kR)/m)
    c = math.sqrt(roll / k)
    v_exact = c * math.tan(math.atan(20.0 / c) - 10.0 * math.sqrt(k * roll) / m)
    assert v_ref == pytest.approx(v_exact, rel=1e-8)

    s, v = 0.0, 20.0
    for _ in range(1000):
        s, v, _a = plant_step(P, s, v, 0.0, 0.0, 0.01)
    assert v == pytest.approx(v_ref, rel=0.005)
    assert s == pytest.approx(s_ref, rel=0.005)
    assert 17.0 < v < 19.0  # it did decelerate by about 2 m/s
