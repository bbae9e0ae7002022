"""``vehicle-stack vehicle``: the simulated plant and sensors on a CAN bus, in real time,
answering the stack's force commands, so that ``vehicle`` in one process and ``run`` in
another is a closed loop over a real bus.

- The plant steps at 100 Hz on the wall clock (``PLANT_DT``); a step that is late is run
  at once (counted in ``late_steps``, the worst lag in ``max_lag_s``), never skipped: the
  simulated time stays the plant's.
- The sensor frames of each step are those of the closed loop (``SensorFrames``: the same
  encoding, counters, checksums, noise draws); the bus stamps them when they are sent.
- Every frame received is offered to the stack's codec and rx checks: a command frame
  (the profile's command message) is decoded with its checksum and rolling counter
  checked; a bad one is counted by reason and not applied. A valid command's force is
  applied from the next plant step on (zero-order hold).
- The car stands at ``s_from`` until the first valid command arrives (nothing drives it
  yet: the plant at rest, the sensors reporting it), then drives until ``s_to`` is passed,
  the limit of time is reached, or ``stop`` is set.
- ``energy_kwh``: positive work of the applied force at the true speed, as the closed loop
  counts it (``ClosedLoopRun.energy_kwh``).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from vehicle_stack.can.bus import BusMonitor, link_probe, send_frames
from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.errors import InputError
from vehicle_stack.messages import CommandMode
from vehicle_stack.model.vehicle import J_PER_KWH
from vehicle_stack.sim.closed_loop import SensorFrames, plan_for
from vehicle_stack.sim.faults import FaultInjector
from vehicle_stack.sim.plant import grade_lookup, plant_step
from vehicle_stack.sim.run import PLANT_DT
from vehicle_stack.sim.scenarios import Scenario


@dataclass
class VehicleRun:
    steps: int = 0
    s_start_m: float = 0.0
    s_m: float = 0.0
    v_mps: float = 0.0
    energy_kwh: float = 0.0
    frames_sent: int = 0
    frames_received: int = 0
    command_frames: int = 0  # frames of the command message received
    commands: int = 0  # of them, valid: applied
    commands_rejected: Counter[str] = field(default_factory=Counter)
    modes: Counter[str] = field(default_factory=Counter)
    forces: list[float] = field(default_factory=list)
    first_command_wall_s: float | None = None  # since the start
    driven_s: float = 0.0  # plant time since the first command
    late_steps: int = 0
    max_lag_s: float = 0.0
    reached_end: bool = False
    wall_s: float = 0.0
    monitor: BusMonitor = field(default_factory=BusMonitor)

    def summary(self) -> dict[str, Any]:
        return {
            "s_start_m": self.s_start_m,
            "final_s_m": self.s_m,
            "final_v_mps": self.v_mps,
            "reached_end": self.reached_end,
            "energy_kwh": self.energy_kwh,
            "steps": self.steps,
            "driven_s": self.driven_s,
            "frames_sent": self.frames_sent,
            "frames_received": self.frames_received,
            "command_frames": self.command_frames,
            "commands": self.commands,
            "commands_rejected": dict(sorted(self.commands_rejected.items())),
            "modes": dict(sorted(self.modes.items())),
            "max_abs_u_n": max((abs(f) for f in self.forces), default=0.0),
            "late_steps": self.late_steps,
            "max_lag_s": self.max_lag_s,
            "wall_s": self.wall_s,
        }


def write_stack_inputs(
    scenario: Scenario, out: Path, s_from: float, gamma: float
) -> dict[str, str]:
    """What ``run`` needs to drive this vehicle, beside ``out`` (a name stem): the prior
    map, the route, the DP plan and a config whose estimator starts at ``s_from``
    (``OUT.map.csv``, ``OUT.route.csv``, ``OUT.plan.csv``, ``OUT.toml``)."""
    from vehicle_stack.io.route_files import save_plan
    from vehicle_stack.sim.export import sidecar, write_side_files

    out.parent.mkdir(parents=True, exist_ok=True)
    files = write_side_files(scenario, out)
    plan_file = sidecar(out, "plan.csv")
    save_plan(plan_file, plan_for(scenario, gamma))
    config = sidecar(out, "toml")
    config.write_text(f'profile = "vehicle_stack"\n\n[estimator]\ns0_m = {s_from!r}\n')
    base = out.parent
    return {
        "map": str(base / files["map"]),
        "route": str(base / files["route"]),
        "plan": str(plan_file),
        "config": str(config),
    }


def drive_on_bus(
    scenario: Scenario,
    bus: can.BusABC,
    s_from: float | None = None,
    s_to: float | None = None,
    max_duration_s: float = 3600.0,
    stop: threading.Event | None = None,
    status: Any = None,
) -> VehicleRun:
    """The plant and sensors on ``bus`` in real time (module docstring)."""
    route = scenario.route
    if route is None:
        raise InputError(f"scenario {scenario.name!r} has no route")
    s0 = float(route.s_m[0]) if s_from is None else float(s_from)
    s_end = float(route.s_m[-1]) if s_to is None else float(s_to)
    if not float(route.s_m[0]) <= s0 < s_end <= float(route.s_m[-1]):
        raise InputError(
            f"--from-s {s0:g} and --to-s {s_end:g} must lie in the route "
            f"[{float(route.s_m[0]):g}, {float(route.s_m[-1]):g}] m, from before to"
        )
    stop = stop or threading.Event()
    codec = Codec(load_profile("vehicle_stack"))
    cmd_profile = codec.profile.command
    assert cmd_profile is not None
    cmd_rx = codec.checks_of(cmd_profile.message)
    checks = RxChecks()
    sensors = SensorFrames(scenario, codec, FaultInjector(()))
    grade_at = grade_lookup(scenario.road)
    p = scenario.vehicle
    run = VehicleRun(s_start_m=s0, s_m=s0, monitor=BusMonitor(link=link_probe(bus)))
    mon = run.monitor
    s, v, u = s0, 0.0, 0.0
    driving = False
    t = 0.0
    work_j = 0.0
    wall0 = time.perf_counter()
    k = 0
    while not stop.is_set() and t < max_duration_s:
        # receive what came: commands apply from this step on
        while (msg := bus.recv(timeout=0.0)) is not None:
            run.frames_received += 1
            mon.on_frame(msg, time.monotonic())
            if msg.arbitration_id != cmd_rx.frame_id or msg.is_error_frame:
                continue
            run.command_frames += 1
            try:
                values = codec.decode(cmd_rx, msg.data)
                checks.check_counter(cmd_rx, values)
            except Rejected as r:
                run.commands_rejected[r.reason] += 1
                continue
            u = float(values[cmd_profile.force])
            run.commands += 1
            run.forces.append(u)
            run.modes[CommandMode(int(values[cmd_profile.mode])).name] += 1
            if not driving:
                driving = True
                run.first_command_wall_s = time.perf_counter() - wall0
        g = grade_at(s)
        v_prev = v
        s_new, v, a = plant_step(p, s, v, u if driving else 0.0, g, PLANT_DT)
        if driving:
            work_j += max(u, 0.0) * 0.5 * (v_prev + v) * PLANT_DT  # traction_energy_kwh's sum
            run.driven_s += PLANT_DT
        s = s_new
        k += 1
        t = k * PLANT_DT
        frames = sensors.step(k, t, s, v, a, g, u if driving else 0.0)
        mon.update(time.monotonic())
        send_frames(bus, frames, mon, time.time)
        run.s_m, run.v_mps, run.steps = s, v, k
        run.energy_kwh = work_j / J_PER_KWH
        if s >= s_end:
            run.reached_end = True
            break
        if status is not None and k % 100 == 0:
            status(run)
        lag = time.perf_counter() - (wall0 + t)
        if lag < 0.0:
            time.sleep(-lag)
        else:
            run.max_lag_s = max(run.max_lag_s, lag)
            if lag > PLANT_DT:
                run.late_steps += 1
    run.frames_sent = mon.sent
    run.wall_s = time.perf_counter() - wall0
    return run
