"""Closed-loop runs with faults injected (sim/faults.py), and what the tests read off them:
the health messages, the stack's estimates against the plant's truth, the commands."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from vehicle_stack.config import Config
from vehicle_stack.estimation.monitor import FAULT_BITS
from vehicle_stack.messages import CommandMode, Estimate
from vehicle_stack.planning.reference import Plan
from vehicle_stack.sim.closed_loop import ClosedLoopRun, plan_for, run_closed_loop, urban_scenario
from vehicle_stack.sim.faults import Fault, FaultInjector

CFG = Config()
TS = CFG.mpc.ts_s
SEED = 3
S_START, S_END = 2600.0, 3600.0  # 1 km of the bundled route at 5-10 m/s, no stop
T_FAULT = 20.0  # plant time the faults start at
DURATION_S = 60.0


@cache
def plan() -> Plan:
    return plan_for(urban_scenario(SEED), 10.0)


@dataclass
class FaultRun:
    run: ClosedLoopRun
    health: list[tuple[float, list[str]]]  # (plant time, faults named)
    estimates: list[Estimate]
    offset_s: float  # stack clock + offset = plant time
    injected: dict[str, int]

    def first_named(self, name: str, after: float = T_FAULT) -> float:
        """Plant time of the first health message naming the fault at or after ``after``."""
        return next(t for t, f in self.health if t >= after and name in f)

    def named_between(self, t0: float, t1: float) -> set[str]:
        return {n for t, f in self.health if t0 <= t < t1 for n in f}

    def position_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(plant time, estimate - truth) at every control tick."""
        t = np.array([e.t for e in self.estimates]) + self.offset_s
        s = np.array([e.s_m for e in self.estimates])
        return t, s - np.interp(t, self.run.t, self.run.s)

    def error_at(self, t_plant: float) -> float:
        t, e = self.position_errors()
        return float(e[np.searchsorted(t, t_plant)])

    def max_error(self, t0: float, t1: float) -> float:
        t, e = self.position_errors()
        sel = (t >= t0) & (t < t1)
        return float(np.max(np.abs(e[sel])))

    def commands(self) -> list[tuple[float, float, CommandMode]]:
        """(plant time, force, mode) of the commands as the vehicle decoded and applied
        them (the closed loop keeps them in plant time already)."""
        return list(self.run.commands)

    def status_flags(self) -> list[tuple[float, int]]:
        """(stack time, FAULT_FLAGS) of the status frames the stack sent on the bus."""
        pl = self.run.pipeline
        rx = pl.codec.checks_of("VS_STATUS")
        t0 = self.run.frames[0].timestamp
        out = []
        for f in self.run.frames:
            if not f.is_rx and f.arbitration_id == rx.frame_id:
                values = pl.codec.decode(rx, f.data)
                out.append((f.timestamp - t0, int(values["FAULT_FLAGS"])))
        return out


def bit(name: str) -> int:
    return 1 << FAULT_BITS[name]


def fault_run(*faults: Fault, seed: int = 1, duration_s: float = DURATION_S) -> FaultRun:
    scenario = urban_scenario(SEED)
    got: list[tuple[str, object]] = []
    inject = FaultInjector(faults, seed)
    run = run_closed_loop(
        scenario,
        CFG,
        plan(),
        s_start=S_START,
        s_end=S_END,
        max_duration_s=duration_s,
        faults=inject,
        publish=lambda topic, msg: got.append((topic, msg)),
    )
    offset = run.frames[0].timestamp - scenario.start_time
    health = [(m["t"] + offset, list(m["faults"])) for t, m in got if t == "health"]  # type: ignore[index]
    estimates = [m["message"] for t, m in got if t == "estimate"]  # type: ignore[index]
    return FaultRun(run, health, estimates, offset, inject.injected)
