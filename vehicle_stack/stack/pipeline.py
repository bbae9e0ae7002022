"""The control loop: frames in, command frames (and stage messages) out.

One thread of control. Frames are handled in timestamp order and the frame's own
timestamp is the clock (kernel rx time live, log time in replay); the same object runs
live and in replay. Every frame ends up used or rejected with a reason.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable

import can

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.config import Config
from vehicle_stack.control.mpc import TrackingMpc
from vehicle_stack.control.safety import SafetyGate
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.monitor import InputMonitor
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.messages import (
    Acceleration,
    CommandMode,
    Estimate,
    ForceCommand,
    ReferencePosition,
    StackState,
    WheelSpeeds,
)
from vehicle_stack.model.vehicle import G
from vehicle_stack.planning.reference import Preview, References
from vehicle_stack.telemetry.health import LatencyWindow, RateWindow

MEASUREMENT_TOPICS: dict[type, str] = {
    WheelSpeeds: "measurement/wheel_speed",
    Acceleration: "measurement/imu",
    ReferencePosition: "measurement/reference_position",  # evaluation truth
}
LATE_WINDOW_S = 0.05  # frames older than the clock by more than this are rejected
MAX_GAP_S = 1.0  # a timestamp jump past this is counted as a gap
MAX_TIMESTAMP = 1e11  # s: beyond the year 5000 a timestamp is garbage
# this many frames in a row behind the clock are no late frames: the source clock stepped
# (NTP, a logger restart, one bogus stamp far ahead): the clock goes on from there
CLOCK_STEP_FRAMES = 20


class PositionErrors:
    """Errors of an estimator against the reference unit, sampled at its frames: RMSE,
    final and max error kept as running sums (in sample order), the samples themselves
    in ``errors`` (the last ``history`` of them; all when None)."""

    def __init__(self, history: int | None = None) -> None:
        self.errors: deque[float] | list[float] = deque(maxlen=history) if history else []
        self.within_2sigma = 0
        self.with_sigma = 0
        self._n = 0
        self._sum_sq = 0.0
        self._max_abs = 0.0

    def add(self, e: float, var: float = math.nan) -> None:
        self.errors.append(e)
        self._n += 1
        self._sum_sq += e * e
        self._max_abs = max(self._max_abs, abs(e))
        if math.isfinite(var):
            self.with_sigma += 1
            self.within_2sigma += abs(e) <= 2.0 * math.sqrt(max(var, 0.0))

    def summary(self) -> dict[str, float]:
        if not self._n:
            return {}
        out = {
            "rmse_m": math.sqrt(self._sum_sq / self._n),
            "final_error_m": abs(self.errors[-1]),
            "max_error_m": self._max_abs,
        }
        if self.with_sigma:
            out["within_2sigma"] = self.within_2sigma / self.with_sigma
        return out


class Pipeline:
    def __init__(
        self,
        config: Config,
        codec: Codec,
        grade_map: GradeMap | None,
        references: References | None,
        publish: Callable[[str, object], None] | None = None,
        history: int | None = None,
    ) -> None:
        """``history``: keep the last this many commands, solve times and reference
        errors (a live run of days); None keeps all (a replay's metrics need them)."""
        self.config = config
        self.codec = codec
        self.references = references
        self.publish = publish
        self.rx = RxChecks()
        self.estimator = Estimator(
            config.estimator,
            grade_map,
            imu_rate_hz=codec.rate_hz(codec.profile.acceleration.message, 100.0),
            wheel_rate_hz=codec.rate_hz(codec.profile.wheel_speeds.message, 50.0),
        )
        mpc = config.mpc
        self.mpc = TrackingMpc(
            config.vehicle, mpc.horizon, mpc.ts_s, mpc.gamma, mpc.terminal_weight, mpc.slack_weight
        )
        self.safety = SafetyGate(config.vehicle, config.safety, mpc.ts_s)
        self.t0_us: int | None = None
        self.clock = -math.inf
        self.next_control: float | None = None
        self.next_status: float | None = None
        self.last_wheel_t = -math.inf
        self.frames = 0
        self.used = 0
        self.rejected: Counter[str] = Counter()
        self.gaps = 0
        self.commands: deque[ForceCommand] | list[ForceCommand] = (
            deque(maxlen=history) if history else []
        )
        self.n_commands = 0  # all of them, also those no longer kept
        self.solve_ns: deque[int] | list[int] = deque(maxlen=history) if history else []
        self.solver_failures = 0
        self.dr_errors = PositionErrors(history)
        self.ekf_errors = PositionErrors(history)
        # health (1 Hz): frames used per message, latency and solve-time windows; the live
        # loop fills loop_latency (rx timestamp to the command handed to the bus) and
        # bus_health (the bus's state), replay leaves them empty
        self.used_by_message: Counter[str] = Counter()
        self.loop_latency = LatencyWindow()
        self.compute_latency = LatencyWindow()
        self.solve_window = LatencyWindow()
        self.bus_health: Callable[[], dict[str, object]] | None = None
        self._rates = RateWindow()
        self.monitor = InputMonitor(config.monitor)
        self._theta_delay_s = self.estimator.meter.delay_s  # fixed by the filter design
        self.clock_steps = 0
        # frames in a row off the clock: (offset of the last, ahead?, count)
        self._off: tuple[float, bool, int] | None = None
        self._last_back_us: int | None = None  # the last step back of the time base
        self._cmd_counter = 0
        self._status_counter = 0
        self._cmd = codec.profile.command
        self._status = codec.profile.status

    # -- clock ---------------------------------------------------------------------------
    def _time(self, timestamp: float) -> float:
        """Seconds since the first frame, via whole microseconds so that every log format
        (absolute or relative stamps) gives the same clock."""
        us = round(timestamp * 1e6)
        if self.t0_us is None:
            self.t0_us = us
        return (us - self.t0_us) * 1e-6

    def _abs_time(self, t: float) -> float:
        return ((self.t0_us or 0) + round(t * 1e6)) * 1e-6

    def clock_log_time(self) -> float | None:
        """The clock in the frames' own time base (None before the first used frame)."""
        return self._abs_time(self.clock) if self.clock > -math.inf else None

    # -- frames --------------------------------------------------------------------------
    def process(self, frame: can.Message) -> list[can.Message]:
        """Handle one received frame; returns the frames to send (commands, status)."""
        start = time.perf_counter_ns()
        n_commands = self.n_commands
        out = self._process(frame)
        if self.n_commands != n_commands:
            self.compute_latency.add((time.perf_counter_ns() - start) / 1e3)
        return out

    def _process(self, frame: can.Message) -> list[can.Message]:
        self.frames += 1
        ts = frame.timestamp
        if not isinstance(ts, float | int) or not abs(ts) <= MAX_TIMESTAMP:  # NaN: False
            self.rejected["bad_timestamp"] += 1
            return []
        t = self._time(float(ts))
        if self.clock > -math.inf and not (
            self.clock - LATE_WINDOW_S <= t <= self.clock + MAX_GAP_S
        ):
            return self._off_clock(t)
        self._off = None
        self.monitor.frame_time(t, self.clock)
        try:
            rx = self.codec.lookup(frame)
            values = self.codec.decode(rx, frame.data)
            self.rx.check_counter(rx, values)
            measurements = self.codec.measurements(rx, t, values)
        except Rejected as r:
            self.rejected[r.reason] += 1
            self.monitor.rejected(r.reason, self.clock)
            return self._tick(self.clock) if self.clock > -math.inf else []
        self.clock = max(self.clock, t)  # only a frame that passed its checks moves it
        self.used += 1
        self.used_by_message[rx.name] += 1
        self.rx.received(rx, t)
        publish = self.publish
        for m in measurements:
            if publish is not None:
                publish(MEASUREMENT_TOPICS[type(m)], m)
            if isinstance(m, WheelSpeeds):
                traction = self.safety.u_prev >= 0.0
                v_m = self.monitor.wheels(m.t, m.fl, m.fr, m.rl, m.rr, traction)
                self.estimator.on_wheel_speed(m.t, v_m)
                self.last_wheel_t = max(self.last_wheel_t, m.t)
                self._inclination_residual(m.t)
            elif isinstance(m, Acceleration):
                if self.monitor.accel(m.t, m.a_sensor):  # stuck or spike: withheld
                    self.estimator.on_accel(m.t, m.a_sensor)
            elif isinstance(m, ReferencePosition):
                self._on_reference(m)
        return self._tick(self.clock)

    def _off_clock(self, t: float) -> list[can.Message]:
        """A frame older than the clock (beyond LATE_WINDOW_S) or a jump ahead of it
        (beyond MAX_GAP_S): rejected, and the clock is left alone, so that one bogus stamp
        (or a few re-sent old frames) cannot move it. CLOCK_STEP_FRAMES such frames in a
        row, at offsets within MAX_GAP_S of each other, are a step of the source clock:
        - behind: it stepped back (NTP, a logger restart): the time base is moved so that
          those frames continue from the clock (time did go on);
        - ahead: the source was silent (a logger paused) or its clock stepped forward: the
          clock jumps there (a gap, counted; the estimator bridges it with its
          uncertainty growing), unless the jump undoes the last step back (then the old
          time base is restored, no gap)."""
        ahead = t > self.clock
        reason = "timestamp_ahead" if ahead else "timestamp_backwards"
        self.rejected[reason] += 1
        self.monitor.rejected(reason, self.clock)
        offset = t - self.clock
        if self._off is None or abs(offset - self._off[0]) > MAX_GAP_S or self._off[1] != ahead:
            self._off = (offset, ahead, 1)
            return []
        n = self._off[2] + 1
        self._off = (offset, ahead, n)
        if n < CLOCK_STEP_FRAMES:
            return []
        self._off = None
        self.clock_steps += 1
        self.monitor.clock_step(self.clock)
        assert self.t0_us is not None
        shift = round(offset * 1e6)  # this frame's time becomes the clock
        if not ahead:
            self.t0_us += shift
            self._last_back_us = shift
            return []
        if self._last_back_us is not None and abs(shift + self._last_back_us) <= MAX_GAP_S * 1e6:
            self.t0_us += shift  # the old time base is back: undo that step
            self._last_back_us = None
            return []
        self.gaps += 1
        self.clock = t
        return self._tick(self.clock)

    def _inclination_residual(self, t: float) -> None:
        """a_sensor - dv/dt against the map's g p(s) at the estimate, for the monitor's
        bias check (paper Eq. 3: theta_m lags the road by the meter's delay)."""
        est = self.estimator
        theta, gm = est.meter.theta, est.grade_map
        if theta is None or gm is None:
            self.monitor.residuals_reset()
            return
        e = est.estimate(t)
        s = e.s_m - e.v_mps * self._theta_delay_s
        if gm.contains(s):
            self.monitor.inclination_residual(t, G * (math.sin(theta) - float(gm.grade_at(s))))

    def poll(self, timestamp: float) -> list[can.Message]:
        """Run the control ticks due at ``timestamp`` when no frame arrives (live mode)."""
        if self.t0_us is None:
            return []
        t = self._time(timestamp)
        if t <= self.clock:
            return []
        self.clock = t
        return self._tick(t)

    def _on_reference(self, m: ReferencePosition) -> None:
        """Evaluation only: the reference never reaches the estimator."""
        est = self.estimator
        if not m.valid or est.dead_reckoning.t is None:
            return
        self.dr_errors.add(est.dead_reckoning.position_at(m.t) - m.s_m)
        if est.map_aided:
            e = est.estimate(m.t)
            self.ekf_errors.add(e.s_m - m.s_m, e.p_ss)

    # -- control -------------------------------------------------------------------------
    def _tick(self, t: float) -> list[can.Message]:
        out: list[can.Message] = []
        ts = self.config.mpc.ts_s
        # Control starts once the estimator has its first wheel speed.
        if self.references is not None and self._cmd is not None and self.last_wheel_t > -math.inf:
            if self.next_control is None:
                self.next_control = t
            if t >= self.next_control:
                out.append(self._control(t))
                self.next_control += ts
                if self.next_control <= t:  # fell behind (gap): resynchronize
                    self.next_control = t + ts
        if self._status is not None:
            if self.next_status is None:
                self.next_status = t
            if t >= self.next_status:
                out.append(self._status_frame(t))
                self.next_status = max(self.next_status + self.config.status_period_s, t)
        return out

    def _control(self, t: float) -> can.Message:
        assert self.references is not None and self._cmd is not None
        cfg = self.config.mpc
        est = self.estimator.estimate(t)
        s, v = est.s_m, est.v_mps
        preview = self.references.preview(s, v, cfg.horizon, cfg.ts_s, cfg.min_preview_speed_mps)
        start = time.perf_counter_ns()
        result = self.mpc.solve(v, preview.v_ref, preview.grade, preview.v_min, preview.v_max)
        self.solve_ns.append(time.perf_counter_ns() - start)
        self.solve_window.add(self.solve_ns[-1] / 1e3)
        if not result.solved:
            self.solver_failures += 1
        age = t - self.last_wheel_t
        u, mode = self.safety.apply(t, cfg.ts_s, result.u_n if result.solved else None, age)
        v_ref = float(self.references.v_ref_at(s))
        cmd = ForceCommand(t, u, mode, v, v_ref, result.u_n, self.solve_ns[-1] / 1e3, result.status)
        self.commands.append(cmd)
        self.n_commands += 1
        if self.publish is not None:
            self._publish_control(est, s, v_ref, preview, cmd)
        return self._command_frame(t, u, mode, v_ref)

    def _command_frame(self, t: float, u: float, mode: CommandMode, v_ref: float) -> can.Message:
        assert self._cmd is not None
        values = {self._cmd.force: u, self._cmd.mode: int(mode)}
        if self._cmd.v_ref is not None:
            values[self._cmd.v_ref] = v_ref
        self._cmd_counter += 1
        return self.codec.frame(self._cmd.message, values, self._cmd_counter - 1, self._abs_time(t))

    def safe_stop(self, timestamp: float) -> list[can.Message]:
        """The last command before the stack stops: no traction, braking kept (SAFE_COAST)."""
        if self._cmd is None or self.t0_us is None or not self.commands:
            return []
        t = max(self._time(timestamp), self.clock)
        u = min(self.safety.u_prev, 0.0)
        self.safety.u_prev = u
        last = self.commands[-1]
        cmd = ForceCommand(t, u, CommandMode.SAFE_COAST, last.v_mps, last.v_ref_mps, u, 0.0, "stop")
        self.commands.append(cmd)
        self.n_commands += 1
        if self.publish is not None:  # the recording ends with the stop too
            self._publish_command(cmd)
        return [self._command_frame(t, u, CommandMode.SAFE_COAST, last.v_ref_mps)]

    def _publish_control(
        self, est: Estimate, s: float, v_ref: float, preview: Preview, cmd: ForceCommand
    ) -> None:
        """Stage messages of one control tick (converted to JSON off the control thread)."""
        assert self.publish is not None
        e = self.estimator
        dr = e.dead_reckoning
        fix = e.last_fix
        self.publish(
            "estimate",
            {
                "message": est,
                "sigma_s_m": math.sqrt(est.p_ss) if est.p_ss >= 0.0 else math.nan,
                "s_dead_reckoning_m": dr.position_at(est.t) if dr.t is not None else math.nan,
                "innovations": {"speed": e.last_v_innovation, "theta": e.last_theta_innovation},
                "last_fix_shift_m": fix.shift_m if fix is not None else math.nan,
            },
        )
        self.publish(
            "reference",
            {
                "t": est.t,
                "s_m": s,
                "v_ref_mps": v_ref,
                "grade": float(preview.grade[0]),
                "v_min_mps": float(preview.v_min[0]),
                "v_max_mps": float(preview.v_max[0]),
                "horizon": {
                    "v_ref_mps": preview.v_ref,
                    "grade": preview.grade,
                    "v_min_mps": preview.v_min,
                    "v_max_mps": preview.v_max,
                },
            },
        )
        self._publish_command(cmd)

    def _publish_command(self, cmd: ForceCommand) -> None:
        assert self.publish is not None
        vp = self.config.vehicle
        self.publish(
            "command", {"message": cmd, "force_min_n": vp.u_min_n, "force_max_n": vp.u_max_n}
        )

    def stack_state(self) -> StackState:
        if self.t0_us is None:
            return StackState.INIT
        if self.commands and self.commands[-1].mode != CommandMode.TRACKING:
            return StackState.DEGRADED
        if self.monitor.active(self.clock):
            return StackState.DEGRADED
        return StackState.RUNNING

    def _status_frame(self, t: float) -> can.Message:
        assert self._status is not None
        st = self._status
        values = {
            st.state: int(self.stack_state()),
            st.estimator_mode: int(self.estimator.mode(t)),
            st.faults: self.monitor.flags(t),
            st.s_est: max(self.estimator.estimate(t).s_m, 0.0),
        }
        self._status_counter += 1
        if self.publish is not None:
            self.publish("health", self.health(t))
        return self.codec.frame(st.message, values, self._status_counter - 1, self._abs_time(t))

    def health(self, t: float) -> dict[str, object]:
        """The health message (topic ``health``): counts since the start, rates, latency and
        solve-time percentiles over the period since the previous one."""
        est = self.estimator.estimate(t)
        last = self.commands[-1] if self.commands else None
        return {
            "t": t,
            "state": self.stack_state(),
            "estimator_mode": est.mode,
            "frames": self.frames,
            "frames_used": self.used,
            "frames_rejected": dict(self.rejected),
            "input_rate_hz": self._rates.rates(self.used_by_message, t),
            "counter_gaps": dict(self.rx.counter_gaps),
            "estimate": {
                "s_m": est.s_m,
                "v_mps": est.v_mps,
                "p_ss": est.p_ss,
                "p_sv": est.p_sv,
                "p_vv": est.p_vv,
                "sigma_s_m": math.sqrt(est.p_ss) if est.p_ss >= 0.0 else math.nan,
            },
            "command_mode": last.mode if last is not None else None,
            "solver_status": last.solver_status if last is not None else None,
            "solver_failures": self.solver_failures,
            "solve": self.solve_window.take(),
            "compute_latency": self.compute_latency.take(),
            "loop_latency": self.loop_latency.take(),
            "bus": self.bus_health() if self.bus_health is not None else None,
            "timestamp_gaps": self.gaps,
            "faults": self.monitor.active(t),
            "fault_events": dict(self.monitor.events),
            "clock_steps": self.clock_steps,
        }
