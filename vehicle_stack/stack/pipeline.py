"""The control loop: frames in, command frames (and stage messages) out.

One thread of control. Frames are handled in timestamp order and the frame's own
timestamp is the clock (kernel rx time live, log time in replay: ``stack/clock.py``); the
same object runs live, in replay and in the closed loop, built by ``stack/build.py``.
Every frame ends up used or rejected with a reason. Three schedules run on the frames'
clock: control (with a route and a command message), the estimate message (its own rate,
from the first wheel speed on, with or without control) and the status frame and health.
The evaluation against the reference unit is ``stack/evaluation.py``, the health message
``telemetry/health.py``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from collections.abc import Callable

import can

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.config import Config
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.map_matching import resolve_grow
from vehicle_stack.estimation.monitor import InputMonitor
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.messages import (
    Acceleration,
    CommandMode,
    Estimate,
    GnssFix,
    ReferencePosition,
    StackState,
    WheelSpeeds,
)
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.clock import FrameClock, Step, Ticker, Verdict
from vehicle_stack.stack.controller import Controller
from vehicle_stack.stack.evaluation import PositionErrors, Reference, add_reference
from vehicle_stack.telemetry.health import MEASUREMENT_TOPICS, HealthWindows, estimate_message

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
        self.control = Controller(config, codec, references, history)
        self.monitor = InputMonitor(config.monitor)
        self.frame_clock = FrameClock()
        self.health_windows = HealthWindows(bus_health)
        self.control_ticks = Ticker(config.mpc.ts_s)
        self.estimate_ticks = Ticker(1.0 / config.estimate_rate_hz)
        self.status_ticks = Ticker(config.status_period_s)
        self.last_wheel_t = -math.inf
        self.frames = 0
        self.used = 0
        self.rejected: Counter[str] = Counter()
        # frames of the profile's messages rejected after the id lookup, by message name
        self.rejected_by_message: Counter[str] = Counter()
        self.status_frames = 0
        self.dr_errors = PositionErrors(history)
        self.ekf_errors = PositionErrors(history)
        self._status = codec.profile.status

    def _new_estimator(self, s0_m: float, at_fix: bool = False) -> Estimator:
        """The estimator, starting at s0_m: the config's, or a reference's first fix
        (``at_fix``: the matcher's ``grow = "auto"`` is then on)."""
        codec = self.codec
        estimator = self.config.estimator
        matching = resolve_grow(estimator.matching, at_fix)
        return Estimator(
            dataclasses.replace(estimator, s0_m=s0_m, matching=matching),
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
        n_commands = self.control.n_commands
        out = self._process(frame)
        if self.control.n_commands != n_commands:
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
            rx, values = self.codec.receive(frame, self.rx)  # lookup, decode, rx checks
            measurements = self.codec.measurements(rx, t, values)
        except Rejected as r:
            self.rejected[r.reason] += 1
            if r.message is not None:
                self.rejected_by_message[r.message] += 1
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
                traction = self.control.safety.u_prev >= 0.0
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
                self.estimator = self._new_estimator(m.s_m, at_fix=True)
            else:
                add_reference(self.estimator, m, self.dr_errors, self.ekf_errors)

    def _inclination_residual(self, t: float) -> None:
        """The monitor's bias check (``Estimator.inclination_residual``); its window starts
        again when the inclination filters restart (no theta_m) or there is no map."""
        est = self.estimator
        if est.meter.theta is None or est.grade_map is None:
            self.monitor.residuals_reset()
        elif (residual := est.inclination_residual(t)) is not None:
            self.monitor.inclination_residual(t, residual)

    def poll(self, timestamp: float) -> list[can.Message]:
        """Run the control ticks due at ``timestamp`` when no frame arrives (live mode)."""
        t = self.frame_clock.poll(timestamp)
        return [] if t is None else self._tick(t)

    # -- control -------------------------------------------------------------------------
    def _tick(self, t: float) -> list[can.Message]:
        out: list[can.Message] = []
        started = self.last_wheel_t > -math.inf  # the estimator has its first wheel speed
        # Control runs only where it can: with a route and the profile's command message.
        if started and self.control.runs and self.control_ticks.due(t):
            est = self._position(self.estimator, t)
            log_time = self.frame_clock.log_time(t)
            out.append(self.control.step(t, est, t - self.last_wheel_t, log_time, self.publish))
            self.health_windows.solve.add(self.control.commands[-1].solve_us)
        # the estimate, with or without control
        if started and self.publish is not None and self.estimate_ticks.due(t):
            self.publish("estimate", estimate_message(self.estimator.estimate(t), self.estimator))
        if self.status_ticks.due(t):  # the status frame (if the profile has one) and health
            if self._status is not None:
                out.append(self._status_frame(t))
            if self.publish is not None:
                self.publish("health", self.health(t))
        return out

    def safe_stop(self, timestamp: float) -> list[can.Message]:
        """The last command before the stack stops (``Controller.stop``)."""
        if self.frame_clock.t0_us is None:
            return []
        t = max(self.frame_clock.seconds(timestamp), self.clock)
        return self.control.stop(t, self.frame_clock.log_time(t), self.publish)

    def stack_state(self) -> StackState:
        if self.frame_clock.t0_us is None:
            return StackState.INIT
        commands = self.control.commands
        fallback = bool(commands) and commands[-1].mode != CommandMode.TRACKING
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
        counter = self.status_frames - 1
        return self.codec.frame(st.message, values, counter, self.frame_clock.log_time(t))

    def health(self, t: float) -> dict[str, object]:
        """The health message (topic ``health``) at t."""
        return self.health_windows.message(
            t,
            self.stack_state(),
            self.estimator.estimate(t),
            self.control.commands[-1] if self.control.commands else None,
            frames=self.frames,
            used=self.used,
            rejected=self.rejected,
            counter_gaps=self.rx.counter_gaps,
            solver_failures=self.control.solver_failures,
            gaps=self.frame_clock.gaps,
            faults=self.monitor.active(t),
            fault_events=self.monitor.events,
            clock_steps=self.frame_clock.steps,
        )
