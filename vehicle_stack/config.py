"""The one config object. TOML file, every key optional, defaults built in."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vehicle_stack.estimation.ekf import EkfNoise
from vehicle_stack.estimation.map_matching import MatchConfig
from vehicle_stack.estimation.monitor import MonitorConfig
from vehicle_stack.estimation.odometry_filter import OdometryNoise
from vehicle_stack.io.tomlconf import from_dict, read_toml
from vehicle_stack.model.vehicle import VehicleParams

ESTIMATOR_KINDS = ("ekf", "map_odometry", "dead_reckoning")
ESTIMATOR_STARTS = ("known", "global")


@dataclass(frozen=True)
class EstimatorConfig:
    # "ekf": the paper's EKF (+ the extensions below); "map_odometry": odometry corrected
    # by grade-profile matching; "dead_reckoning". The first two need a grade map.
    kind: str = "map_odometry"
    s0_m: float = 0.0  # known position at the start (the paper's GPS-lost point)
    # "known": start at s0_m; "global": no position known, a whole-map search of the
    # measured inclination finds it (needs a map-aided kind)
    start: str = "known"
    stale_after_s: float = 0.2  # an input older than this is stale
    # a gap longer than this is bridged at constant speed (EKF), not by the model
    max_predict_s: float = 1.0
    # a gap in the wheel speeds up to this long is bridged by the trapezoid of the speeds
    # before and after it, its uncertainty growing with the gap (velocity integration, map
    # odometry); a longer one is taken as a new start (a logger restarted), not integrated
    max_bridge_s: float = 60.0
    lowpass_cutoff_hz: float = 0.5  # accelerometer and wheel-speed low-pass (theta_m)
    theta_every: int = 5  # theta_m update every n-th wheel-speed sample
    estimate_bias: bool = False  # bias as a state; False: the paper's calibrated b0 + b1 t
    estimate_scale: bool = False  # wheel-speed scale error as a state
    estimate_grade_error: bool = False  # the map's grade error as a state
    bias_calibration: tuple[float, float] = (0.0, 0.0)  # b0 (m/s^2), b1 (m/s^3)
    no_imu_accel_std_mps2: float = 1.0  # process noise while the IMU is stale
    # Sensor white noise: learned online from the signals (estimation/noise.py), from these
    # starting values, never below the floors (about the DBC quantization).
    initial_accel_std_mps2: float = 0.05
    initial_wheel_std_mps: float = 0.05
    accel_std_floor_mps2: float = 0.002
    wheel_std_floor_mps: float = 0.005
    moving_mps: float = 1.0  # wheel noise is learned only above this speed
    gate_recovery: int = 10  # speed gated out this many times in a row: accept it anyway
    gate_recovery_fixes: int = 3  # the same for position fixes
    theta_window: int = 300  # theta_m updates over which its noise is matched
    noise: EkfNoise = field(default_factory=EkfNoise)
    theta_updates: bool = True  # the paper's theta_m update of the EKF
    map_matching: bool = True  # position fixes from grade-profile matching
    matching: MatchConfig = field(default_factory=MatchConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {', '.join(ESTIMATOR_KINDS)}")
        if self.start not in ESTIMATOR_STARTS:
            raise ValueError(f"start {self.start!r} is not one of {', '.join(ESTIMATOR_STARTS)}")
        if self.start == "global" and self.kind == "dead_reckoning":
            raise ValueError('start = "global" needs a map-aided kind (ekf or map_odometry)')
        if self.theta_every < 1 or self.gate_recovery < 1 or self.theta_window < 1:
            raise ValueError("theta_every, gate_recovery and theta_window must be >= 1")
        _positive(self, "stale_after_s", "max_predict_s", "max_bridge_s", "lowpass_cutoff_hz")
        _non_negative(self, "initial_accel_std_mps2", "initial_wheel_std_mps", "moving_mps")
        _positive(self, "accel_std_floor_mps2", "wheel_std_floor_mps")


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
        _positive(self, "ts_s", "terminal_weight", "slack_weight")
        _non_negative(self, "gamma", "min_preview_speed_mps")


@dataclass(frozen=True)
class SafetyConfig:
    rate_limit_n_per_s: float = 5000.0
    stale_periods: int = 2  # control periods without fresh input before the safe command
    coast_s: float = 1.0  # zero traction this long, then the gentle brake
    safe_brake_n: float = -800.0

    def __post_init__(self) -> None:
        _positive(self, "rate_limit_n_per_s", "coast_s")
        if self.stale_periods < 1:
            raise ValueError("stale_periods must be >= 1")
        if not self.safe_brake_n <= 0.0:
            raise ValueError("safe_brake_n must be <= 0 (a brake)")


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

    def __post_init__(self) -> None:
        if self.queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        _positive(self, "flush_s")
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
    vehicle_id: str = "sim"
    status_period_s: float = 1.0

    def __post_init__(self) -> None:
        _positive(self, "status_period_s")


def _positive(obj: object, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) > 0.0:  # also rejects NaN
            raise ValueError(f"{name} must be > 0")


def _non_negative(obj: object, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) >= 0.0:
            raise ValueError(f"{name} must be >= 0")


def load_config(path: Path | None) -> Config:
    """Defaults, overridden by the TOML file's keys (unknown keys or wrong types: InputError)."""
    if path is None:
        return Config()
    return from_dict(Config, read_toml(path), str(path))
