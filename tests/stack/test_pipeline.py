"""The pipeline (stack/pipeline.py) fed frame by frame: what it sends and when, every frame
accounted for, its clock (a frame far ahead, a real silence) and its bounded history."""

from __future__ import annotations

import copy
from dataclasses import replace

import can
import numpy as np
import pytest

from tests.conftest import REPLAY_DIR, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.pipeline import Pipeline


def test_a_bounded_history_keeps_memory_flat_and_the_metrics_equal() -> None:
    """A live run keeps only the last commands, solve times and reference errors; its
    running metrics (RMSE, final, max error, counts) equal those of a replay keeping all."""
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import load_route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    log = REPLAY_DIR / "paper-sim.log"
    manifest = read_manifest(log)
    gm = load_grade_map(REPLAY_DIR / manifest["map"])
    refs = References(load_route(REPLAY_DIR / manifest["route"]), gm, None)
    codec = Codec(load_profile("vehicle_stack"))
    full = Pipeline(Config(), codec, gm, refs)
    bounded = Pipeline(Config(), codec, gm, refs, history=50)
    for frame in read_log(log):
        if frame.timestamp - 1.78e9 > 60.0:
            break
        sent = [full.process(frame), bounded.process(frame)]
        a, b = ([(m.timestamp, m.arbitration_id, bytes(m.data)) for m in out] for out in sent)
        assert a == b
    assert len(bounded.control.commands) == len(bounded.control.solve_ns) == 50
    assert len(bounded.ekf_errors.errors) == 50
    assert bounded.control.n_commands == full.control.n_commands == len(full.control.commands) > 250
    assert bounded.ekf_errors.summary() == full.ekf_errors.summary()
    assert bounded.dr_errors.summary() == full.dr_errors.summary()
    key = [
        [(c.t, c.force_n, c.mode, c.v_mps) for c in cs]
        for cs in (bounded.control.commands, full.control.commands)
    ]
    assert key[0] == key[1][-50:]  # the last ones (solve_us is wall time: not compared)


def _paper_pipeline():
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import load_route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    manifest = read_manifest(REPLAY_DIR / "paper-sim.log")
    gm = load_grade_map(REPLAY_DIR / manifest["map"])
    refs = References(load_route(REPLAY_DIR / manifest["route"]), gm, None)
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
    from vehicle_stack.stack.clock import CLOCK_STEP_FRAMES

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
    assert pipeline.frame_clock.gaps == pipeline.frame_clock.steps == 1
    summary = pipeline.ekf_errors.summary()
    assert summary["max_error_m"] < 20.0  # bridged, not dropped (8 s at 15 m/s = 120 m)


# ------------------------------------------------------------- frames in, frames out
T_BASE = 1_780_000_000.0
WHEELS = {f"WHEEL_SPEED_{x}": 5.0 for x in ("FL", "FR", "RL", "RR")}


