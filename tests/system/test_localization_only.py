"""``replay --record`` of a car whose profile has no command message (localization only):
the MCAP holds the estimate at the configured rate and the health at 1 Hz, on topics named
after the profile, at log times that are the frames' own stamps (ns since the epoch)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import DBC_PATH, REPLAY_DIR, replay_json
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.telemetry.recorder import Recorded, read_mcap

SECONDS = 30.0
RATE_HZ = 4.0  # not the default (10 Hz): the rate is the config's


def _profile(tmp_path: Path) -> Path:
    """The stack's own bus as a car's profile would be: no command, no status message."""
    text = (REPLAY_DIR.parent / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    text = text.split("\n[command]")[0]
    text = text.replace('name = "vehicle_stack"', 'name = "car_without_commands"')
    text = text.replace('dbc = ["../vehicle_stack.dbc"]', f"dbc = [{str(DBC_PATH)!r}]")
    path = tmp_path / "car_without_commands.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_a_localization_only_replay_records_estimates_at_their_rate_in_the_log_s_time(
    tmp_path: Path,
) -> None:
    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        if frames and f.timestamp - frames[0].timestamp > SECONDS:
            break
        frames.append(f)
    log = tmp_path / "drive.log"
    write_log(log, frames)
    config = tmp_path / "stack.toml"
    config.write_text(f"estimate_rate_hz = {RATE_HZ}\n")
    out = tmp_path / "run.mcap"
    result = replay_json(
        log,
        "--profile",
        str(_profile(tmp_path)),
        "--map",
        str(REPLAY_DIR / "paper-sim.map.csv"),
        "--config",
        str(config),
        "--record",
        str(out),
    )
    assert result["control"]["commands"] == 0
    assert result["ran"]["lines"] == [
        "localization only: profile car_without_commands has no command message"
    ]
    assert result["ran"]["estimation"] and result["ran"]["map_aided"]
    by_topic: dict[str, list[Recorded]] = defaultdict(list)
    for m in read_mcap(out):
        by_topic[m.topic].append(m)
    root = "vehicle/car_without_commands/"
    assert all(topic.startswith(root) for topic in by_topic), sorted(by_topic)
    assert root + "command" not in by_topic

    # the estimate at RATE_HZ from the first wheel speed on, and the health at 1 Hz
    wheel_ns = [round(f.timestamp * 1e6) * 1000 for f in frames if f.arbitration_id == 0x100]
    est = np.array([m.log_time for m in by_topic[root + "estimate"]])
    assert est[0] == wheel_ns[0]
    assert est.size == int((wheel_ns[-1] - wheel_ns[0]) / 1e9 * RATE_HZ) + 1 > 100
    assert np.all(np.abs(np.diff(est) - 1e9 / RATE_HZ) < 0.011e9)  # a frame is 10 ms
    health = np.array([m.log_time for m in by_topic[root + "health"]])
    assert health.size == int(SECONDS) + 1
    assert np.all(np.abs(np.diff(health) - 1e9) < 0.011e9)

    # log_time = the frame's own stamp, in ns since the epoch (the log's stamps are)
    wheels = by_topic[root + "measurement/wheel_speed"]
    assert [m.log_time for m in wheels] == wheel_ns
    assert wheel_ns[0] > 1.7e18  # 2026, in ns since the epoch
    payloads = [m.json() for m in wheels]
    assert all(p["t_log_ns"] == m.log_time for p, m in zip(payloads, wheels, strict=True))
    first_ns = round(frames[0].timestamp * 1e6) * 1000
    assert payloads[0]["t_ns"] == wheel_ns[0] - first_ns  # the stack's clock: since then
