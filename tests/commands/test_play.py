"""``vehicle-stack play``: every frame of a log on the named bus, in order, as the log
has it; ``--realtime`` at the log's times (a long pause plays as about 1 s); ``--loop``."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import can
import pytest

from vehicle_stack.cli import main
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.stack.play import play

PAPER_LOG = Path(__file__).resolve().parents[2] / "replay" / "paper-sim.log"


def drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (msg := bus.recv(timeout=0.2)) is not None:
        out.append(msg)
    return out


def same(a: can.Message, b: can.Message) -> bool:
    return (
        a.arbitration_id == b.arbitration_id
        and a.is_extended_id == b.is_extended_id
        and bytes(a.data) == bytes(b.data)
        and a.dlc == b.dlc
    )


def test_play_sends_every_frame_of_the_log_in_order_on_the_named_bus(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = list(read_log(PAPER_LOG))[:3000]
    log = tmp_path / "part.log"
    write_log(log, frames)
    rx = can.Bus(interface="virtual", channel="vs-play", rx_queue_size=0)
    other = can.Bus(interface="virtual", channel="vs-play-other")
    try:
        assert main(["play", str(log), "-i", "virtual", "-c", "vs-play", "--json"]) == 0
        got = drain(rx)
        assert drain(other) == []  # only the named bus
    finally:
        rx.shutdown()
        other.shutdown()
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == result["sent"] == len(frames) == len(got)
    assert result["passes"] == 1 and result["not_sent"] == 0
    assert all(same(a, b) for a, b in zip(frames, got, strict=True))


def test_realtime_paces_at_log_times_and_a_long_pause_plays_as_about_one_second(
    tmp_path: Path,
) -> None:
    def msg(t: float, i: int) -> can.Message:
        return can.Message(timestamp=t, arbitration_id=0x100 + i, data=bytes([i]))

    # 1 s of frames every 50 ms, a 30 s pause, 2 s more
    frames = [msg(100.0 + 0.05 * i, i) for i in range(21)]
    frames += [msg(131.0 + 0.05 * i, 21 + i) for i in range(41)]
    log = tmp_path / "pause.log"
    write_log(log, frames)
    rx = can.Bus(interface="virtual", channel="vs-play-rt", rx_queue_size=0)
    tx = can.Bus(interface="virtual", channel="vs-play-rt")
    try:
        t0 = time.perf_counter()
        stats = play(lambda: read_log(log), tx, realtime=True)
        wall = time.perf_counter() - t0
        got = drain(rx)
    finally:
        rx.shutdown()
        tx.shutdown()
    assert [m.arbitration_id for m in got] == [m.arbitration_id for m in frames]
    assert stats.frames == len(frames) and stats.monitor.sent == len(frames)
    # 1.0 s, at most 1 s for the pause, then as the stack's clock takes the frames after
    # it: ahead of the clock until 20 in a row confirm the jump (sent at once), then paced
    # again (1 s); never the 30 s
    assert 2.7 < wall < 6.0
    # the first second is paced: the receive times span it
    span = got[20].timestamp - got[0].timestamp
    assert 0.9 < span < 2.0


def test_loop_plays_again_until_stopped(tmp_path: Path) -> None:
    frames = [can.Message(timestamp=float(i), arbitration_id=i, data=b"") for i in range(50)]
    log = tmp_path / "short.log"
    write_log(log, frames)
    rx = can.Bus(interface="virtual", channel="vs-play-loop", rx_queue_size=0)
    tx = can.Bus(interface="virtual", channel="vs-play-loop")
    stop = threading.Event()
    passes = 0

    def source() -> list[can.Message]:
        nonlocal passes
        passes += 1
        if passes == 4:
            stop.set()
        return list(read_log(log))

    try:
        stats = play(source, tx, loop=True, stop=stop)
        got = drain(rx)
    finally:
        rx.shutdown()
        tx.shutdown()
    assert stats.passes == 3 and len(got) == 3 * 50 == stats.frames
    assert [m.arbitration_id for m in got] == list(range(50)) * 3
