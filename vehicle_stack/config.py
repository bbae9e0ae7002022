"""The one config object. TOML file, every key optional, defaults built in."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vehicle_stack.tomlconf import from_dict, read_toml
from vehicle_stack.vehicle import VehicleParams


@dataclass(frozen=True)
class EstimatorConfig:
    s0_m: float = 0.0  # known position at the start (the paper's GPS-lost point)
    stale_after_s: float = 0.2  # wheel speeds older than this: inputs are stale


@dataclass(frozen=True)
class MpcConfig:
    """Tracking MPC (paper Eq. 14): horizon N, Ts, weights (u in kN inside the QP)."""

    horizon: int = 5
    ts_s: float = 0.2
    gamma: float = 0.05  # effort weight, (m/s)^2 per kN^2
    terminal_weight: float = 10.0  # the terminal cost p(v(t+N|t)), times the stage weight
    slack_weight: float = 100.0  # soft speed bounds (larger slows OSQP down for no gain)
    min_preview_speed_mps: float = 1.0  # preview s_k = s + k Ts max(v, this) at standstill


@dataclass(frozen=True)
class SafetyConfig:
    rate_limit_n_per_s: float = 5000.0
    stale_periods: int = 2  # control periods without fresh input before the safe command
    coast_s: float = 1.0  # zero traction this long, then the gentle brake
    safe_brake_n: float = -800.0


@dataclass(frozen=True)
class Config:
    profile: str = "vehicle_stack"
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    vehicle_id: str = "sim"
    status_period_s: float = 1.0


def load_config(path: Path | None) -> Config:
    """Defaults, overridden by the TOML file's keys (unknown keys or wrong types: InputError)."""
    if path is None:
        return Config()
    return from_dict(Config, read_toml(path), str(path))
