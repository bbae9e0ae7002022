"""The MCAP recorder (another process, or in-process): lossless at 200 messages/s (with a
second Zenoh session receiving too), kill -9, SIGTERM, rotation. Real Zenoh sessions on
loopback ports free per test, multicast scouting off; MCAP read back with the official
``mcap`` reader."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

from vehicle_stack.config import TelemetryConfig
from vehicle_stack.messages import Acceleration, WheelSpeeds
from vehicle_stack.telemetry.publisher import TelemetryPublisher
from vehicle_stack.telemetry.recorder import Recorder, read_mcap, read_mcap_tolerant
from vehicle_stack.telemetry.schemas import TOPICS, topic_of
from vehicle_stack.telemetry.session import RecordedRun
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint, zenoh_config

WAIT_S = 60.0  # for what a loaded machine may delay; the tests go on as soon as it came


def _paced(n: int, rate_hz: float, send: Callable[[int, float], None]) -> None:
    """send(i, t) for i in range(n), at rate_hz (t = i / rate_hz)."""
    start = time.perf_counter()
    for i in range(n):
        delay = start + i / rate_hz - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        send(i, i / rate_hz)


def _publish_paced(pub: TelemetryPublisher, n: int, rate_hz: float) -> None:
    """Message i: wheel speeds (even i) or IMU (odd i) with i in a field, at rate_hz."""

    def send(i: int, t: float) -> None:
        if i % 2 == 0:
            pub.publish("measurement/wheel_speed", WheelSpeeds(t, float(i), 0.0, 0.0, 0.0))
        else:
            pub.publish("measurement/imu", Acceleration(t, float(i)))

    _paced(n, rate_hz, send)


def _lossless(tmp_path: Path, seconds: float) -> None:
    n = round(200 * seconds)
    out = tmp_path / "lossless.mcap"
    run = RecordedRun(out, "test", TelemetryConfig(), lossless=False)
    # A second Zenoh session with its own listen and connect endpoints (as if on a
    # second computer) receives the telemetry too.
    second: list[str] = []
    other = zenoh.open(zenoh_config(listen=[free_tcp_endpoint()], connect=[run.endpoint]))
    sub = other.declare_subscriber("vehicle/**", lambda s: second.append(str(s.key_expr)))
    # declared after the subscriber, on the same session: once the publisher's session gets
    # an answer from it, the subscription has arrived there too (however slow the machine)
    probe = other.declare_queryable("test/second", lambda q: q.reply(q.key_expr, b"here"))
    try:
        assert run.publisher.wait_matched(WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while not run.publisher.query("test/second") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert run.publisher.query("test/second") == [b"here"]
        _publish_paced(run.publisher, n, 200.0)
        result = run.finish()
    finally:
        probe.undeclare()
        sub.undeclare()
        other.close()
        if run.proc.poll() is None:  # a failure above: leave no recorder behind
            run.proc.kill()
            run.publisher.close(drain=False)
    assert result["publish_dropped"] == 0 and result["recorder_dropped"] == 0
    assert result["published"] == result["messages"] == n
    msgs = list(read_mcap(out))
    assert len(msgs) == n
    seq = [
        m.json()["fl"] if m.topic.endswith("wheel_speed") else m.json()["a_sensor"] for m in msgs
    ]
    assert seq == [float(i) for i in range(n)]  # every message once, in order
    assert [m.log_time for m in msgs] == [round(i / 200.0 * 1e9) for i in range(n)]
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == n
        assert {c.topic for c in summary.channels.values()} == {
            "vehicle/test/measurement/wheel_speed",
            "vehicle/test/measurement/imu",
        }
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert len(second) == n


@pytest.mark.slow
def test_recorder_is_lossless_at_200_per_s(tmp_path: Path) -> None:
    _lossless(tmp_path, 10.0)


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("VEHICLE_STACK_LONG_TESTS") != "1",
    reason="60 s: run with VEHICLE_STACK_LONG_TESTS=1 (the suite stays under ~5 min)",
)
def test_recorder_is_lossless_at_200_per_s_for_60_s(tmp_path: Path) -> None:
    _lossless(tmp_path, 60.0)


def test_kill_9_keeps_everything_up_to_the_last_flush(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    run = RecordedRun(out, "test", TelemetryConfig(), lossless=False, flush_s=0.2)
    try:
        assert run.publisher.wait_matched(WAIT_S)
        _publish_paced(run.publisher, 1000, 2000.0)
        run.publisher.drain()
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            stats = run.recorder_stats()
            if stats is not None and stats["written"] == 1000:
                break
            time.sleep(0.05)
        # until a flush has put them all in the file (every flush_s; a loaded machine may
        # run the recorder late, so the test waits for the flush instead of timing it)
        while len(read_mcap_tolerant(out)) < 1000 and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(run.proc.pid, signal.SIGKILL)
        run.proc.wait()
    finally:
        run.publisher.close(drain=False)
    msgs = read_mcap_tolerant(out)
    assert [m.log_time for m in msgs] == [round(i / 2000.0 * 1e9) for i in range(1000)]
    # a file cut in the middle of a record is read up to that record
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(out.read_bytes()[: out.stat().st_size - 7])
    assert 0 < len(read_mcap_tolerant(cut)) <= 1000


def test_recorder_exit_json_on_sigterm(tmp_path: Path) -> None:
    out = tmp_path / "empty.mcap"
    run = RecordedRun(out, "test", TelemetryConfig())
    run.proc.send_signal(signal.SIGTERM)
    stdout, _ = run.proc.communicate(timeout=WAIT_S)
    run.publisher.close()
    assert run.proc.returncode == 0
    assert json.loads(stdout) == {
        "messages": 0,
        "topics": {},
        "dropped": 0,
        "missed": 0,
        "recovered": 0,
        "gaps": [],
        "out": str(out),
        "files": [str(out)],
    }
    assert list(read_mcap(out)) == []


def test_recorder_rotates_files_by_size(tmp_path: Path) -> None:
    """In-process recorder (the same class the command runs): every file is finished with
    its summary, and the files together hold every message once, in order."""
    endpoint = free_tcp_endpoint()
    pub = TelemetryPublisher("test", listen=[endpoint])
    rec = Recorder(tmp_path / "long.mcap", connect=[endpoint], flush_s=0.1, rotate_mb=0.005)
    writer = threading.Thread(target=rec.run)
    writer.start()
    try:
        assert pub.wait_matched(WAIT_S)
        _publish_paced(pub, 3000, 3000.0)
        pub.drain()
        deadline = time.monotonic() + WAIT_S
        while rec.received < 3000 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        rec.stop()
        writer.join()
        pub.close()
    assert len(rec.files) >= 3 and rec.files[1].name == "long.001.mcap"
    times: list[int] = []
    for f in rec.files:
        with f.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics is not None
        msgs = list(read_mcap(f))
        assert summary.statistics.message_count == len(msgs)
        times += [m.log_time for m in msgs]
    assert times == [round(i / 3000.0 * 1e9) for i in range(3000)]


def _publish_on_every_topic(pub: TelemetryPublisher, n: int, rate_hz: float) -> None:
    """Message i (wheel speeds with i in ``fl``) on each of the stack's topics, at rate_hz."""

    def send(i: int, t: float) -> None:
        for topic in TOPICS:
            pub.publish(topic, WheelSpeeds(t, float(i), 0.0, 0.0, 0.0))

    _paced(n, rate_hz, send)


