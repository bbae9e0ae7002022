"""``play --realtime`` in one process and ``run`` in another on the Zenoh plugin bus: the
stack receives every frame played, uses them (the bus stamps them at arrival, paced at
the log's times) and computes its commands from them."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import pytest

from tests.processes import STACK, child_env, free_tcp_endpoint, start_child, wait_for_line
from vehicle_stack.io.logs import read_log, write_log

REPLAY = Path(__file__).resolve().parents[2] / "replay"
SECONDS = 8.0


@pytest.mark.slow
def test_play_drives_run_over_the_zenoh_bus(tmp_path: Path) -> None:
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    part = [f for f in frames if f.timestamp - t0 < SECONDS]
    log = tmp_path / "part.log"
    write_log(log, part)
    config = tmp_path / "stack.toml"
    config.write_text("[telemetry]\nenabled = false\n")
    ep, channel = free_tcp_endpoint(), "t-play-run"
    env = child_env()
    run = start_child(
        [
            *STACK,
            "run",
            "--map",
            str(REPLAY / "paper-sim.map.csv"),
            "--route",
            str(REPLAY / "paper-sim.route.csv"),
            "--config",
            str(config),
            "--status-s",
            "0",
            "--json",
            "-i",
            "zenoh",
            "-c",
            channel,
            "--bus-kwargs",
            f"listen={ep}",
            "wait_s=0",
        ],
        env,
    )
    try:
        wait_for_line(run.stderr, "running on", "run")
        bus = ["-i", "zenoh", "-c", channel, "--bus-kwargs", f"connect={ep}"]
        play = subprocess.run(
            [*STACK, "play", str(log), "--realtime", "--json", *bus],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert play.returncode == 0, play.stderr
        played = json.loads(play.stdout)
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=60)
        assert run.returncode == 0, err
        stack = json.loads(out)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
    assert played["frames"] == played["sent"] == len(part)
    assert played["wall_s"] > SECONDS - 0.5  # paced, not at once
    assert stack["frames"] == len(part)  # every frame played reached the stack
    assert stack["frames_used"] == len(part) and stack["frames_rejected"] == {}
    assert stack["commands"] >= 0.8 * SECONDS / 0.2
