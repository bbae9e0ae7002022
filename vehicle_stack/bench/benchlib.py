"""Shared parts of the benchmark scripts: machine and versions, statistics, output.

Every script prints one JSON object whose ``rows`` are its lines of the issue-7 table:
figure, value, baseline (measured in the same run), ratio, target and whether it is met.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from vehicle_stack.config import Config
from vehicle_stack.stack.build import build_pipeline
from vehicle_stack.stack.pipeline import Pipeline
from vehicle_stack.stack.replay import resolve_inputs
from vehicle_stack.telemetry.schemas import key_expr
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint, zenoh_config

REPLAY = Path(__file__).resolve().parents[1] / "data" / "replay"
# the shared data beside a checkout (real logs; read in place)
SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
PAPER_SIM = REPLAY / "paper-sim.log"
HILLY = REPLAY / "hilly-drive.blf"
DISTRIBUTIONS = (
    "numpy",
    "scipy",
    "cantools",
    "python-can",
    "osqp",
    "filterpy",
    "eclipse-zenoh",
    "mcap",
)


def parser(doc: str | None) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller inputs")
    return ap


def stack_pipeline(log: Path, config: Config) -> Pipeline:
    """The stack's pipeline for a bundled drive (its profile, map and route)."""
    inputs = resolve_inputs(log, config)
    assert inputs.route is not None
    return build_pipeline(config, inputs)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, Any]:
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def versions() -> dict[str, str]:
    out = {}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def dist_us(samples_s: Sequence[float]) -> dict[str, float]:
    """Median, p99 and max of timings given in seconds, in microseconds."""
    us = np.asarray(samples_s, dtype=float) * 1e6
    return {
        "p50_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "n": int(us.size),
    }


def row(
    figure: str,
    value: float,
    unit: str,
    baseline_name: str,
    baseline: float | None,
    target: str,
    met: bool | None,
    higher_is_better: bool,
    note: str = "",
) -> dict[str, Any]:
    """One line of the table; ratio > 1 means the stack is better than the baseline."""
    ratio = None
    if baseline is not None and value > 0 and baseline > 0:
        ratio = value / baseline if higher_is_better else baseline / value
    return {
        "figure": figure,
        "value": value,
        "unit": unit,
        "baseline_name": baseline_name,
        "baseline": baseline,
        "ratio": ratio,
        "target": target,
        "meets_target": met,
        "note": note,
    }


def emit(result: dict[str, Any]) -> None:
    """Print the script's JSON, with the niceness it ran at (the suite raises it)."""
    print(json.dumps({**result, "nice": os.nice(0)}))


@contextlib.contextmanager
def bare_recorder(out: Path) -> Iterator[Callable[[str], zenoh.Publisher]]:
    """A ``vehicle-stack record`` process listening on loopback, and a bare zenoh session
    connected to it; yields ``declare(topic)``, a BLOCK publisher per topic, matched by
    the recorder's subscription. On exit the recorder finishes the MCAP file."""
    endpoint = free_tcp_endpoint()
    cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(out)]
    rec = subprocess.Popen([*cmd, "--listen", endpoint], stdout=subprocess.PIPE, text=True)
    session = zenoh.open(zenoh_config(connect=[endpoint]))
    pubs: dict[str, zenoh.Publisher] = {}

    def declare(topic: str) -> zenoh.Publisher:
        if topic not in pubs:
            pub = session.declare_publisher(
                key_expr("bench", topic), congestion_control=zenoh.CongestionControl.BLOCK
            )
            deadline = time.monotonic() + 30.0
            # zenoh 1.x returns a MatchingStatus; its stub says bool
            while not pub.matching_status.matching and time.monotonic() < deadline:  # type: ignore[attr-defined]
                time.sleep(0.02)
            pubs[topic] = pub
        return pubs[topic]

    try:
        yield declare
        time.sleep(1.0)  # the recorder's flush period is 0.5 s
        for pub in pubs.values():
            pub.undeclare()
    finally:
        session.close()
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=60)


def max_state_diff(a: Sequence[tuple[Any, Any]], b: Sequence[tuple[Any, Any]]) -> float:
    """The largest absolute difference of two runs' (x, P) per step (same length)."""
    return max(
        max(float(np.max(np.abs(xa - xb))), float(np.max(np.abs(pa - pb))))
        for (xa, pa), (xb, pb) in zip(a, b, strict=True)
    )
