"""Sensor and frame faults in the closed loop (sim/faults.py into the whole stack).

Every fault starts at plant time 20 s on 1 km of the bundled route (5-10 m/s). For each:
the health topic names it within the stated time (and the status frame on the bus carries
its bit), nothing is named before it or in the fault-free run, the outliers it makes are
kept from the estimator, the commands stay within the limits, the stack is back to
tracking and names nothing once the fault is over, and the position error after it stays
within a bound of the fault-free run's (the README's "Faults tried" table has the figures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import pytest

from tests.faults.sim_runs import CFG, T_FAULT, TS, FaultRun, bit, fault_run
from vehicle_stack.estimation.monitor import MonitorConfig
from vehicle_stack.messages import CommandMode
from vehicle_stack.sim.faults import Fault

STATUS_S = CFG.status_period_s
SPIKE_10G = 10 * 9.81


@dataclass(frozen=True)
class Case:
    faults: tuple[Fault, ...]
    name: str  # the fault the health topic must name
    detect_s: float  # the check's own delay; named within this plus one status period
    end_s: float  # when the fault is over (inf: it stays)
    recovery_m: float = 1.0  # |error| after it, beyond the fault-free run's, at most

    @property
    def named_within_s(self) -> float:
        return self.detect_s + STATUS_S + 0.05


MON = MonitorConfig()
CASES = {
    "wheel_dropout_2s": Case(
        (Fault("wheel_dropout", 20.0, 22.0),), "wheel_speed_stale", MON.stale_s, 22.0
    ),
    "imu_stuck": Case((Fault("imu_stuck", 20.0, 25.0),), "imu_stuck", MON.stuck_s, 25.0),
    "imu_spikes_10g": Case(
        (Fault("imu_spike", 20.0, 25.0, SPIKE_10G, probability=0.05),), "imu_spike", 0.01, 25.0
    ),
    "imu_bias_step": Case(
        (Fault("imu_bias_step", 20.0, magnitude=1.0),), "imu_bias", MON.bias_window_s, math.inf
    ),
    "clock_steps_back_1s": Case(
        (Fault("clock_step", 20.0, magnitude=1.0),), "clock_step", 0.1, 20.1
    ),
    "duplicated_frames": Case(
        (Fault("duplicate_frames", 20.0, 25.0, probability=0.2),), "duplicate_frames", 0.01, 25.0
    ),
    "frames_50ms_late": Case(
        (Fault("late_frames", 20.0, 25.0, 0.05, probability=0.1),), "late_frames", 0.06, 25.0
    ),
    "one_wheel_zero": Case((Fault("wheel_zero", 20.0, 30.0, wheel=1),), "wheel_failed", 0.02, 30.0),
    "wheel_slip_30pct": Case((Fault("wheel_slip", 20.0, 22.0, 0.3),), "wheel_slip", 0.02, 22.0),
}


@cache
def nominal() -> FaultRun:
    return fault_run()


@cache
def faulty(case: str) -> FaultRun:
    return fault_run(*CASES[case].faults)


def test_fault_free_run_names_nothing() -> None:
    run = nominal()
    assert len(run.health) >= 55
    assert all(f == [] for t, f in run.health if t > 0.5)
    assert run.run.pipeline.monitor.events == {}
    assert {m for _, _, m in run.commands()} == {CommandMode.TRACKING}
    assert all(flags == 0 for t, flags in run.status_flags() if t > 0.5)


@pytest.mark.parametrize("case", list(CASES))
def test_fault_is_named_in_time_and_only_then(case: str) -> None:
    c, run = CASES[case], faulty(case)
    assert run.injected[c.faults[0].kind] > 0
    assert run.named_between(0.5, T_FAULT) == set()  # no false alarm before it
    delay = run.first_named(c.name) - T_FAULT
    assert delay <= c.named_within_s, delay
    # the status frame on the bus carries the fault's bit too
    flagged = [t + run.offset_s for t, f in run.status_flags() if f & bit(c.name)]
    assert flagged and flagged[0] - T_FAULT <= c.named_within_s
    if math.isfinite(c.end_s):  # over: named no more once the hold has passed
        quiet_from = c.end_s + MON.hold_s + STATUS_S + 0.5
        assert run.named_between(quiet_from, math.inf) == set()
        assert all(f == 0 for t, f in run.status_flags() if t + run.offset_s > quiet_from)


@pytest.mark.parametrize("case", list(CASES))
def test_commands_stay_within_limits_and_tracking_resumes(case: str) -> None:
    c, run = CASES[case], faulty(case)
    p, safety = CFG.vehicle, CFG.safety
    cmds = run.commands()
    forces = np.array([u for _, u, _ in cmds])
    assert np.all(forces >= p.u_min_n) and np.all(forces <= p.u_max_n)
    assert np.max(np.abs(np.diff(forces))) <= safety.rate_limit_n_per_s * TS + 0.5
    after = c.end_s if math.isfinite(c.end_s) else T_FAULT
    back = [m for t, _, m in cmds if t >= after + 3 * TS]
    assert back and set(back) == {CommandMode.TRACKING}
    assert run.run.s[-1] > run.run.s[0] + 400.0  # drove on


@pytest.mark.parametrize("case", list(CASES))
def test_position_error_after_the_fault(case: str) -> None:
    """The estimate recovers: 10 s after the fault its error is within recovery_m of the
    fault-free run's at the same time, and it never ran away meanwhile."""
    c, run, ref = CASES[case], faulty(case), nominal()
    at = (c.end_s if math.isfinite(c.end_s) else T_FAULT) + 10.0
    assert abs(run.error_at(at)) <= abs(ref.error_at(at)) + c.recovery_m
    assert run.max_error(T_FAULT, at) <= ref.max_error(T_FAULT, at) + 2.0 * c.recovery_m


