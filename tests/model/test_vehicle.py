"""The paper's longitudinal model (model/vehicle.py) against numbers computed by hand from
the paper's Model Parameters table (the plant: tests/sim/test_plant.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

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
