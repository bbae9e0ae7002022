"""The loop's control step: the tracking MPC (paper Eq. 14) on the previewed v_ref(s),
grade and speed bounds at the controller's position, then the safety gate (limits, rate
limit, fallback on stale inputs), the command kept and its frame encoded with its rolling
counter; and the safe stop. ``stack/pipeline.py`` runs it on its control ticks, only where
control can run: with a route (``References``) and the profile's command message."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import can

from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config
from vehicle_stack.control.mpc import TrackingMpc
from vehicle_stack.control.safety import SafetyGate
from vehicle_stack.messages import CommandMode, Estimate, ForceCommand
from vehicle_stack.planning.reference import References
from vehicle_stack.telemetry.health import command_message, reference_message

# where the stage messages go (topic, message): the pipeline's ``publish`` (None: nowhere)
Publish = Callable[[str, object], None] | None


class Controller:
    def __init__(
        self, config: Config, codec: Codec, references: References | None, history: int | None
    ) -> None:
        """``history``: keep the last this many commands and solve times (None: all)."""
        self.config = config
        self.codec = codec
        self.references = references
        mpc = config.mpc
        self.mpc = TrackingMpc(
            config.vehicle, mpc.horizon, mpc.ts_s, mpc.gamma, mpc.terminal_weight, mpc.slack_weight
        )
        self.safety = SafetyGate(config.vehicle, config.safety, mpc.ts_s)
        self.commands: deque[ForceCommand] | list[ForceCommand] = (
            deque(maxlen=history) if history else []
        )
        self.n_commands = 0  # all of them, also those no longer kept
        self.solve_ns: deque[int] | list[int] = deque(maxlen=history) if history else []
        self.solver_failures = 0
        self._cmd = codec.profile.command

    @property
    def runs(self) -> bool:
        """Control can run: a route and the profile's command message."""
        return self.references is not None and self._cmd is not None

    def step(
        self, t: float, est: Estimate, wheel_age_s: float, log_time: float, publish: Publish
    ) -> can.Message:
        """One control period at t from the position ``est``: its command frame, stamped
        ``log_time``. ``wheel_age_s``: since the last wheel speed (the gate's staleness)."""
        assert self.references is not None
        cfg = self.config.mpc
        s, v = est.s_m, est.v_mps
        preview = self.references.preview(s, v, cfg.horizon, cfg.ts_s, cfg.min_preview_speed_mps)
        start = time.perf_counter_ns()
        result = self.mpc.solve(v, preview.v_ref, preview.grade, preview.v_min, preview.v_max)
        self.solve_ns.append(time.perf_counter_ns() - start)
        if not result.solved:
            self.solver_failures += 1
        u_n = result.u_n if result.solved else None
        u, mode = self.safety.apply(t, cfg.ts_s, u_n, wheel_age_s)
        v_ref = float(self.references.v_ref_at(s))
        cmd = ForceCommand(t, u, mode, v, v_ref, result.u_n, self.solve_ns[-1] / 1e3, result.status)
        if publish is not None:  # stage messages (to JSON off the control thread)
            publish("reference", reference_message(est.t, s, v_ref, preview))
        return self._send(cmd, log_time, publish)

    def stop(self, t: float, log_time: float, publish: Publish) -> list[can.Message]:
        """The last command before the stack stops: no traction, braking kept (SAFE_COAST);
        none if no command was ever sent. The recording ends with it too."""
        if self._cmd is None or not self.commands:
            return []
        u = min(self.safety.u_prev, 0.0)
        self.safety.u_prev = u
        last = self.commands[-1]
        cmd = ForceCommand(t, u, CommandMode.SAFE_COAST, last.v_mps, last.v_ref_mps, u, 0.0, "stop")
        return [self._send(cmd, log_time, publish)]

    def _send(self, cmd: ForceCommand, log_time: float, publish: Publish) -> can.Message:
        """Keep and publish the command, and encode its frame (the rolling counter counts
        the command frames)."""
        assert self._cmd is not None
        self.commands.append(cmd)
        self.n_commands += 1
        if publish is not None:
            publish("command", command_message(cmd, self.config.vehicle))
        values = {self._cmd.force: cmd.force_n, self._cmd.mode: int(cmd.mode)}
        if self._cmd.v_ref is not None:
            values[self._cmd.v_ref] = cmd.v_ref_mps
        return self.codec.frame(self._cmd.message, values, self.n_commands - 1, log_time)
