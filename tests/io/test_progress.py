"""Progress on stderr: a bar on a terminal, one line every 10 % or every few seconds
elsewhere, nothing on stdout (``--json`` stays one object); ``record`` and ``run``'s
periodic status line."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import REPLAY_DIR, default_sigint
from vehicle_stack.io.progress import Progress, StatusLine, runs_progress, track


class Pipe(io.StringIO):
    def isatty(self) -> bool:
        return False


@pytest.fixture(autouse=True)
def _progress_on(monkeypatch: pytest.MonkeyPatch) -> None:
    """Progress and status lines as a user gets them (tests/conftest.py turns them off)."""
    monkeypatch.delenv("VEHICLE_STACK_PROGRESS", raising=False)


def test_lines_every_tenth_and_a_last_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("VEHICLE_STACK_PROGRESS", raising=False)
    out = Pipe()
    with Progress("replay", 1000, "frames", stream=out, every_s=100.0, quiet_s=0.0) as p:
        for n in range(0, 1001, 50):
            p.update_to(n)
    lines = out.getvalue().splitlines()
    assert lines[0] == "vehicle-stack: replay: 10 % (100 / 1,000 frames), 0 s"
    assert len(lines) == 11  # 10 %, 20 %, ... 100 %, done
    assert lines[-1].startswith("vehicle-stack: replay: done, 1,000 frames in ")


def test_short_work_prints_nothing_and_inner_work_is_silent(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("VEHICLE_STACK_PROGRESS", raising=False)
    out = Pipe()
    with Progress("quick", 10, stream=out) as p:  # done within the 2 s of silence
        p.update_to(10)
    assert out.getvalue() == ""
    outer, of_run = runs_progress("experiment x", 2)
    with outer:
        inner = Progress("simulate", 10, stream=out, quiet_s=0.0)  # inside: off
        inner.update_to(10)
        inner.close()
        of_run(1)(5.0, 10.0)
    assert out.getvalue() == "" and outer.n == 1.5
    assert list(track(range(3), "t")) == [0, 1, 2]


def test_replay_json_is_one_object_on_stdout_with_progress_on_stderr() -> None:
    env = {**os.environ, "VEHICLE_STACK_PROGRESS_S": "0.2"}
    env.pop("VEHICLE_STACK_PROGRESS", None)  # the suite's default is off (tests/conftest.py)
    cmd = [sys.executable, "-m", "vehicle_stack", "replay", str(REPLAY_DIR / "paper-sim.log")]
    proc = subprocess.run([*cmd, "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1
    assert json.loads(proc.stdout)["frames"] == 37299
    lines = proc.stderr.splitlines()
    assert any(" % (" in line and "/ 37,299 frames)" in line for line in lines), proc.stderr
    assert lines[-1].startswith("vehicle-stack: replay: done, 37,299 frames in ")


def test_status_line_reports_counts_and_rate() -> None:
    out = Pipe()
    counts = {"n": 0}

    def line(now: dict, last: dict, dt: float) -> str:
        return f"{now['n']} ({(now['n'] - last['n']) / dt:.0f}/s)"

    status = StatusLine("run", 0.05, lambda: dict(counts), line, stream=out).start()
    for _ in range(10):
        counts["n"] += 10
        time.sleep(0.02)
    status.stop()
    assert status.lines >= 2
    assert out.getvalue().startswith("vehicle-stack: run: ")


def test_record_prints_a_status_line_on_stderr(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(tmp_path / "r.mcap")]
    cmd += ["--listen", "tcp/127.0.0.1:0", "--status-s", "0.3"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    time.sleep(2.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert json.loads(stdout)["messages"] == 0  # stdout: the exit JSON only
    assert "vehicle-stack: record: 0 messages (0/s), 0 written, dropped 0, missed 0" in stderr
