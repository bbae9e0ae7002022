"""The one config object. TOML file, every key optional, defaults built in.

It composes the packages' own settings (``EstimatorConfig`` of estimation/, ``SafetyConfig``
of control/, ``MonitorConfig``, ``VehicleParams``), so that the maths never imports this
module and with it the TOML reading (docs/design.md, import rules)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vehicle_stack.control.safety import SafetyConfig
from vehicle_stack.errors import require_non_negative, require_positive
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.estimation.monitor import MonitorConfig
from vehicle_stack.io.reference_files import ReferenceConfig
from vehicle_stack.io.tomlconf import from_dict, read_toml
from vehicle_stack.model.vehicle import VehicleParams


@dataclass(frozen=True)
class MpcConfig:
    """Tracking MPC (paper Eq. 14): horizon N, Ts, weights (u in kN inside the QP)."""

    horizon: int = 5
    ts_s: float = 0.2
    # effort weight, (m/s)^2 per kN^2: 1.0, not 0.05, in closed loop on the estimator's
    # speed (wheel noise): 0.05 made u chatter (5x the sum of |du|) for +13 % energy
    gamma: float = 1.0
    terminal_weight: float = 10.0  # the terminal cost p(v(t+N|t)), times the stage weight
    slack_weight: float = 100.0  # soft speed bounds (larger slows OSQP down for no gain)
    min_preview_speed_mps: float = 1.0  # preview s_k = s + k Ts max(v, this) at standstill

    def __post_init__(self) -> None:
        if not 1 <= self.horizon <= 200:
            raise ValueError("horizon must be in 1..200")
        require_positive(self, "ts_s", "terminal_weight", "slack_weight")
        require_non_negative(self, "gamma", "min_preview_speed_mps")


@dataclass(frozen=True)
class TelemetryConfig:
    """Zenoh telemetry (docs/design.md): peer mode, multicast scouting always off, explicit
    endpoints. A router or a second computer is a ``connect`` endpoint."""

    enabled: bool = True
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()  # e.g. a router: "tcp/192.168.1.10:7447"
    queue_size: int = 10000  # messages waiting for the publisher thread; full: drop, count
    key_root: str = "vehicle"  # key expressions vehicle/<vehicle_id>/<topic>
    recorder_key: str = "vehicle/**"  # what the recorder subscribes to
    recorder_connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    flush_s: float = 0.5  # the recorder ends its chunk and flushes at least this often
    # samples per topic the publisher keeps for a recorder that joins late (Zenoh's
    # advanced publisher cache; 2000: 20 s of the 100 Hz IMU)
    cache_samples: int = 2000
    # run: before control starts, wait at most this long for a subscriber (the recorder)
    # to be routed to every topic (0: no wait)
    wait_subscribers_s: float = 2.0

    def __post_init__(self) -> None:
        if self.queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        if self.cache_samples < 0:
            raise ValueError("cache_samples must be >= 0")
        if not self.wait_subscribers_s >= 0:
            raise ValueError("wait_subscribers_s must be >= 0")
        require_positive(self, "flush_s")
        if self.flush_s > 1.0:
            raise ValueError("flush_s must be <= 1 (kill -9 loses at most a second)")


@dataclass(frozen=True)
class Config:
    profile: str = "vehicle_stack"
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    monitor: MonitorConfig = field(default_factory=MonitorConfig)  # input-health checks
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)  # --reference fixes
    vehicle_id: str = "sim"
    status_period_s: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "status_period_s")


def load_config(path: Path | None) -> Config:
    """Defaults, overridden by the TOML file's keys (unknown keys or wrong types: InputError)."""
    if path is None:
        return Config()
    return from_dict(Config, read_toml(path), str(path))
