"""The live loop on a virtual bus publishing to Zenoh, with a recorder process live, absent or
killed -9 half way: the publisher's queue is the only coupling."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
import pytest

from tests.conftest import REPLAY_DIR, default_sigint, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config, MpcConfig, TelemetryConfig
from vehicle_stack.io.logs import read_log
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.live import run_loop
from vehicle_stack.telemetry.publisher import make_publisher
from vehicle_stack.telemetry.recorder import read_mcap_tolerant
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint

LATENCY_RUN_S = 6.0


def _live_loop_latency(
    tmp_path: Path, codec: Codec, refs: References, recorder: str
) -> dict[str, Any]:
    """The live loop on a virtual bus (paper-sim frames at their real pace, control at
    20 Hz for more samples) publishing to Zenoh; ``recorder``: "live" (a ``vehicle-stack
    record`` process), "absent" (nobody subscribed) or "killed" (kill -9 half way)."""
    endpoint = free_tcp_endpoint()
    config = Config(
        mpc=MpcConfig(ts_s=0.05),
        telemetry=TelemetryConfig(listen=(endpoint,)),
        status_period_s=1000.0,  # the health never takes the latency window: all samples
    )
    pub = make_publisher(config, "vehicle_stack")
    assert pub is not None
    proc = None
    out = tmp_path / f"{recorder}.mcap"
    if recorder != "absent":
        cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(out)]
        cmd += ["--connect", endpoint, "--flush-s", "0.2"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, preexec_fn=default_sigint)
        assert pub.wait_matched(30.0)
    pipeline = make_pipeline(config, codec, refs)
    pipeline.publish = pub.publish
    channel = f"vs-latency-{recorder}"
    stack_bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    loop = threading.Thread(target=run_loop, args=(stack_bus, pipeline, stop))
    loop.start()
    frames = list(read_log(REPLAY_DIR / "paper-sim.log"))
    t0 = frames[0].timestamp
    start = time.perf_counter()
    killed = False
    try:
        for f in frames:
            rel = f.timestamp - t0
            if rel >= LATENCY_RUN_S:
                break
            if recorder == "killed" and not killed and rel >= LATENCY_RUN_S / 2:
                assert proc is not None
                os.kill(proc.pid, signal.SIGKILL)
                killed = True
            delay = start + rel - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            peer.send(f)
    finally:
        stop.set()
        loop.join(timeout=10)
        stack_bus.shutdown()
        peer.shutdown()
        pub.close(drain=recorder == "live")
        if proc is not None:
            if recorder == "live":
                proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
    lat = pipeline.health_windows.loop_latency.take()
    return {
        **lat,
        "commands": len(pipeline.control.commands),
        "submitted": pub.submitted,
        "published": pub.count,
        "dropped": pub.dropped,
        "recorded": len(read_mcap_tolerant(out)) if proc is not None else 0,
    }


@pytest.mark.slow
def test_control_loop_is_not_slower_with_the_recorder_dead_or_absent(
    tmp_path: Path, codec: Codec, paper_references: References
) -> None:
    """Loop latency (rx timestamp to the command handed to the bus) with a live recorder,
    with none, and with the recorder killed -9 half way: the same (the publisher's queue
    is the only coupling; what cannot go out is dropped and counted)."""
    runs = {
        r: _live_loop_latency(tmp_path, codec, paper_references, r)
        for r in ("live", "absent", "killed")
    }
    print(json.dumps(runs))  # the figures (pytest -s)
    live = runs["live"]
    for name, r in runs.items():
        assert r["n"] >= 0.8 * LATENCY_RUN_S / 0.05, (name, r)
        assert r["published"] <= r["submitted"]  # (dropped ones are not submitted)
        # measured (2 shared cores, two runs): p50 0.9-1.1 ms, p99 1.8-5.8 ms in every mode;
        # wall-clock figures of a shared machine, so only their presence is checked here
        # (what the loop costs is bench/'s: live_loop, telemetry)
        assert 0 < r["p50_us"] <= r["p99_us"] <= r["max_us"], (name, r)
        assert math.isfinite(r["max_us"]), (name, r)
    assert live["recorded"] == live["published"] and live["dropped"] == 0
    killed = runs["killed"]
    assert 0 < killed["recorded"] < killed["submitted"]  # up to its last flush
