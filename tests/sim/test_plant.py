"""The plant (sim/plant.py): standstill held below gravity plus rolling, no rolling back, one
Euler step of the paper's Eq. 7, a coast-down against a fine ODE integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vehicle_stack.model.vehicle import VehicleParams, acceleration
from vehicle_stack.sim.plant import plant_step

P = VehicleParams()
ROLL_FLAT = 1360 * 9.81 * 0.01  # 133.416 N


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