def test_a_recorder_joining_a_running_stack_records_every_topic_from_its_first_message(
    tmp_path: Path,
) -> None:
    """The stack publishes on its topics for a while, then a recorder joins: every topic's
    first messages come from the publishers' cache, none lost, none twice (Zenoh's advanced
    subscriber alone dropped some topics' history when their live messages came first:
    recorder.py). Three joins, for a race that showed in about one in three."""
    endpoint = free_tcp_endpoint()
    for join in range(3):
        pub = TelemetryPublisher("test", listen=[endpoint], lossless=True)
        out = tmp_path / f"join{join}.mcap"
        try:
            _publish_on_every_topic(pub, 100, 100.0)  # 1 s before the recorder exists
            rec = Recorder(out, connect=[endpoint])
            writer = threading.Thread(target=rec.run)
            writer.start()
            _publish_on_every_topic(pub, 100, 100.0)  # 1 s more with it: i from 0 again
            pub.drain()
            deadline = time.monotonic() + WAIT_S
            while rec.stats()["written"] < 200 * len(TOPICS) and time.monotonic() < deadline:
                time.sleep(0.05)
            rec.stop()
            writer.join()
        finally:
            pub.close(drain=False)
        by_topic: dict[str, list[float]] = {}
        for m in read_mcap(out):
            by_topic.setdefault(topic_of(m.topic), []).append(m.json()["fl"])
        expected = sorted(float(i % 100) for i in range(200))
        assert {t: sorted(v) for t, v in by_topic.items()} == dict.fromkeys(TOPICS, expected)


def _alive(pid: int) -> bool:
    """The process runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def test_a_recorder_whose_parent_dies_finishes_its_file_and_exits(tmp_path: Path) -> None:
    """``--parent-pid`` (what ``replay --record`` passes): the parent dies at once, with no
    clean-up of its own (``os._exit``, as under SIGKILL); the recorder, re-parented, sees
    it, finishes its MCAP (summary and index: the official reader opens it) and exits."""
    out = tmp_path / "orphan.mcap"
    code = (
        "import os, subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-m', 'vehicle_stack', 'record', '--out', "
        f"{str(out)!r}, '--connect', {free_tcp_endpoint()!r}, '--status-s', '0', "
        "'--parent-pid', str(os.getpid())], stdout=subprocess.DEVNULL)\n"
        "print(p.pid, flush=True)\n"
        "os._exit(0)\n"
    )
    parent = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=WAIT_S
    )
    pid = int(parent.stdout)
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and _alive(pid):
        time.sleep(0.2)
    assert not _alive(pid), f"recorder {pid} still running with its parent gone"
    assert list(read_mcap(out)) == []
