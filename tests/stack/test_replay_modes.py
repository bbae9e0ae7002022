"""Replay modes: --skip-bad resumes past bad records in every text format, --realtime
paces the frames at their log times, and --interface/--channel sends the stack's frames
on a real python-can bus; all give the same commands as the plain replay."""

from __future__ import annotations

import gzip
import json
import threading
import time
from pathlib import Path

import can
import pytest

from tests.bad_input.helpers import with_sidecars
from tests.conftest import REPLAY_DIR, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.planning.reference import References
from vehicle_stack.stack import replay as replay_module
from vehicle_stack.stack.clock import MAX_GAP_S

PAPER = REPLAY_DIR / "paper-sim.log"


def corrupt(line: str, name: str) -> str:
    """A frame line as a crash or a bad copy leaves it: cut short (CSV), or with a broken
    hex byte (the other formats; python-can's ASC and TRC readers pass over short lines)."""
    if ".csv" in name:
        return line[: len(line) // 2] + "\n"
    return line[:-6] + "zz" + line[-4:]


def first_frames(seconds: float) -> list[can.Message]:
    frames = []
    for f in read_log(PAPER):
        if frames and f.timestamp - frames[0].timestamp > seconds:
            break
        frames.append(f)
    return frames


def short_log(tmp_path: Path, name: str, seconds: float) -> tuple[Path, list[can.Message]]:
    """The first seconds of the bundled paper-sim drive as ``tmp_path/name``, sidecars beside."""
    frames = first_frames(seconds)
    log = with_sidecars(tmp_path, name)
    write_log(log, frames)
    return log, frames


def replay(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["replay", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("name", ["x.log", "x.asc", "x.csv", "x.trc", "x.log.gz", "x.asc.gz"])
def test_skip_bad_resumes_after_garbage_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    clean, frames = short_log(tmp_path, name, 4.0)
    text = gzip.decompress(clean.read_bytes()) if name.endswith(".gz") else clean.read_bytes()
    lines = text.decode().splitlines(keepends=True)
    # bad copies of frame lines at a third, two thirds and near the end: each skipped
    n = len(lines)
    at = sorted({n // 3, 2 * n // 3, n - 1}, reverse=True)
    for pos in at:
        lines.insert(pos, corrupt(lines[pos - 1], name))
    dirty = with_sidecars(tmp_path, "dirty" + name[1:])
    body = "".join(lines).encode("utf-8", "surrogateescape")
    dirty.write_bytes(gzip.compress(body) if name.endswith(".gz") else body)

    ref = replay(capsys, str(clean))
    assert main(["replay", str(dirty), "--json"]) == 2
    capsys.readouterr()
    r = replay(capsys, str(dirty), "--skip-bad")
    assert r["records_skipped"] == 3
    assert r["frames"] == ref["frames"] == len(frames)
    assert r["commands_sha256"] == ref["commands_sha256"]
    assert [s["line"] for s in r["skipped_records"]] == [p + 1 + i for i, p in enumerate(at[::-1])]


def test_skip_bad_in_a_binary_log_ends_at_the_bad_record(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, frames = short_log(tmp_path, "x.blf", 10.0)
    data = log.read_bytes()
    log.write_bytes(data[: len(data) * 2 // 3])  # truncated: a BLF cannot resync
    assert main(["replay", str(log), "--json"]) == 2
    capsys.readouterr()
    r = replay(capsys, str(log), "--skip-bad")
    assert r["records_skipped"] == 1
    assert 0 < r["frames"] < len(frames)
    assert r["skipped_records"][0]["line"] is None


def test_realtime_replay_onto_a_bus_sends_the_same_commands_at_log_pace(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, frames = short_log(tmp_path, "x.log", 2.0)
    duration = frames[-1].timestamp - frames[0].timestamp
    fast = replay(capsys, str(log), "--out-log", str(tmp_path / "fast.log"))

    received: list[can.Message] = []
    stop = threading.Event()
    with can.Bus(interface="virtual", channel="hil-test", receive_own_messages=False) as peer:

        def listen() -> None:
            while not stop.is_set():
                m = peer.recv(timeout=0.05)
                if m is not None:
                    received.append(m)

        listener = threading.Thread(target=listen)
        listener.start()
        t0 = time.perf_counter()
        try:
            r = replay(
                capsys, str(log), "--realtime", "--interface", "virtual", "--channel", "hil-test"
            )
        finally:
            wall = time.perf_counter() - t0
            time.sleep(0.2)
            stop.set()
            listener.join()
    assert r["realtime"] is True
    assert wall >= 0.9 * duration  # paced, not as fast as possible
    assert r["commands_sha256"] == fast["commands_sha256"]
    assert r["bus"]["errors"] == {} and r["bus"]["suppressed_frames"] == 0
    expected = list(read_log(tmp_path / "fast.log"))
    assert r["bus"]["sent"] == len(expected) == len(received)
    assert [(m.arbitration_id, bytes(m.data)) for m in received] == [
        (m.arbitration_id, bytes(m.data)) for m in expected
    ]


def test_a_bus_is_named_by_its_interface(capsys: pytest.CaptureFixture[str]) -> None:
    # python-can's options: a channel alone would take the interface from python-can's
    # config file, and a replay sends on no bus the user did not name
    assert main(["replay", str(PAPER), "--channel", "vcan0", "--json"]) == 2
    assert "-i/--interface" in capsys.readouterr().err


def test_realtime_pacing_survives_a_bogus_stamp_far_ahead(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One frame stamped 1000 s ahead costs at most MAX_GAP_S of waiting (python-can's
    MessageSync would sleep 60 s, then stop pacing), and the pacing goes on after it."""
    frames = first_frames(2.0)
    bogus = can.Message(
        timestamp=frames[200].timestamp + 1000.0, arbitration_id=0x100, data=frames[0].data
    )
    log = with_sidecars(tmp_path, "x.log")
    write_log(log, [*frames[:200], bogus, *frames[200:]])
    duration = frames[-1].timestamp - frames[0].timestamp
    fast = replay(capsys, str(log))
    t0 = time.perf_counter()
    r = replay(capsys, str(log), "--realtime")
    wall = time.perf_counter() - t0
    # paced (at least the log's duration), and not the 60 s MessageSync would sleep: the
    # upper bound is 10x the measured 2-3 s (the start-up and the pacing of a loaded
    # machine); the waiting itself is checked exactly on a virtual clock below
    assert 0.9 * duration <= wall < 30.0
    assert r["frames_rejected"] == {"timestamp_ahead": 1}
    assert r["commands_sha256"] == fast["commands_sha256"]


class VirtualTime:
    """``time`` as stack/replay.py sees it in the test below: perf_counter is a virtual
    clock and sleep advances it (by exactly what was asked)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.slept: list[float] = []

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_paced_waits_for_a_bogus_stamp_at_most_max_gap_on_a_virtual_clock(
    monkeypatch: pytest.MonkeyPatch, codec: Codec, paper_references: References
) -> None:
    """``paced`` (what --realtime runs) with the real pipeline, on a virtual clock: every
    frame is handed on at its log time, the one stamped 1000 s ahead after MAX_GAP_S past
    the pipeline's clock, and the pacing goes on at the log times after it."""
    clock = VirtualTime()
    monkeypatch.setattr(replay_module, "time", clock)
    frames = first_frames(2.0)
    k = 50  # at 0.3 s: 1.7 s of frames after it, 1 s of them overtaken
    bogus = can.Message(
        timestamp=frames[k].timestamp + 1000.0, arbitration_id=0x100, data=frames[0].data
    )
    pipeline = make_pipeline(Config(), codec, paper_references)
    handed = []
    for f in replay_module.paced([*frames[:k], bogus, *frames[k:]], pipeline.frame_clock):
        handed.append(clock.now)
        pipeline.process(f)
    assert len(handed) == len(frames) + 1
    assert pipeline.rejected == {"timestamp_ahead": 1}
    t0 = frames[0].timestamp
    offsets = [f.timestamp - t0 for f in frames]
    at = [*handed[:k], *handed[k + 1 :]]  # the good frames
    # never early (sleeps shorter than 0.1 ms are skipped), never late on a virtual clock
    assert all(t >= off - 1e-4 for t, off in zip(at, offsets, strict=True))
    assert handed[:k] == pytest.approx(offsets[:k], abs=1e-4)
    # the bogus frame: MAX_GAP_S past the clock (the last good frame's time), no more
    assert handed[k] == pytest.approx(offsets[k - 1] + MAX_GAP_S, abs=1e-9)
    # after it: the frames it overtook at once, the rest at their log times again
    after = list(zip(at[k:], offsets[k:], strict=True))
    overtaken = [t for t, off in after if off <= handed[k]]
    later = [(t, off) for t, off in after if off > handed[k]]
    assert len(overtaken) > 100 and all(t == handed[k] for t in overtaken)
    assert len(later) > 100
    assert all(t == pytest.approx(off, abs=1e-4) for t, off in later)
    assert clock.now == pytest.approx(offsets[-1], abs=1e-4)
    assert max(clock.slept) <= MAX_GAP_S + 1e-9