def synthetic(codec: Codec, seconds: float, wheels_from_s: float = 0.0) -> list[can.Message]:
    """IMU frames at 100 Hz from T_BASE, wheel speeds at 50 Hz (3 ms after an IMU frame)
    from ``wheels_from_s`` on: a drive at 5 m/s."""
    frames = []
    for k in range(round(seconds * 100)):
        t = T_BASE + 0.01 * k
        frames.append(codec.frame("VS_IMU", {"ACCEL_LONG": 0.1}, k, t))
        if k % 2 == 0 and 0.01 * k >= wheels_from_s:
            frames.append(codec.frame("VS_WHEEL_SPEEDS", WHEELS, k // 2, t + 0.003))
    return frames


def sent_by_id(pipeline: Pipeline, frames: list[can.Message]) -> dict[int, list[float]]:
    """The times (s since T_BASE) of what the pipeline sends, by frame id."""
    out: dict[int, list[float]] = {0x200: [], 0x300: []}
    for f in frames:
        for m in pipeline.process(f):
            out[m.arbitration_id].append(m.timestamp - T_BASE)
    return out


def bundled_frames(seconds: float) -> list[can.Message]:
    from vehicle_stack.io.logs import read_log

    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        if frames and f.timestamp - frames[0].timestamp > seconds:
            break
        frames.append(f)
    return frames


def test_commands_at_the_control_period_once_the_first_wheel_speed_arrived(
    codec: Codec, paper_references: References
) -> None:
    """No command before the first wheel speed (the estimator has no speed), one with it,
    then one every Ts: at the first frame on or after each tick."""
    pipeline = make_pipeline(Config(), codec, paper_references)
    ts = pipeline.config.mpc.ts_s
    frames = synthetic(codec, 6.0, wheels_from_s=1.5)
    cmds = np.array(sent_by_id(pipeline, frames)[0x200])
    first_wheel = next(f for f in frames if f.arbitration_id == 0x100).timestamp - T_BASE
    assert first_wheel == pytest.approx(1.503)
    assert cmds[0] == pytest.approx(first_wheel, abs=1e-6)
    ticks = first_wheel + ts * np.arange(cmds.size)
    assert np.all(cmds >= ticks - 1e-6) and np.all(cmds < ticks + 0.01)  # a frame is 10 ms
    last = frames[-1].timestamp - T_BASE
    assert cmds.size == int((last - first_wheel) / ts) + 1 == 23
    assert pipeline.control.n_commands == cmds.size and not pipeline.rejected


def test_status_once_a_second_from_the_first_frame(
    codec: Codec, paper_references: References
) -> None:
    pipeline = make_pipeline(Config(), codec, paper_references)
    assert pipeline.config.status_period_s == 1.0
    status = sent_by_id(pipeline, synthetic(codec, 5.0))[0x300]
    assert status == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0], abs=1e-6)


def test_no_command_without_a_route_or_a_command_message(
    codec: Codec, paper_references: References
) -> None:
    """The estimator and the status run all the same (the status still at 1 Hz)."""
    profile = replace(codec.profile, command=None)
    for pipeline in (
        make_pipeline(Config(), codec, None),  # no route: nothing to track
        make_pipeline(Config(), Codec(profile), paper_references),  # a car taking none
    ):
        frames = synthetic(codec, 3.0)
        sent = sent_by_id(pipeline, frames)
        assert sent[0x200] == [] and pipeline.control.n_commands == 0
        assert sent[0x300] == pytest.approx([0.0, 1.0, 2.0], abs=1e-6)
        assert pipeline.used == pipeline.frames == len(frames)
        assert pipeline.estimator.dead_reckoning.position_at(2.99) == pytest.approx(
            5.0 * (2.99 - 0.003), abs=0.05
        )


def test_the_same_frames_twice_give_identical_command_frames(
    codec: Codec, paper_references: References
) -> None:
    frames = bundled_frames(60.0)
    runs = []
    for _ in range(2):
        pipeline = make_pipeline(Config(), codec, paper_references)
        runs.append(
            [
                (m.timestamp, m.arbitration_id, bytes(m.data))
                for f in frames
                for m in pipeline.process(f)
            ]
        )
    assert runs[0] == runs[1]
    assert sum(fid == 0x200 for _, fid, _ in runs[0]) > 250


