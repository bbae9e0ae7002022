"""The Zenoh publisher: publishing into nothing and into a full queue never blocks; telemetry
off, the health log without Zenoh."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from vehicle_stack.config import Config, TelemetryConfig
from vehicle_stack.errors import InputError
from vehicle_stack.messages import Acceleration
from vehicle_stack.telemetry.publisher import TelemetryPublisher, make_publisher
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint


def test_missing_peer_and_full_queue_never_block() -> None:
    """Publishing into nothing is fine; a full queue drops and counts, never waits."""
    pub = TelemetryPublisher("t", connect=[free_tcp_endpoint()], queue_size=4)
    worst = 0.0
    for i in range(2000):
        t0 = time.perf_counter()
        pub.publish("measurement/imu", Acceleration(i * 0.01, 0.1))
        worst = max(worst, time.perf_counter() - t0)
    pub.close()
    assert pub.dropped > 0
    assert pub.dropped + pub.count == 2000
    # no call waited on Zenoh (a put is ~10 us; one waiting on a connect or a blocked
    # peer would take seconds; a loaded machine may deschedule a call for a while)
    assert worst < 1.0
    pub.publish("measurement/imu", Acceleration(0.0, 0.0))  # after close: a no-op


def test_telemetry_can_be_turned_off(tmp_path: Path) -> None:
    off = Config(telemetry=TelemetryConfig(enabled=False))
    assert make_publisher(off, "t") is None
    # the health log still works without Zenoh: one JSON line per health message
    log = tmp_path / "health.jsonl"
    only_log = make_publisher(off, "t", log)
    assert only_log is not None and only_log.query("vehicle/**") == []
    only_log.publish("health", {"t": 1.5, "state": "RUNNING"})
    only_log.publish("measurement/imu", Acceleration(1.5, 0.0))  # not a health topic
    only_log.close()
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert lines == [
        {
            "topic": "health",
            "payload": {
                "t": 1.5,
                "state": "RUNNING",
                "t_ns": 1_500_000_000,
                "telemetry_dropped": 0,
            },
        }
    ]
    with pytest.raises(InputError, match="health log"):
        make_publisher(off, "t", tmp_path / "no" / "such" / "dir" / "h.jsonl")
    tel = TelemetryConfig(listen=(free_tcp_endpoint(),))
    pub = make_publisher(Config(telemetry=tel), "t")
    assert pub is not None
    pub.close()
