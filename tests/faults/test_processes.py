"""Process faults around the live stack: no Zenoh peer at start, the recorder killed with
kill -9 while the stack runs and started again, SIGTERM to ``vehicle-stack run``.

One run of the real CLI (``run --interface virtual``, the vehicle beside it in the same
process: tests/faults/live_stack.py) with real recorder processes on Zenoh (loopback TCP,
multicast scouting off); the MCAP files are read back with the ``mcap`` reader.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.conftest import REPLAY_DIR, default_sigint
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log
from vehicle_stack.messages import CommandMode
from vehicle_stack.telemetry.recorder import read_mcap, read_mcap_tolerant
from vehicle_stack.telemetry.schemas import topic_of
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint

LIVE_STACK = Path(__file__).with_name("live_stack.py")
TS = Config().mpc.ts_s
NO_PEER_S = 3.0  # the stack runs alone this long before the first recorder starts
AFTER_KILL_S = 2.0  # and on, with no recorder, after the kill

pytestmark = pytest.mark.slow  # one live run with three processes for all: ~15 s


@dataclass
class Proc:
    """A child process with its stderr read into a list as it comes."""

    popen: subprocess.Popen[str]
    err: list[str] = field(default_factory=list)

    @classmethod
    def start(cls, args: list[str]) -> Proc:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        p = cls(
            subprocess.Popen(
                args,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
                preexec_fn=default_sigint,
            )
        )
        assert p.popen.stderr is not None
        stream = p.popen.stderr
        threading.Thread(
            target=lambda: p.err.extend(iter(stream.readline, "")), daemon=True
        ).start()
        return p

    def wait_for(self, text: str, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(text in line for line in self.err):
            assert self.popen.poll() is None, "".join(self.err)
            assert time.monotonic() < deadline, "".join(self.err)
            time.sleep(0.05)


def recorder(out: Path, endpoint: str) -> Proc:
    cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(out)]
    return Proc.start([*cmd, "--connect", endpoint, "--flush-s", "0.2"])


def wait_recording(out: Path, topics: set[str], timeout_s: float = 60.0) -> None:
    """Until the (unfinished) file holds a message of each topic, after a flush."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if out.exists() and topics <= {topic_of(m.topic) for m in read_mcap_tolerant(out)}:
            return
        time.sleep(0.2)
    raise AssertionError(f"{out}: no {topics} recorded in {timeout_s} s")


def command_modes(codec: Codec, frames: list) -> list[tuple[float, CommandMode]]:
    rx = codec.checks_of("VS_FORCE_CMD")
    out = []
    for f in frames:
        if f.arbitration_id == rx.frame_id:
            values = codec.decode(rx, f.data)  # checksum checked
            out.append((f.timestamp, CommandMode(int(values["MODE"]))))
    return out


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("live")
    endpoint = free_tcp_endpoint()
    config = tmp / "stack.toml"
    config.write_text(f'[telemetry]\nlisten = ["{endpoint}"]\n')
    sent = tmp / "sent.log"
    a, b = tmp / "first.mcap", tmp / "second.mcap"
    run = [
        "run",
        "--interface",
        "virtual",
        "--channel",
        f"vs-faults-{os.getpid()}",
        "--map",
        str(REPLAY_DIR / "paper-sim.map.csv"),
        "--route",
        str(REPLAY_DIR / "paper-sim.route.csv"),
        "--config",
        str(config),
        "--json",
    ]
    stack = Proc.start(
        [sys.executable, str(LIVE_STACK), str(REPLAY_DIR / "paper-sim.log"), str(sent), "--", *run]
    )
    procs = [stack]
    try:
        stack.wait_for("running on")
        t_start = time.time()
        time.sleep(NO_PEER_S)  # nobody listens: the stack must not care
        rec_a = recorder(a, endpoint)
        procs.append(rec_a)
        t_rec_a = time.time()
        wait_recording(a, {"command", "health"})
        os.kill(rec_a.popen.pid, signal.SIGKILL)
        rec_a.popen.wait()
        t_kill = time.time()
        time.sleep(AFTER_KILL_S)
        rec_b = recorder(b, endpoint)
        procs.append(rec_b)
        wait_recording(b, {"command", "health"})
        time.sleep(1.0)
        stack.popen.send_signal(signal.SIGTERM)
        stack_out, _ = stack.popen.communicate(timeout=60)
        time.sleep(0.5)  # the last messages to reach the recorder
        rec_b.popen.send_signal(signal.SIGINT)
        rec_out, _ = rec_b.popen.communicate(timeout=60)
    finally:
        for p in procs:
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()
    return {
        "stack_rc": stack.popen.returncode,
        "stack_json": json.loads(stack_out),
        "stack_err": "".join(stack.err),
        "recorder_rc": rec_b.popen.returncode,
        "recorder_json": json.loads(rec_out.strip().splitlines()[-1]),
        "sent": list(read_log(sent)),
        "first": a,
        "second": b,
        "t_start": t_start,
        "t_rec_a": t_rec_a,
        "t_kill": t_kill,
    }


def test_sigterm_sends_the_safe_command_and_exits_cleanly(live_run: dict) -> None:
    assert live_run["stack_rc"] == 0, live_run["stack_err"]
    assert "Traceback" not in live_run["stack_err"]
    summary = live_run["stack_json"]
    assert summary["frames"] == summary["frames_used"] + sum(summary["frames_rejected"].values())
    modes = command_modes(Codec(load_profile("vehicle_stack")), live_run["sent"])
    assert modes[-1][1] == CommandMode.SAFE_COAST  # the last frame sent: the safe stop
    assert summary["commands"] == len(modes)


def test_the_stack_runs_with_no_peer_and_through_the_kill(live_run: dict) -> None:
    """Commands went out before any recorder existed, and the control period held across
    the recorder's start, its kill -9 and its restart."""
    modes = command_modes(Codec(load_profile("vehicle_stack")), live_run["sent"])
    times = [t for t, _ in modes]
    assert any(t < live_run["t_rec_a"] for t in times)
    tracking = [t for t, m in modes[:-1] if m == CommandMode.TRACKING]
    assert len(tracking) >= (live_run["t_kill"] - live_run["t_start"]) / TS * 0.8
    gap, at = max((b - a, a) for a, b in itertools.pairwise(times))
    # wall clock on a shared machine: measured at most 0.21 s (one period, 0.2 s), asserted
    # with 10x margin; the 3-period watchdog itself is checked in simulated time
    assert gap < 10 * 0.21, (gap, at - live_run["t_start"])


def test_killed_recorder_file_is_readable_and_the_restarted_one_resumes(live_run: dict) -> None:
    first = read_mcap_tolerant(live_run["first"])
    topics = {topic_of(m.topic) for m in first}
    assert {"command", "health", "estimate"} <= topics
    second = list(read_mcap(live_run["second"]))  # finished: the official reader, summary
    assert live_run["recorder_rc"] == 0 and live_run["recorder_json"]["messages"] == len(second)
    # resumed with nothing lost between: the restarted recorder gets the publishers' cache
    # (telemetry.md#recorder), so its file starts at or before the first one's last flush
    # and the two together hold every command; it ends with the stack's safe stop
    assert min(m.log_time for m in second) <= max(m.log_time for m in first)
    cmd_ns = sorted({m.log_time for m in [*first, *second] if m.topic.endswith("/command")})
    assert max(b - a for a, b in itertools.pairwise(cmd_ns)) < 0.5e9  # 5 Hz: no gap
    last_cmd = [m for m in second if m.topic.endswith("/command")][-1]
    assert json.loads(last_cmd.data)["mode"] == "SAFE_COAST"
