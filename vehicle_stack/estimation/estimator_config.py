"""The estimator's settings (``[estimator]`` of the config TOML): which filter, its start,
staleness, low-pass, noise floors and the filters' own settings."""

from __future__ import annotations

from dataclasses import dataclass, field

from vehicle_stack.errors import require_non_negative, require_positive
from vehicle_stack.estimation.ekf import EkfNoise
from vehicle_stack.estimation.map_matching import MatchConfig
from vehicle_stack.estimation.odometry_filter import OdometryNoise

ESTIMATOR_KINDS = ("ekf", "map_odometry", "dead_reckoning")
ESTIMATOR_STARTS = ("known", "global")
ESTIMATOR_BACKENDS = ("numpy", "filterpy")
GRADE_FIXES = ("auto", "on", "off")


@dataclass(frozen=True)
class EstimatorConfig:
    # "ekf": the paper's EKF (+ the extensions below); "map_odometry": odometry corrected
    # by grade-profile matching; "dead_reckoning". The first two need a grade map.
    kind: str = "map_odometry"
    # kind "ekf" only: "numpy" (the stack's filter) or "filterpy" (the same EKF on filterpy's
    # ExtendedKalmanFilter: the slow reference, the same estimates to 1e-9)
    backend: str = "numpy"
    s0_m: float = 0.0  # known position at the start (the paper's GPS-lost point)
    # "known": start at s0_m; "global": no position known, a whole-map search of the
    # measured inclination finds it (needs a map-aided kind)
    start: str = "known"
    # an input is stale when older than stale_periods of its nominal period (the profile's
    # rate: 1.5 s for a 2 Hz OBD speed), and never sooner than stale_after_s
    stale_after_s: float = 0.2
    stale_periods: float = 3.0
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
    # whether the map's grade is used at all (grade-profile fixes, the EKF's theta_m
    # update): "auto" turns it off when the profile's wheel speed cannot resolve the grade
    # (its rate or its step is degraded: can/codec.py input_limits; an OBD-II speed at
    # 2 Hz in 1 km/h steps), so map odometry is velocity integration with an honest sigma
    grade_fixes: str = "auto"
    matching: MatchConfig = field(default_factory=MatchConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {', '.join(ESTIMATOR_KINDS)}")
        if self.backend not in ESTIMATOR_BACKENDS:
            raise ValueError(
                f"backend {self.backend!r} is not one of {', '.join(ESTIMATOR_BACKENDS)}"
            )
        if self.backend == "filterpy" and self.kind != "ekf":
            raise ValueError('backend = "filterpy" is the paper\'s EKF: it needs kind = "ekf"')
        if self.grade_fixes not in GRADE_FIXES:
            raise ValueError(
                f"grade_fixes {self.grade_fixes!r} is not one of {', '.join(GRADE_FIXES)}"
            )
        if self.start not in ESTIMATOR_STARTS:
            raise ValueError(f"start {self.start!r} is not one of {', '.join(ESTIMATOR_STARTS)}")
        if self.start == "global" and self.kind == "dead_reckoning":
            raise ValueError('start = "global" needs a map-aided kind (ekf or map_odometry)')
        if self.start == "global" and self.grade_fixes == "off":
            raise ValueError('start = "global" needs the map\'s grade: grade_fixes "on" or "auto"')
        if self.theta_every < 1 or self.gate_recovery < 1 or self.theta_window < 1:
            raise ValueError("theta_every, gate_recovery and theta_window must be >= 1")
        require_positive(
            self,
            "stale_after_s",
            "stale_periods",
            "max_predict_s",
            "max_bridge_s",
            "lowpass_cutoff_hz",
        )
        require_non_negative(self, "initial_accel_std_mps2", "initial_wheel_std_mps", "moving_mps")
        require_positive(self, "accel_std_floor_mps2", "wheel_std_floor_mps")