def test_inputs_stale_safe_command_within_3_periods() -> None:
    """Wheel speeds lost for 2 s: SAFE_COAST within 3 control periods, no traction while
    they are lost, tracking again within 3 periods of their return."""
    run = faulty("wheel_dropout_2s")
    cmds = run.commands()
    first_safe = next(c for c in cmds if c[0] >= T_FAULT and c[2] != CommandMode.TRACKING)
    assert first_safe[2] == CommandMode.SAFE_COAST
    assert first_safe[0] - T_FAULT <= 3 * TS + 0.01
    assert all(u <= 0.0 for t, u, _ in cmds if first_safe[0] <= t < 22.0)
    first_back = next(c for c in cmds if c[0] >= 22.0 and c[2] == CommandMode.TRACKING)
    assert first_back[0] - 22.0 <= 3 * TS + 0.01


def test_gap_in_the_wheel_speeds_is_bridged() -> None:
    """Across the 2 s gap the distance driven is kept (trapezoid of the speeds before and
    after): before, velocity integration restarted and lost the 17 m driven meanwhile."""
    run, ref = faulty("wheel_dropout_2s"), nominal()
    assert abs(run.error_at(23.0) - ref.error_at(23.0)) < 1.0


def test_imu_outliers_never_reach_the_estimator() -> None:
    run = faulty("imu_spikes_10g")
    mon = run.run.pipeline.monitor
    assert mon.gated["imu_spike"] == run.injected["imu_spike"] > 10
    # the learned accelerometer noise is not spoilt by 32 m/s^2 readings
    assert run.run.pipeline.estimator.accel_noise.std < 0.2
    stuck = faulty("imu_stuck")
    gated = stuck.run.pipeline.monitor.gated["imu_stuck"]
    assert gated >= (5.0 - MON.stuck_s) * 100 - 2  # every reading once it is known stuck
    assert stuck.named_between(20.5, 25.0) >= {"imu_stuck", "imu_stale"}


def test_failed_or_slipping_wheels_are_left_out() -> None:
    zero = faulty("one_wheel_zero")
    assert zero.run.pipeline.monitor.gated["wheel_failed"] == zero.injected["wheel_zero"]
    slip = faulty("wheel_slip_30pct")
    assert slip.run.pipeline.monitor.gated["wheel_slip"] == slip.injected["wheel_slip"]


def test_without_the_wheel_check_the_failed_wheel_costs_metres() -> None:
    """What the wheel check is worth: with it off, one wheel reading zero for 10 s makes
    v_m a quarter low and the position 25 m off (the check keeps it within 1 m)."""
    off = replace(CFG, monitor=replace(MON, wheel_tol_mps=1e9))
    import tests.faults.sim_runs as sim_runs

    sim_runs_cfg = sim_runs.CFG
    sim_runs.CFG = off
    try:
        run = fault_run(*CASES["one_wheel_zero"].faults, duration_s=32.0)
    finally:
        sim_runs.CFG = sim_runs_cfg
    assert abs(run.error_at(30.0)) > 15.0
    assert abs(faulty("one_wheel_zero").error_at(30.0)) < 3.0


def test_clock_step_keeps_the_commands_coming() -> None:
    """The source clock steps 1 s back: without re-anchoring every frame was rejected as
    going backwards for a second and no command went out (the car held its last force)."""
    run = faulty("clock_steps_back_1s")
    pl = run.run.pipeline
    assert pl.frame_clock.steps == 1
    from vehicle_stack.stack.clock import CLOCK_STEP_FRAMES

    assert pl.rejected["timestamp_backwards"] == CLOCK_STEP_FRAMES
    # commands are stamped on the stepped clock from then on: count them per control tick
    stamps = np.array([c.t for c in pl.control.commands])
    assert np.max(np.diff(stamps)) <= 2 * TS + 0.01


def test_duplicated_and_late_frames_are_accounted_for() -> None:
    dup = faulty("duplicated_frames").run.pipeline
    assert (
        dup.rejected["counter_repeat"] == faulty("duplicated_frames").injected["duplicate_frames"]
    )
    late_run = faulty("frames_50ms_late")
    late = late_run.run.pipeline
    # every late frame was either used out of order or rejected as too old
    assert late.monitor.events["late_frames"] >= late.rejected["timestamp_backwards"] > 0
    assert late.monitor.events["late_frames"] <= late_run.injected["late_frames"]
    for p in (dup, late):
        assert p.frames == p.used + sum(p.rejected.values())
