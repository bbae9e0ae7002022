"""The paper's longitudinal vehicle model (Control System Architecture, Vehicle Model).

m dv/dt = u - F_airdrag - F_rolling - F_gravity   (paper Eq. 7), u = F_traction - F_brake,
F_airdrag = 1/2 rho Cd Af v^2, F_rolling = m g Cr cos(theta), F_gravity = m g sin(theta).
The road grade is given as p = sin(theta) throughout, as the grade map p(s).
Pure functions over floats or numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

G = 9.81  # m/s^2

FloatOrArray = TypeVar("FloatOrArray", float, npt.NDArray[np.float64])

J_PER_KWH = 3.6e6


@dataclass(frozen=True)
class VehicleParams:
    """Model Parameters table of the paper (2015-16 Hyundai Genesis)."""

    mass_kg: float = 1360.0
    frontal_area_m2: float = 2.30
    air_density: float = 1.225
    drag_coefficient: float = 0.24
    rolling_coefficient: float = 0.01
    g: float = G
    u_min_n: float = -3000.0
    u_max_n: float = 3000.0

    def __post_init__(self) -> None:
        for name in ("mass_kg", "frontal_area_m2", "air_density", "g"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not (self.drag_coefficient >= 0.0 and self.rolling_coefficient >= 0.0):
            raise ValueError("drag and rolling coefficients must be >= 0")
        if not self.u_min_n <= 0.0 <= self.u_max_n:
            raise ValueError("need u_min_n <= 0 <= u_max_n")

    @property
    def drag_factor(self) -> float:
        """k in F_airdrag = k v^2, N s^2/m^2."""
        return 0.5 * self.air_density * self.drag_coefficient * self.frontal_area_m2


def air_drag(p: VehicleParams, v: FloatOrArray) -> FloatOrArray:
    """F_airdrag = 1/2 rho Cd Af v^2 (drag opposes forward motion; v >= 0 here)."""
    return p.drag_factor * v * v


def rolling_resistance(p: VehicleParams, grade: FloatOrArray) -> FloatOrArray:
    """F_rolling = m g Cr cos(theta), with cos(theta) = sqrt(1 - p^2)."""
    return p.mass_kg * p.g * p.rolling_coefficient * np.sqrt(1.0 - grade * grade)


def gravity_force(p: VehicleParams, grade: FloatOrArray) -> FloatOrArray:
    """F_gravity = m g sin(theta) = m g p."""
    return p.mass_kg * p.g * grade


def resistive_force(p: VehicleParams, v: FloatOrArray, grade: FloatOrArray) -> FloatOrArray:
    """F_airdrag + F_rolling + F_gravity: what u must overcome to hold speed."""
    return air_drag(p, v) + rolling_resistance(p, grade) + gravity_force(p, grade)


def acceleration(
    p: VehicleParams, u: FloatOrArray, v: FloatOrArray, grade: FloatOrArray
) -> FloatOrArray:
    """dv/dt of paper Eq. 7 for input force u (N), speed v (m/s), grade p = sin(theta)."""
    return (u - resistive_force(p, v, grade)) / p.mass_kg


def traction_energy_kwh(u: npt.ArrayLike, v: npt.ArrayLike, dt: npt.ArrayLike) -> float:
    """Positive traction work sum(max(u, 0) v dt) in kWh: the energy every experiment reports.

    Braking work is not recovered (the paper's cost bills only u_p, the positive part of u).
    """
    u_a, v_a, dt_a = (np.asarray(x, dtype=float) for x in (u, v, dt))
    return float(np.sum(np.maximum(u_a, 0.0) * v_a * dt_a) / J_PER_KWH)
