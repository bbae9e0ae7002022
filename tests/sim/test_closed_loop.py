"""Closed loop (sim/closed_loop.py): plant + sensors + the whole stack, commands over CAN.

Short stretches of the bundled route keep this quick; the whole route is measured by
``vehicle-stack experiment paper-offset``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log
from vehicle_stack.messages import CommandMode
from vehicle_stack.planning.reference import Plan
from vehicle_stack.sim.closed_loop import (
    ClosedLoopRun,
    plan_for,
    run_closed_loop,
    summarize,
    urban_scenario,
)
from vehicle_stack.stack.replay import commands_digest, resolve_inputs, run_replay

CFG = Config()
TS = CFG.mpc.ts_s
SCENARIO = urban_scenario(3)


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_for(SCENARIO, 10.0)


@pytest.fixture(scope="module")
def stretch(plan: Plan) -> ClosedLoopRun:
    # 1.2 km with a signal stop at 1010 m (the loop has to leave it) and hills
    return run_closed_loop(SCENARIO, CFG, plan, s_start=600.0, s_end=1800.0)


def _frame_bytes(run: ClosedLoopRun) -> list[tuple[float, int, bytes, bool]]:
    return [(f.timestamp, f.arbitration_id, bytes(f.data), f.is_rx) for f in run.frames]


def test_same_seed_same_frames_and_metrics(plan: Plan) -> None:
    one, again = (
        run_closed_loop(SCENARIO, CFG, plan, s_start=600.0, s_end=800.0) for _ in range(2)
    )
    assert _frame_bytes(again) == _frame_bytes(one)
    a, b = summarize(one, CFG), summarize(again, CFG)
    for d in (a, b):
        d.pop("wall_s")
        d.pop("solve_us_p50")
    assert a == b
    other = run_closed_loop(urban_scenario(4), CFG, plan, s_start=600.0, s_end=620.0)
    assert _frame_bytes(other)[:50] != _frame_bytes(one)[:50]


def test_commands_within_limits_and_rate(stretch: ClosedLoopRun) -> None:
    p = CFG.vehicle
    forces = np.array([c[1] for c in stretch.commands])
    assert forces.size > 500
    assert np.all(forces >= p.u_min_n) and np.all(forces <= p.u_max_n)
    # per control period at most rate * Ts, up to the frame's 0.5 N resolution
    assert np.max(np.abs(np.diff(forces))) <= CFG.safety.rate_limit_n_per_s * TS + 0.5
    # the applied force is the commands' force, held between frames
    assert set(np.unique(stretch.u)) <= set(forces) | {0.0}
    r = summarize(stretch, CFG)
    assert r["within_limits"]
    assert r["modes"] == {"TRACKING": len(stretch.commands)}
    assert r["commands_rejected"] == {} and r["solver_failures"] == 0


def test_tracks_the_plan_through_a_stop(stretch: ClosedLoopRun) -> None:
    assert stretch.s[-1] >= 1799.0  # left the stop at 1010 m
    assert stretch.tracking_rmse() < 0.5
    assert 0.0 < stretch.energy_kwh() < 0.2


def test_watchdog_in_closed_loop(plan: Plan) -> None:
    """Wheel-speed frames lost for 2 s: SAFE_COAST within 3 control periods (no traction),
    SAFE_BRAKE after coast_s, then TRACKING again once they are back."""
    t_drop, t_back = 20.0, 22.0
    run = run_closed_loop(
        SCENARIO, CFG, plan, s_start=2600.0, s_end=3100.0, drop_wheels=(t_drop, t_back)
    )
    after = [(t, u, m) for t, u, m in run.commands if t >= t_drop]
    first_safe = next(c for c in after if c[2] != CommandMode.TRACKING)
    assert first_safe[2] == CommandMode.SAFE_COAST
    assert first_safe[0] - t_drop <= 3 * TS + 0.01
    during = [c for c in after if first_safe[0] <= c[0] < t_back]
    assert all(c[1] <= 0.0 for c in during)
    assert {c[2] for c in during} == {CommandMode.SAFE_COAST, CommandMode.SAFE_BRAKE}
    back = [c for c in after if c[0] >= t_back]
    first_tracking = next(c for c in back if c[2] == CommandMode.TRACKING)
    assert first_tracking[0] - t_back <= 3 * TS + 0.01
    assert all(c[2] == CommandMode.TRACKING for c in back if c[0] >= first_tracking[0])
    forces = np.array([c[1] for c in run.commands])
    assert np.max(np.abs(np.diff(forces))) <= CFG.safety.rate_limit_n_per_s * TS + 0.5
    assert run.s[-1] >= 3099.0


def test_position_sources(plan: Plan) -> None:
    runs = {
        pos: run_closed_loop(SCENARIO, CFG, plan, position=pos, s_start=700.0, s_end=980.0)
        for pos in ("truth", "dead_reckoning")
    }
    ahead = run_closed_loop(SCENARIO, CFG, plan, "truth", 60.0, s_start=700.0, s_end=980.0)
    for run in (*runs.values(), ahead):
        assert run.s[-1] >= 979.0
    # 60 m ahead the controller brakes for the stop at 1010 m before the truth does
    assert ahead.v[-1] < runs["truth"].v[-1] - 1.0
    with pytest.raises(Exception, match="position"):
        run_closed_loop(SCENARIO, CFG, plan, position="gps", s_end=700.0)


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(list(args)) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


@pytest.mark.slow
def test_simulate_closed_loop_cli_is_deterministic(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name / "cl.log"
        args = ["simulate", "--scenario", "paper-sim", "--seed", "2", "--closed-loop"]
        r = _cli(capsys, *args, "--out", str(out), "--json")
        runs.append((r, out.read_bytes()))
    (a, log_a), (b, log_b) = runs
    assert log_a == log_b
    for key in ("frames", "duration_s", "distance_m", "out", "tracking_rmse_mps", "energy_kwh"):
        assert key in a
    strip = ("out", "manifest", "wall_s", "solve_us_p50")
    assert {k: v for k, v in a.items() if k not in strip} == {
        k: v for k, v in b.items() if k not in strip
    }
    assert a["distance_m"] > 2900.0 and a["tracking_rmse_mps"] < 0.5
    assert a["max_abs_u_n"] <= 3000.0
    assert a["max_du_dt_n_per_s"] <= CFG.safety.rate_limit_n_per_s + 0.5 / TS
    frames = list(read_log(tmp_path / "a" / "cl.log"))
    assert len(frames) == a["frames"]
    ids = {f.arbitration_id for f in frames}
    assert {0x100, 0x110, 0x120, 0x200, 0x300} <= ids  # both directions
    manifest = json.loads((tmp_path / "a" / "cl.manifest.json").read_text())
    assert manifest["closed_loop"] and (tmp_path / "a" / manifest["plan"]).exists()
    # replay is the same code: the log and its files give the logged commands, bit for bit
    replayed = run_replay(resolve_inputs(tmp_path / "a" / "cl.log", CFG), CFG)
    t0_us = round(frames[0].timestamp * 1e6)
    assert replayed["commands_sha256"] == commands_digest(frames, t0_us, 0x200)
    # only the stack's own frames in the log may be set aside (never a sensor frame)
    assert set(replayed["frames_rejected"]) <= {"stack_output"}
