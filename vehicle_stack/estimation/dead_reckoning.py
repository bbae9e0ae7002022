"""Velocity integration: the paper's baseline, always run beside the EKF."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class DeadReckoning:
    """s(t) = s0 + integral of the wheel-speed velocity v_m (trapezoid between samples)."""

    s_m: float = 0.0
    v_mps: float = 0.0
    t: float | None = None

    def update(self, t: float, v_m: float) -> None:
        if self.t is not None and t > self.t:
            self.s_m += 0.5 * (self.v_mps + v_m) * (t - self.t)
        if self.t is None or t >= self.t:
            self.t = t
            self.v_mps = v_m

    def position_at(self, t: float) -> float:
        """Position extrapolated at constant speed to time t."""
        if self.t is None:
            return self.s_m
        return self.s_m + self.v_mps * (t - self.t)