def test_every_frame_is_used_or_rejected_with_its_reason(
    codec: Codec, paper_references: References
) -> None:
    """The bundled drive's first 30 s with what a real bus also brings (an error frame, a
    remote frame, another ECU's id, a repeated counter, a bad checksum, a frame from 1 s
    ago): after every frame, frames == used + the rejected; each bad frame is rejected for
    its reason, and the commands are those of the clean drive."""
    clean = bundled_frames(30.0)
    at = {1000: "error", 1500: "remote", 2000: "unknown", 2500: "repeat", 3000: "bad", 3500: "old"}
    dirty: list[can.Message] = []
    for i, f in enumerate(clean):
        kind = at.get(i)
        t = dirty[-1].timestamp if dirty else f.timestamp
        if kind == "error":
            dirty.append(can.Message(timestamp=t, is_error_frame=True, data=bytes(8)))
        elif kind == "remote":
            dirty.append(can.Message(timestamp=t, arbitration_id=0x100, is_remote_frame=True))
        elif kind == "unknown":
            dirty.append(can.Message(timestamp=t, arbitration_id=0x7FF, data=bytes(8)))
        elif kind == "repeat":
            dirty.append(copy.deepcopy(dirty[-1]))
        elif kind == "bad":
            bad = copy.deepcopy(f)
            bad.data[0] ^= 0x01
            dirty.append(bad)
        elif kind == "old":
            dirty.append(copy.deepcopy(clean[i - 200]))  # ~1.2 s behind the clock
        dirty.append(f)
    pipeline = make_pipeline(Config(), codec, paper_references)
    out = []
    for n, f in enumerate(dirty, start=1):
        out += [
            (m.timestamp, bytes(m.data)) for m in pipeline.process(f) if m.arbitration_id == 0x200
        ]
        assert pipeline.frames == n == pipeline.used + sum(pipeline.rejected.values())
    assert pipeline.used == len(clean)
    assert pipeline.rejected == {
        "error_frame": 1,
        "remote_frame": 1,
        "unknown_id": 1,
        "counter_repeat": 1,
        "checksum": 1,
        "timestamp_backwards": 1,
    }
    assert out == _commands_of(clean)


def _published(
    pipeline: Pipeline,
    frames: list[can.Message],
    sent: list[tuple[float, int, bytes]] | None = None,
) -> dict[str, list[float]]:
    """The times (s on the stack's clock) of what the pipeline publishes, by topic;
    ``sent``: gets the frames it sends."""
    from vehicle_stack.telemetry.schemas import to_payload

    out: dict[str, list[float]] = {}
    pipeline.publish = lambda topic, msg: out.setdefault(topic, []).append(to_payload(msg)["t"])
    for f in frames:
        for m in pipeline.process(f):
            if sent is not None:
                sent.append((m.timestamp, m.arbitration_id, bytes(m.data)))
    return out


@pytest.mark.parametrize("rate_hz", [10.0, 4.0])
def test_the_estimate_comes_at_its_rate_from_the_first_wheel_speed_without_control(
    codec: Codec, paper_references: References, rate_hz: float
) -> None:
    """Localization only (no command message, or no route): the estimate at the configured
    rate from the first wheel speed on, the health at 1 Hz from the first frame, no
    command; the status frame only where the profile has one."""
    config = Config(estimate_rate_hz=rate_hz)
    no_command = replace(codec.profile, command=None, status=None)
    for pipeline in (
        make_pipeline(config, Codec(no_command), paper_references),
        make_pipeline(config, codec, None),
    ):
        frames = synthetic(codec, 6.0, wheels_from_s=1.5)
        published = _published(pipeline, frames)
        first_wheel = 1.503
        est = np.array(published["estimate"])
        ticks = first_wheel + np.arange(est.size) / rate_hz
        assert est.size == int((6.0 - 0.01 - first_wheel) * rate_hz) + 1
        assert np.all(est >= ticks - 1e-6) and np.all(est < ticks + 0.01)
        assert published["health"] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0, 5.0], abs=1e-6)
        assert "command" not in published and pipeline.control.n_commands == 0
        assert pipeline.status_frames == (6 if pipeline.codec.profile.status else 0)


def test_with_control_the_estimate_keeps_its_own_rate(
    codec: Codec, paper_references: References
) -> None:
    """Control at 5 Hz, the estimate at 10 Hz: each estimate once, on its own schedule
    (the command path publishes none), and the command frames as without telemetry."""
    frames = synthetic(codec, 4.0)
    quiet = make_pipeline(Config(), codec, paper_references)
    loud = make_pipeline(Config(), codec, paper_references)
    sent: list[tuple[float, int, bytes]] = []
    published = _published(loud, frames, sent)
    assert sent == [
        (m.timestamp, m.arbitration_id, bytes(m.data)) for f in frames for m in quiet.process(f)
    ]
    est = np.array(published["estimate"])
    assert est.size == 40 and len(set(est.round(6))) == est.size
    assert np.diff(est) == pytest.approx(0.1, abs=0.011)
    assert len(published["command"]) == len(published["reference"]) == loud.control.n_commands == 20
