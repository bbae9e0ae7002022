"""Timing around the map-aided filter: which sample predicts, which updates, what is stale.

The filter is the paper's EKF or map odometry, driven through one interface
(map_filter.MapFilter). The IMU drives the EKF's prediction (each reading is the mean
acceleration over the period that just ended); wheel speeds update v_m at their rate and,
through the inclination meter, theta_m every ``theta_every`` samples; map odometry is
driven by the wheel distance instead. Velocity integration runs beside it on the same
wheel speeds. Stale wheel speeds leave the filter predicting only (flagged); a stale IMU
makes the prediction assume constant speed with a larger process noise (flagged).
Non-finite samples are refused and counted. With ``start = "global"`` no position is
known: the profile matcher's whole-map search locates the vehicle first (``degraded``
says ``locating`` until then). ``degraded(t)`` lists what the estimate is missing.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from vehicle_stack.estimation.dead_reckoning import DeadReckoning
from vehicle_stack.estimation.ekf import FilterpyEKF, GradeMapEKF
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.estimation.map_filter import Innovation, MapFilter
from vehicle_stack.estimation.map_matching import Fix, GradeProfileMatcher
from vehicle_stack.estimation.noise import WhiteNoiseMonitor
from vehicle_stack.estimation.odometry_filter import OdometryFilter
from vehicle_stack.estimation.preprocessing import InclinationMeter
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.messages import Estimate, EstimatorMode
from vehicle_stack.model.vehicle import G


@dataclass
class Estimator:
    config: EstimatorConfig
    grade_map: GradeMap | None
    imu_rate_hz: float
    wheel_rate_hz: float
    dead_reckoning: DeadReckoning = field(init=False)
    filter: MapFilter | None = field(init=False)  # the EKF or map odometry (None: neither)
    meter: InclinationMeter = field(init=False)
    t: float | None = None  # time the filter was propagated to
    t_imu: float = -math.inf
    t_wheel: float = -math.inf
    a_last: float | None = None
    wheel_samples: int = 0
    gated: Counter[str] = field(default_factory=Counter)
    updates: Counter[str] = field(default_factory=Counter)
    last_v_innovation: Innovation | None = None
    last_theta_innovation: Innovation | None = None
    left_map: int = 0
    gate_recoveries: int = 0
    matcher: GradeProfileMatcher | None = field(default=None, init=False)
    last_fix: Fix | None = None
    located: bool = field(default=True, init=False)  # False: start = "global", not found yet
    rejected: Counter[str] = field(default_factory=Counter)  # inputs refused (non-finite)
    accel_noise: WhiteNoiseMonitor = field(init=False)
    wheel_noise: WhiteNoiseMonitor = field(init=False)

    def __post_init__(self) -> None:
        cfg = self.config
        self.dead_reckoning = DeadReckoning(s_m=cfg.s0_m)
        self.filter = None
        if self.grade_map is not None and cfg.kind == "ekf":
            ekf = FilterpyEKF if cfg.backend == "filterpy" else GradeMapEKF
            self.filter = ekf(
                self.grade_map,
                cfg.noise,
                cfg.s0_m,
                estimate_bias=cfg.estimate_bias,
                estimate_scale=cfg.estimate_scale,
                estimate_grade_error=cfg.estimate_grade_error,
            )
        if self.grade_map is not None and cfg.kind == "map_odometry":
            self.filter = OdometryFilter(cfg.odometry, cfg.s0_m)
        # map odometry has nothing but the matcher's fixes to correct it; without the map's
        # grade (grade_fixes "off"), nothing at all: velocity integration with its sigma
        self._uses_grade = cfg.grade_fixes != "off"
        uses_fixes = self._uses_grade and (cfg.map_matching or cfg.kind == "map_odometry")
        if self.grade_map is not None and self.filter is not None and uses_fixes:
            self.matcher = GradeProfileMatcher(self.grade_map, cfg.matching)
            if cfg.start == "known":
                self.matcher.start_at(cfg.s0_m)  # the odometer reads s0_m at the start
        self.meter = InclinationMeter(cfg.lowpass_cutoff_hz, self.imu_rate_hz, self.wheel_rate_hz)
        self.accel_noise = WhiteNoiseMonitor(cfg.initial_accel_std_mps2, cfg.accel_std_floor_mps2)
        self.wheel_noise = WhiteNoiseMonitor(cfg.initial_wheel_std_mps, cfg.wheel_std_floor_mps)
        # staleness follows each input's own rate (a 2 Hz OBD speed is not stale at 0.5 s)
        self._imu_stale_s = max(cfg.stale_after_s, cfg.stale_periods / self.imu_rate_hz)
        self._wheel_stale_s = max(cfg.stale_after_s, cfg.stale_periods / self.wheel_rate_hz)
        self._theta_period_s = cfg.theta_every / self.wheel_rate_hz
        self._theta_var = cfg.noise.grade_std**2  # per-sample theta variance (matched)
        self._theta_samples = 0
        self._speed_rejections = 0
        self._fix_rejections = 0
        self.located = cfg.start == "known" or not self.map_aided
        self._candidate_offset_m: float | None = None  # first global match, to be confirmed
        self._started = False  # the filter predicts from the first wheel speed on
        self._last_fix_odo = -math.inf  # odometer at the last fix taken (fix correlation)

    def _bias_correction(self, t: float) -> float:
        """The paper's calibrated bias b(t) = b0 + b1 t (only without the bias state)."""
        if self.config.estimate_bias:
            return 0.0
        b0, b1 = self.config.bias_calibration
        return b0 + b1 * t

    def _predict_to(self, t: float, a_sensor: float | None) -> None:
        """Propagate the filter to t (a_sensor None: no accelerometer reading); a gap
        longer than max_predict_s is bridged without one (MapFilter.propagate)."""
        filt = self.filter
        if filt is None or self.t is None or not self._started:
            self.t = t if self.t is None else max(self.t, t)
            return
        dt = t - self.t
        if dt <= 0.0:
            return
        cfg = self.config
        filt.propagate(
            dt, a_sensor, self.accel_noise.std, cfg.no_imu_accel_std_mps2, cfg.max_predict_s
        )
        self.t = t

    def imu_stale(self, t: float) -> bool:
        return t - self.t_imu > self._imu_stale_s

    def wheels_stale(self, t: float) -> bool:
        return t - self.t_wheel > self._wheel_stale_s

    def on_accel(self, t: float, a_sensor: float) -> None:
        if not (math.isfinite(t) and math.isfinite(a_sensor)):
            self.rejected["non_finite_accel"] += 1
            return
        a = a_sensor - self._bias_correction(t)
        if self.imu_stale(t):
            self.meter.reset()
            self.accel_noise.break_sequence()
        self.accel_noise.add(a)
        self._predict_to(t, a)
        self.meter.accel(a)
        self.a_last = a
        self.t_imu = max(self.t_imu, t)

    def on_wheel_speed(self, t: float, v_m: float) -> None:
        if not (math.isfinite(t) and math.isfinite(v_m)):
            self.rejected["non_finite_wheel_speed"] += 1
            return
        if self.wheels_stale(t):
            self.meter.reset()
        if v_m > self.config.moving_mps:
            self.wheel_noise.add(v_m)
        else:
            self.wheel_noise.break_sequence()
        dr = self.dead_reckoning
        if dr.t is not None and t - dr.t > self.config.max_bridge_s:
            dr.t = None  # do not integrate across a long gap in the wheel speeds
        s_before, t_before, v_before = dr.s_m, dr.t, dr.v_mps
        dr.update(t, v_m)
        self.t_wheel = max(self.t_wheel, t)
        self.wheel_samples += 1
        filt = self.filter
        if filt is None:
            return
        if t_before is not None and t > t_before:
            std = self.wheel_noise.std
            gap = t - t_before
            if gap > self._wheel_stale_s:
                # bridged by the trapezoid: its mean speed is off by up to |dv| / 2 and,
                # with an unknown acceleration of no_imu_accel_std in the gap, by about
                # that times gap / 2 more (each uniform)
                a_std = self.config.no_imu_accel_std_mps2
                uniform = 2.0 * math.sqrt(3.0)  # std of a uniform error of half-width x
                std = math.hypot(std, (v_m - v_before) / uniform, a_std * gap / uniform)
            filt.drive(dr.s_m - s_before, std, t - t_before)
        if not self._started:  # first wheel speed: start the filter at its speed
            filt.start(v_m)
            self.t = t
            self._started = True
        self._predict_to(t, None if self.imu_stale(t) else self.a_last)
        force = self._speed_rejections >= self.config.gate_recovery
        inn = filt.update_speed(v_m, self.wheel_noise.std, force)
        if inn is not None:
            self.last_v_innovation = inn
            self._speed_rejections = 0 if inn.accepted and not force else self._speed_rejections + 1
            if force:
                self._speed_rejections = 0
                self.gate_recoveries += 1
            self._count("wheel_speed", inn)
        self.meter.speed(t, v_m)
        theta = self.meter.theta
        if theta is None or not self._theta_due(t, filt.x[0]):
            return
        self._match(theta, v_m, self.meter.settled(t))
        if self.config.theta_updates and self._uses_grade and self.located:
            inn = filt.update_theta(theta, self.meter.delay_s, self._theta_std)
            if inn is not None:
                self.last_theta_innovation = inn
                self._count("theta", inn)

    def _theta_due(self, t: float, s: float) -> bool:
        """An inclination sample is taken now (IMU fresh, every theta_every-th wheel
        sample, on the map; leaving the map is counted, not a crash)."""
        if self.imu_stale(t) or self.wheel_samples % self.config.theta_every:
            return False
        if self.located and self.grade_map is not None and not self.grade_map.contains(s):
            self.left_map += 1
            return False
        return True

    def _match(self, theta: float, v_m: float, settled: bool) -> None:
        """Feed the profile matcher; apply its fix as a position update when one is due.

        Fixes are gated like any measurement; after ``gate_recovery_fixes`` rejected in a
        row the next one is taken anyway (the filter, not the map, is then wrong)."""
        filt = self.filter
        if self.matcher is None or filt is None:
            return
        odo = self.dead_reckoning.s_m
        self.matcher.add(odo - v_m * self.meter.delay_s, theta, settled)
        if self.matcher.due() and not self.located:
            self._locate(odo, filt)
        elif self.matcher.due() and self.matcher.growing:
            self._start_fix(odo, filt)
        elif self.matcher.due():
            s_std = math.sqrt(max(filt.P[0, 0], 0.0))
            fix = self.matcher.match(odo, float(filt.x[0]), s_std, filt.eps)
            if fix is not None:
                self.last_fix = fix
                force = self._fix_rejections >= self.config.gate_recovery_fixes
                # windows this far apart share this much of their road and noise
                window = self.config.matching.window_m
                rho = max(0.0, 1.0 - (odo - self._last_fix_odo) / window)
                inn = filt.update_position(fix.shift_m, fix.std_m, force, rho)
                if inn.accepted:  # the correlation is with the last fix taken
                    self._last_fix_odo = odo
                self._fix_rejections = 0 if inn.accepted else self._fix_rejections + 1
                self._count("position_fix", inn)

    def _start_fix(self, odo: float, filt: MapFilter) -> None:
        """A growing window's fix from the known start: [s, eps] jointly (the matcher's
        ``match_from_start``, with the odometry filter's priors)."""
        assert self.matcher is not None
        prior = self.config.odometry
        fix = self.matcher.match_from_start(
            odo, self.config.s0_m, prior.initial_s_std_m, 0.0, prior.initial_eps_std
        )
        if fix is None:
            return
        filt.anchor_scaled(fix.s_m, fix.eps, np.asarray(fix.cov).reshape(2, 2))
        self.updates["start_fix"] += 1
        # the first sliding fix after the handover shares no error with this one: its
        # error state starts at 0 (anchor_scaled), so it must take its whole variance
        self._last_fix_odo = -math.inf

    def _locate(self, odo: float, filt: MapFilter) -> None:
        """Global start: a whole-map match of the inclination window; a position is taken
        once two matches in a row (``every_m`` apart) agree on where the odometer started."""
        assert self.matcher is not None
        fix = self.matcher.match_global(odo, filt.eps)
        if fix is None:
            return
        self.updates["global_match"] += 1
        offset = fix.shift_m - odo / (1.0 + filt.eps)  # the road position of odometer 0
        previous, self._candidate_offset_m = self._candidate_offset_m, offset
        tolerance = max(self.config.matching.every_m * 0.025, 2.0 * fix.std_m)
        if previous is None or abs(offset - previous) > tolerance:
            return
        self.last_fix = fix
        # known only as well as the two matches were checked to agree
        filt.anchor(fix.shift_m, max(fix.std_m, tolerance) ** 2)
        self._last_fix_odo = odo
        self.located = True

    def _theta_std(self, y: float, h_p_h: float) -> float:
        """theta_m noise per update (map_filter.ThetaNoise), from its innovation y of
        variance h_p_h before the noise: covariance matching on the innovations (the map's
        error is not known in advance), never below the sensors' own share."""
        sensor_std = self.meter.noise_std(
            self.accel_noise.std, self.wheel_noise.std, self._theta_period_s
        )
        excess = y * y - h_p_h
        inflation = self.meter.inflation(self._theta_period_s)
        n = min(self._theta_samples + 1, self.config.theta_window)
        sample = min(max(excess / inflation, 0.0), 25.0 * self._theta_var)
        self._theta_var += (sample - self._theta_var) / n
        self._theta_samples += 1
        return math.sqrt(max(self._theta_var * inflation, sensor_std**2))

    def _count(self, name: str, inn: Innovation) -> None:
        self.updates[name] += 1
        if not inn.accepted:
            self.gated[name] += 1

    @property
    def map_aided(self) -> bool:
        """A map-aided estimate (EKF or map odometry) is running beside dead reckoning."""
        return self.filter is not None

    def degraded(self, t: float) -> tuple[str, ...]:
        """What the estimate is missing at t (empty: nothing): stale wheel speeds or IMU
        (the filter predicts only), a global start not located yet, off the map's range."""
        flags = []
        if self.wheels_stale(t):
            flags.append("wheels_stale")
        if self.imu_stale(t):
            flags.append("imu_stale")
        if not self.located:
            flags.append("locating")
        elif self.grade_map is not None and not self.grade_map.contains(self.estimate(t).s_m):
            flags.append("off_map")
        return tuple(flags)

    def mode(self, t: float) -> EstimatorMode:
        if self.filter is None or not self.located:
            return EstimatorMode.DEAD_RECKONING  # the odometer only: no map position yet
        return self.filter.mode(self.wheels_stale(t))

    def estimate(self, t: float) -> Estimate:
        """The state extrapolated to t (no change to the filter)."""
        dr = self.dead_reckoning
        filt = self.filter
        state = None
        if filt is not None:
            state = filt.state_at(t, self.t, dr, self.wheel_noise.std**2)
        if state is None:
            return Estimate(
                t, dr.position_at(t), dr.v_mps, math.nan, math.nan, math.nan, self.mode(t)
            )
        return Estimate(
            t,
            state.s_m,
            state.v_mps,
            self._position_var(state.p_ss),
            state.p_sv,
            state.p_vv,
            self.mode(t),
        )

    def inclination_residual(self, t: float) -> float | None:
        """a_sensor - dv/dt against the map's g p(s) at the estimate (m/s^2), for the input
        monitor's bias check; theta_m lags the road by the meter's delay (paper Eq. 3).
        None without a theta_m yet, a map, or off the map."""
        theta, gm = self.meter.theta, self.grade_map
        if theta is None or gm is None:
            return None
        e = self.estimate(t)
        s = e.s_m - e.v_mps * self.meter.delay_s
        if not gm.contains(s):
            return None
        return G * (math.sin(theta) - float(gm.grade_at(s)))

    def _position_var(self, p_ss: float) -> float:
        """Before a global start has located the vehicle, anywhere on the map."""
        if self.located or self.grade_map is None:
            return p_ss
        return max(p_ss, self.grade_map.length_m**2 / 12.0)
