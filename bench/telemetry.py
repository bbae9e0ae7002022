"""Benchmark: the telemetry path (Zenoh publisher -> recorder process -> MCAP).

Prints one JSON object:

- ``publish_us_p50`` / ``publish_us_p99`` / ``publish_us_max``: what one ``publish()`` costs
  the control thread (enqueue only), wheel-speed messages at 1 kHz for ``--seconds`` while
  the publisher thread serializes and puts them on Zenoh to a recording recorder.
- ``recorded_msgs_per_s``: the highest rate recorded losslessly here: ``--burst`` messages
  published as fast as the lossless publisher allows, from the first publish until the
  recorder has written all of them (count checked in the MCAP).

Usage: ``python bench/telemetry.py [--seconds S] [--burst N]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from vehicle_stack.config import TelemetryConfig
from vehicle_stack.messages import WheelSpeeds
from vehicle_stack.telemetry.recorder import read_mcap
from vehicle_stack.telemetry.session import RecordedRun


def publish_cost(out: Path, seconds: float) -> dict[str, float]:
    run = RecordedRun(out, "bench", TelemetryConfig(), lossless=False)
    costs = []
    n = round(1000 * seconds)
    start = time.perf_counter()
    for i in range(n):
        delay = start + i / 1000 - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        msg = WheelSpeeds(i / 1000, 10.0, 10.0, 10.0, 10.0)
        t0 = time.perf_counter_ns()
        run.publisher.publish("measurement/wheel_speed", msg)
        costs.append(time.perf_counter_ns() - t0)
    result = run.finish()
    us = np.asarray(costs) / 1e3
    return {
        "publish_us_p50": float(np.percentile(us, 50)),
        "publish_us_p99": float(np.percentile(us, 99)),
        "publish_us_max": float(us.max()),
        "publish_messages": n,
        "publish_recorded": result["messages"],
    }


def burst(out: Path, n: int) -> dict[str, float]:
    run = RecordedRun(out, "bench", TelemetryConfig(), lossless=True)
    t0 = time.perf_counter()
    for i in range(n):
        run.publisher.publish("measurement/wheel_speed", WheelSpeeds(i / 1000, i, 0, 0, 0))
    run.publisher.drain()
    while True:
        stats = run.recorder_stats()
        if stats is not None and stats["written"] >= n:
            break
        time.sleep(0.01)
    wall = time.perf_counter() - t0
    result = run.finish()
    recorded = len(list(read_mcap(out)))
    assert recorded == result["messages"] == n, (recorded, result)
    return {"recorded_msgs_per_s": n / wall, "burst_messages": n, "burst_wall_s": wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--burst", type=int, default=50_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out: dict[str, float] = {}
        out.update(publish_cost(Path(tmp) / "a.mcap", args.seconds))
        out.update(burst(Path(tmp) / "b.mcap", args.burst))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
