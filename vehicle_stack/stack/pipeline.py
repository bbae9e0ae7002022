"""The control loop: frames in, command frames (and stage messages) out.

One thread of control. Frames are handled in timestamp order and the frame's own
timestamp is the clock (kernel rx time live, log time in replay: ``stack/clock.py``); the
same object runs live, in replay and in the closed loop, built by ``stack/build.py``.
Every frame ends up used or rejected with a reason. The evaluation against the reference
unit is ``stack/evaluation.py``, the health message ``telemetry/health.py``.
"""

from __future__ import annotations

import dataclasses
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
    GnssFix,
    ReferencePosition,
    StackState,
    WheelSpeeds,
)
from vehicle_stack.model.vehicle import G
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.clock import FrameClock, Step, Verdict
from vehicle_stack.stack.evaluation import PositionErrors, Reference, add_reference
from vehicle_stack.telemetry.health import (
    MEASUREMENT_TOPICS,
    HealthWindows,
    command_message,
    estimate_message,
    reference_message,
)

# the position the controller is given at t: the estimator's (``Estimator.estimate``), or
# an experiment's stand-in for it (the closed loop's truth, dead reckoning, an offset)
PositionSource = Callable[[Estimator, float], Estimate]


class Pipeline:
    def __init__(
        self,
        config: Config,
        codec: Codec,
        grade_map: GradeMap | None,
        references: References | None,
        publish: Callable[[str, object], None] | None = None,
        history: int | None = None,
        position_source: PositionSource | None = None,
        bus_health: Callable[[], dict[str, object]] | None = None,
        reference: Reference | None = None,
    ) -> None:
        """``history``: keep the last this many commands, solve times and reference
        errors (a live run of days); None keeps all (a replay's metrics need them).
        ``position_source``: the controller's position (only that: the status frames,
        health and evaluation keep the estimator's). ``bus_health``: the bus block of
        the health message (live). ``reference``: the position reference of
        ``--reference`` (``stack/evaluation.py``; None: the profile's reference unit as it
        comes)."""
        self.config = config
        self.codec = codec
        self.references = references
        self.publish = publish
        self._position = position_source or Estimator.estimate
        self.rx = RxChecks()
        self.grade_map = grade_map
        self.reference = reference
        self.estimator = self._new_estimator(config.estimator.s0_m)
        mpc = config.mpc
        self.mpc = TrackingMpc(
            config.vehicle, mpc.horizon, mpc.ts_s, mpc.gamma, mpc.terminal_weight, mpc.slack_weight
        )
        self.safety = SafetyGate(config.vehicle, config.safety, mpc.ts_s)
        self.monitor = InputMonitor(config.monitor)
        self.frame_clock = FrameClock()
        self.health_windows = HealthWindows(bus_health)
        self.next_control: float | None = None
        self.next_status: float | None = None
        self.last_wheel_t = -math.inf
        self.frames = 0
        self.used = 0
        self.rejected: Counter[str] = Counter()
        self.commands: deque[ForceCommand] | list[ForceCommand] = (
            deque(maxlen=history) if history else []
        )
        self.n_commands = 0  # all of them, also those no longer kept
        self.status_frames = 0
        self.solve_ns: deque[int] | list[int] = deque(maxlen=history) if history else []
        self.solver_failures = 0
        self.dr_errors = PositionErrors(history)
        self.ekf_errors = PositionErrors(history)
        self._cmd = codec.profile.command
        self._status = codec.profile.status

    def _new_estimator(self, s0_m: float) -> Estimator:
        """The estimator, starting at s0_m (the config's, or a reference's first fix)."""
        codec = self.codec
        return Estimator(
            dataclasses.replace(self.config.estimator, s0_m=s0_m),
            self.grade_map,
            imu_rate_hz=codec.rate_hz(codec.profile.acceleration.message, 100.0),
            wheel_rate_hz=codec.rate_hz(codec.profile.wheel_speeds.message, 50.0),
        )

    @property
    def clock(self) -> float:
        """The stack's time: s since the first frame (-inf before the first used one)."""
        return self.frame_clock.now

    # -- frames --------------------------------------------------------------------------
    def process(self, frame: can.Message) -> list[can.Message]:
        """Handle one received frame; returns the frames to send (commands, status)."""
        start = time.perf_counter_ns()
        n_commands = self.n_commands
        out = self._process(frame)
        if self.n_commands != n_commands:
            self.health_windows.compute_latency.add((time.perf_counter_ns() - start) / 1e3)
        return out

    def _process(self, frame: can.Message) -> list[can.Message]:
        self.frames += 1
        clock = self.clock
        decision = self.frame_clock.frame(frame.timestamp)
        if decision.verdict is not Verdict.ON_CLOCK:
            self.rejected[decision.verdict.value] += 1
            if decision.verdict is Verdict.BAD_TIMESTAMP:
                return []
            self.monitor.rejected(decision.verdict.value, clock)
            if decision.step is not Step.NONE:  # a step of the source clock
                self.monitor.clock_step(clock)
            return self._tick(self.clock) if decision.step is Step.JUMP else []
        t = decision.t
        self.monitor.frame_time(t, clock)
        try:
            rx = self.codec.lookup(frame)
            values = self.codec.decode(rx, frame.data)
            self.rx.check_counter(rx, values)
            measurements = self.codec.measurements(rx, t, values)
        except Rejected as r:
            self.rejected[r.reason] += 1
            self.monitor.rejected(r.reason, clock)
            return self._tick(clock) if clock > -math.inf else []
        self.frame_clock.advance(t)  # only a frame that passed its checks moves it
        self.used += 1
        self.health_windows.used_by_message[rx.name] += 1
        self.rx.received(rx, t)
        publish = self.publish
        for m in measurements:
            topic = MEASUREMENT_TOPICS.get(type(m))  # a GNSS fix is not published
            if publish is not None and topic is not None:
                publish(topic, m)
            if isinstance(m, WheelSpeeds):
                traction = self.safety.u_prev >= 0.0
                v_m = self.monitor.wheels(m.t, m.fl, m.fr, m.rl, m.rr, traction)
                self.estimator.on_wheel_speed(m.t, v_m)
                self.last_wheel_t = max(self.last_wheel_t, m.t)
                self._inclination_residual(m.t)
            elif isinstance(m, Acceleration):
                if self.monitor.accel(m.t, m.a_sensor):  # stuck or spike: withheld
                    self.estimator.on_accel(m.t, m.a_sensor)
            elif isinstance(m, ReferencePosition) and self.reference is None:
                add_reference(self.estimator, m, self.dr_errors, self.ekf_errors)
            elif isinstance(m, ReferencePosition | GnssFix) and self.reference is not None:
                self.reference.push(m)
        if self.reference is not None:
            self._evaluate_reference(self.reference)
        return self._tick(self.clock)

    def _evaluate_reference(self, reference: Reference) -> None:
        """The reference's fixes the clock has reached: the first (re)starts the
        estimator there (``Reference.starts_at``), the others are evaluated."""
        for m in reference.due(self.frame_clock):
            if reference.starts_at(m):
                self.estimator = self._new_estimator(m.s_m)
            else:
                add_reference(self.estimator, m, self.dr_errors, self.ekf_errors)

    def _inclination_residual(self, t: float) -> None:
        """a_sensor - dv/dt against the map's g p(s) at the estimate, for the monitor's
        bias check (paper Eq. 3: theta_m lags the road by the meter's delay)."""
        est = self.estimator
        theta, gm = est.meter.theta, est.grade_map
        if theta is None or gm is None:
            self.monitor.residuals_reset()
            return
        e = est.estimate(t)
        s = e.s_m - e.v_mps * est.meter.delay_s
        if gm.contains(s):
            self.monitor.inclination_residual(t, G * (math.sin(theta) - float(gm.grade_at(s))))

    def poll(self, timestamp: float) -> list[can.Message]:
        """Run the control ticks due at ``timestamp`` when no frame arrives (live mode)."""
        t = self.frame_clock.poll(timestamp)
        return [] if t is None else self._tick(t)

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
        est = self._position(self.estimator, t)
        s, v = est.s_m, est.v_mps
        preview = self.references.preview(s, v, cfg.horizon, cfg.ts_s, cfg.min_preview_speed_mps)
        start = time.perf_counter_ns()
        result = self.mpc.solve(v, preview.v_ref, preview.grade, preview.v_min, preview.v_max)
        self.solve_ns.append(time.perf_counter_ns() - start)
        self.health_windows.solve.add(self.solve_ns[-1] / 1e3)
        if not result.solved:
            self.solver_failures += 1
        age = t - self.last_wheel_t
        u, mode = self.safety.apply(t, cfg.ts_s, result.u_n if result.solved else None, age)
        v_ref = float(self.references.v_ref_at(s))
        cmd = ForceCommand(t, u, mode, v, v_ref, result.u_n, self.solve_ns[-1] / 1e3, result.status)
        self.commands.append(cmd)
        self.n_commands += 1
        if self.publish is not None:  # stage messages (to JSON off the control thread)
            self.publish("estimate", estimate_message(est, self.estimator))
            self.publish("reference", reference_message(est.t, s, v_ref, preview))
            self.publish("command", command_message(cmd, self.config.vehicle))
        return self._command_frame(t, u, mode, v_ref)

    def _command_frame(self, t: float, u: float, mode: CommandMode, v_ref: float) -> can.Message:
        assert self._cmd is not None
        values = {self._cmd.force: u, self._cmd.mode: int(mode)}
        if self._cmd.v_ref is not None:
            values[self._cmd.v_ref] = v_ref
        counter = self.n_commands - 1  # the rolling counter of the command frames
        return self.codec.frame(self._cmd.message, values, counter, self.frame_clock.log_time(t))

    def safe_stop(self, timestamp: float) -> list[can.Message]:
        """The last command before the stack stops: no traction, braking kept (SAFE_COAST)."""
        if self._cmd is None or self.frame_clock.t0_us is None or not self.commands:
            return []
        t = max(self.frame_clock.seconds(timestamp), self.clock)
        u = min(self.safety.u_prev, 0.0)
        self.safety.u_prev = u
        last = self.commands[-1]
        cmd = ForceCommand(t, u, CommandMode.SAFE_COAST, last.v_mps, last.v_ref_mps, u, 0.0, "stop")
        self.commands.append(cmd)
        self.n_commands += 1
        if self.publish is not None:  # the recording ends with the stop too
            self.publish("command", command_message(cmd, self.config.vehicle))
        return [self._command_frame(t, u, CommandMode.SAFE_COAST, last.v_ref_mps)]

    def stack_state(self) -> StackState:
        if self.frame_clock.t0_us is None:
            return StackState.INIT
        fallback = bool(self.commands) and self.commands[-1].mode != CommandMode.TRACKING
        if fallback or self.monitor.active(self.clock):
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
        self.status_frames += 1
        if self.publish is not None:
            self.publish("health", self.health(t))
        counter = self.status_frames - 1
        return self.codec.frame(st.message, values, counter, self.frame_clock.log_time(t))

    def health(self, t: float) -> dict[str, object]:
        """The health message (topic ``health``) at t."""
        return self.health_windows.message(
            t,
            self.stack_state(),
            self.estimator.estimate(t),
            self.commands[-1] if self.commands else None,
            frames=self.frames,
            used=self.used,
            rejected=self.rejected,
            counter_gaps=self.rx.counter_gaps,
            solver_failures=self.solver_failures,
            gaps=self.frame_clock.gaps,
            faults=self.monitor.active(t),
            fault_events=self.monitor.events,
            clock_steps=self.frame_clock.steps,
        )
