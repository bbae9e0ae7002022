"""Building the stack (``stack/build.py``): inputs to a pipeline, and its hooks."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import can
import pytest

from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.io.logs import read_log
from vehicle_stack.messages import Estimate
from vehicle_stack.stack.build import StackInputs, build_pipeline, load_inputs
from vehicle_stack.stack.replay import ReplayInputs, resolve_inputs

REPLAY = Path(__file__).resolve().parents[2] / "replay"
PAPER = REPLAY / "paper-sim.log"


def _frames(seconds: float) -> list[can.Message]:
    """The first seconds of the bundled paper-sim drive."""
    log = list(read_log(PAPER))
    return [f for f in log if f.timestamp - log[0].timestamp <= seconds]


def _sent(pipeline_frames: list[list[can.Message]]) -> list[tuple[float, int, bytes]]:
    return [(m.timestamp, m.arbitration_id, bytes(m.data)) for out in pipeline_frames for m in out]


def test_replay_inputs_are_stack_inputs_and_build_the_stack() -> None:
    inputs = resolve_inputs(PAPER, Config())
    assert isinstance(inputs, ReplayInputs) and isinstance(inputs, StackInputs)
    pipeline = build_pipeline(Config(), inputs)
    assert pipeline.codec is inputs.codec
    assert pipeline.references is not None and pipeline.references.route is inputs.route
    assert pipeline.estimator.grade_map is inputs.grade_map
    estimation_only = build_pipeline(Config(), StackInputs(inputs.codec, inputs.grade_map))
    assert estimation_only.references is None
    status = inputs.codec.messages["VS_STATUS"].frame_id
    for f in _frames(5.0):
        assert all(m.arbitration_id == status for m in estimation_only.process(f))
    assert estimation_only.control.n_commands == 0 and estimation_only.status_frames > 0


def test_load_inputs_reads_the_profile_first() -> None:
    with pytest.raises(InputError, match="nonexistent"):
        load_inputs("nonexistent", map_path=REPLAY / "no-such-map.csv")
    inputs = load_inputs("vehicle_stack", REPLAY / "paper-sim.map.csv")
    assert inputs.codec.profile.name == "vehicle_stack"
    assert inputs.grade_map is not None and inputs.route is None and inputs.plan is None


def test_the_position_source_is_only_the_controllers() -> None:
    """The hook gives the controller its position (called with the pipeline's estimator
    at each control tick); the identity gives the stack's own commands, bit for bit."""
    inputs = resolve_inputs(PAPER, Config())
    calls: list[tuple[Estimator, float]] = []

    def same(est: Estimator, t: float) -> Estimate:
        calls.append((est, t))
        return est.estimate(t)

    real: list[Estimate] = []

    def ahead(est: Estimator, t: float) -> Estimate:
        real.append(est.estimate(t))
        return replace(real[-1], s_m=real[-1].s_m + 60.0)

    published: list[tuple[str, Any]] = []
    plain = build_pipeline(Config(), inputs)
    hooked = build_pipeline(Config(), inputs, position_source=same)
    shifted = build_pipeline(
        Config(), inputs, position_source=ahead, publish=lambda *m: published.append(m)
    )
    frames = _frames(20.0)
    outs = [[p.process(f) for f in frames] for p in (plain, hooked, shifted)]
    assert _sent(outs[0]) == _sent(outs[1])
    assert len(calls) == hooked.control.n_commands > 50
    assert all(est is hooked.estimator for est, _ in calls)
    assert [t for _, t in calls] == [c.t for c in hooked.control.commands]
    # 60 m ahead: the controller's position (the reference's s_m) is; the estimate topic
    # (the estimator's, at its own rate) and the health's are not
    refs = [m["s_m"] for topic, m in published if topic == "reference"]
    assert refs == [e.s_m + 60.0 for e in real]
    estimates = {m["message"].t: m["message"] for topic, m in published if topic == "estimate"}
    common = [e for e in real if e.t in estimates]  # ticks on the same frame
    assert len(common) > len(real) / 2 and all(estimates[e.t] == e for e in common)
    health = [m for topic, m in published if topic == "health"]
    checked = 0
    for h in health:
        e = min(real, key=lambda e: abs(e.t - h["t"]))
        if abs(e.t - h["t"]) <= 0.2:
            assert abs(h["estimate"]["s_m"] - e.s_m) < 10.0
            checked += 1
    assert checked > 10


def test_bus_health_given_at_construction_is_in_the_health_message() -> None:
    inputs = resolve_inputs(PAPER, Config())
    bus = {"state": "ok", "sent": 3}
    pipeline = build_pipeline(Config(), inputs, bus_health=lambda: bus)
    assert pipeline.health(0.0)["bus"] == bus
    assert build_pipeline(Config(), inputs).health(0.0)["bus"] is None
