"""Benchmark: the telemetry path (Zenoh publisher -> recorder process -> MCAP).

Prints one JSON object:

- ``publish``: what one ``publish()`` costs the control thread (enqueue only), wheel-speed
  messages at 1 kHz for ``seconds`` while the publisher thread serializes and puts them
  on Zenoh to a recording recorder process;
- ``bare_put``: the baseline in the same run: the same messages turned into JSON and put
  by a bare zenoh ``Publisher.put`` in the calling thread, to a recorder process too
  (``put`` alone and JSON + put are both timed);
- ``burst``: the highest rate recorded losslessly: ``burst`` messages published as fast as
  the lossless publisher allows, from the first publish until the recorder has written
  all of them (count checked in the MCAP read back).

Usage: ``python -m vehicle_stack.bench.telemetry [--quick]``.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vehicle_stack.bench import benchlib
from vehicle_stack.config import TelemetryConfig
from vehicle_stack.messages import WheelSpeeds
from vehicle_stack.telemetry.recorder import read_mcap
from vehicle_stack.telemetry.schemas import to_payload
from vehicle_stack.telemetry.session import RecordedRun

TOPIC = "measurement/wheel_speed"


def paced(n: int, hz: float, step: Callable[[int], None]) -> None:
    start = time.perf_counter()
    for i in range(n):
        delay = start + i / hz - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        step(i)


def publish_cost(out: Path, n: int) -> dict[str, Any]:
    run = RecordedRun(out, "bench", TelemetryConfig(), lossless=False)
    costs: list[float] = []

    def step(i: int) -> None:
        msg = WheelSpeeds(i / 1000, 10.0, 10.0, 10.0, 10.0)
        t0 = time.perf_counter()
        run.publisher.publish(TOPIC, msg)
        costs.append(time.perf_counter() - t0)

    paced(n, 1000.0, step)
    result = run.finish()
    return {
        **benchlib.dist_us(costs),
        "messages": n,
        "recorded": result["messages"],
        "recorded_in_mcap": len(list(read_mcap(out))),
    }


def bare_put(out: Path, n: int) -> dict[str, Any]:
    """JSON + ``Publisher.put`` in the calling thread, to ``vehicle-stack record``."""
    puts: list[float] = []
    totals: list[float] = []
    with benchlib.bare_recorder(out) as declare:
        pub = declare(TOPIC)

        def step(i: int) -> None:
            t0 = time.perf_counter()
            data = json.dumps(to_payload(WheelSpeeds(i / 1000, 10.0, 10.0, 10.0, 10.0)))
            t1 = time.perf_counter()
            pub.put(data.encode())
            t2 = time.perf_counter()
            puts.append(t2 - t1)
            totals.append(t2 - t0)

        paced(n, 1000.0, step)
    return {
        "put": benchlib.dist_us(puts),
        "json_and_put": benchlib.dist_us(totals),
        "messages": n,
        "recorded_in_mcap": len(list(read_mcap(out))),
    }


def burst(out: Path, n: int) -> dict[str, Any]:
    run = RecordedRun(out, "bench", TelemetryConfig(), lossless=True)
    t0 = time.perf_counter()
    for i in range(n):
        run.publisher.publish(TOPIC, WheelSpeeds(i / 1000, i, 0, 0, 0))
    run.publisher.drain()
    while True:
        stats = run.recorder_stats()
        if stats is not None and stats["written"] >= n:
            break
        time.sleep(0.01)
    wall = time.perf_counter() - t0
    result = run.finish()
    recorded = len(list(read_mcap(out)))
    return {
        "recorded_msgs_per_s": n / wall,
        "messages": n,
        "recorded": result["messages"],
        "recorded_in_mcap": recorded,
        "lossless": recorded == n,
        "wall_s": wall,
    }


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    n = 1000 if args.quick else 5000
    with tempfile.TemporaryDirectory() as tmp:
        pub = publish_cost(Path(tmp) / "a.mcap", n)
        bare = bare_put(Path(tmp) / "b.mcap", n)
        bst = burst(Path(tmp) / "c.mcap", 5000 if args.quick else 50_000)
    rows = [
        benchlib.row(
            "telemetry: publish() cost in the control thread p99, us",
            pub["p99_us"],
            "us",
            "bare Publisher.put p99 (JSON + put)",
            bare["json_and_put"]["p99_us"],
            "<= 10 us per publish",
            pub["p99_us"] <= 10.0,
            False,
            f"p50 {pub['p50_us']:.2f} us vs put {bare['put']['p50_us']:.1f} us, "
            f"JSON + put {bare['json_and_put']['p50_us']:.1f} us",
        ),
        benchlib.row(
            "telemetry: recorder sustained messages/s, 0 loss",
            bst["recorded_msgs_per_s"],
            "msg/s",
            "(none)",
            None,
            ">= 10,000 msg/s lossless",
            bst["recorded_msgs_per_s"] >= 10000 and bst["lossless"],
            True,
            f"{bst['recorded_in_mcap']} of {bst['messages']} in the MCAP",
        ),
    ]
    benchlib.emit(
        {"figure": "telemetry", "publish": pub, "bare_put": bare, "burst": bst, "rows": rows}
    )


if __name__ == "__main__":
    main()
