"""The pipeline (stack/pipeline.py) fed frame by frame."""

from __future__ import annotations

import can
import pytest

from tests.conftest import REPLAY_DIR
from vehicle_stack.config import Config
from vehicle_stack.planning.reference import References


def test_a_bounded_history_keeps_memory_flat_and_the_metrics_equal() -> None:
    """A live run keeps only the last commands, solve times and reference errors; its
    running metrics (RMSE, final, max error, counts) equal those of a replay keeping all."""
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.maps.grade_map import GradeMap
    from vehicle_stack.planning.route import Route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    log = REPLAY_DIR / "paper-sim.log"
    manifest = read_manifest(log)
    gm = GradeMap.load_csv(REPLAY_DIR / manifest["map"])
    refs = References(Route.load_csv(REPLAY_DIR / manifest["route"]), gm, None)
    codec = Codec(load_profile("vehicle_stack"))
    full = Pipeline(Config(), codec, gm, refs)
    bounded = Pipeline(Config(), codec, gm, refs, history=50)
    for frame in read_log(log):
        if frame.timestamp - 1.78e9 > 60.0:
            break
        sent = [full.process(frame), bounded.process(frame)]
        a, b = ([(m.timestamp, m.arbitration_id, bytes(m.data)) for m in out] for out in sent)
        assert a == b
    assert len(bounded.commands) == len(bounded.solve_ns) == 50
    assert len(bounded.ekf_errors.errors) == 50
    assert bounded.n_commands == full.n_commands == len(full.commands) > 250
    assert bounded.ekf_errors.summary() == full.ekf_errors.summary()
    assert bounded.dr_errors.summary() == full.dr_errors.summary()
    key = [
        [(c.t, c.force_n, c.mode, c.v_mps) for c in cs] for cs in (bounded.commands, full.commands)
    ]
    assert key[0] == key[1][-50:]  # the last ones (solve_us is wall time: not compared)


def _paper_pipeline():
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.maps.grade_map import GradeMap
    from vehicle_stack.planning.route import Route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    manifest = read_manifest(REPLAY_DIR / "paper-sim.log")
    gm = GradeMap.load_csv(REPLAY_DIR / manifest["map"])
    refs = References(Route.load_csv(REPLAY_DIR / manifest["route"]), gm, None)
    return Pipeline(Config(), Codec(load_profile("vehicle_stack")), gm, refs)


def _commands_of(frames: list[can.Message]) -> list[tuple[float, bytes]]:
    pipeline = _paper_pipeline()
    out = []
    for f in frames:
        out += [
            (m.timestamp, bytes(m.data)) for m in pipeline.process(f) if m.arbitration_id == 0x200
        ]
    return out


@pytest.mark.parametrize("ahead_s", [3.0, 1e4])
def test_one_frame_far_ahead_does_not_move_the_clock(ahead_s: float) -> None:
    """A wheel frame (valid) and an unknown frame stamped far ahead are rejected
    (``timestamp_ahead``) and change no command: they never move the clock."""
    from vehicle_stack.io.logs import read_log

    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        if f.timestamp - 1.78e9 > 30.0:
            break
        frames.append(f)
    bogus = next(f for f in frames[2000:2200] if f.arbitration_id == 0x100)
    late = can.Message(timestamp=bogus.timestamp + ahead_s, arbitration_id=0x100, data=bogus.data)
    unknown = can.Message(timestamp=bogus.timestamp + ahead_s, arbitration_id=0x7FF, data=b"1")
    dirty = [*frames[:3000], late, *frames[3000:4000], unknown, *frames[4000:]]
    assert _commands_of(dirty) == _commands_of(frames)


def test_a_real_silence_is_a_gap_after_the_frames_agree() -> None:
    """All frames missing for 8 s (a paused logger): the first CLOCK_STEP_FRAMES after it
    are held back, then the clock jumps (a gap) and the estimate bridges it."""
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.stack.pipeline import CLOCK_STEP_FRAMES

    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        t = f.timestamp - 1.78e9
        if t > 60.0:
            break
        if not 30.0 <= t < 38.0:
            frames.append(f)
    pipeline = _paper_pipeline()
    for f in frames:
        pipeline.process(f)
    assert pipeline.rejected["timestamp_ahead"] == CLOCK_STEP_FRAMES
    assert pipeline.gaps == pipeline.clock_steps == 1
    summary = pipeline.ekf_errors.summary()
    assert summary["max_error_m"] < 20.0  # bridged, not dropped (8 s at 15 m/s = 120 m)
