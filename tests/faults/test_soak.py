"""Soak: a long drive replayed at full speed through one pipeline.

Memory (tracemalloc, after the first minute, garbage collected), the per-frame CPU time
p99 of the first against the last minute of the drive's clock, and the counts. CI replays
the bundled paper-sim drive (4 minutes); ``VEHICLE_STACK_LONG_TESTS=1`` simulates one hour
of urban driving (traffic speeds and signals on the paper's polynomial road, the
hilly-drive sensors), writes it to a BLF and replays that.

The pipeline keeps per-command history for the replay's metrics (every ForceCommand, its
solve time, the position errors at the reference frames): measured 450-520 bytes per
control tick, 8.1 MB over the hour (9.3 MB per hour extrapolated from the 4 minutes). The
test checks that memory grows by no more than that history, and prints the hourly rate.
"""

from __future__ import annotations

import gc
import os
import threading
import time
import tracemalloc
from dataclasses import dataclass, replace
from pathlib import Path

import can
import numpy as np
import pytest

from tests.conftest import REPLAY_DIR, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_route
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.planning.reference import References
from vehicle_stack.planning.route import Route
from vehicle_stack.sim.run import drive, sensor_frames
from vehicle_stack.sim.scenarios import Scenario, build_scenario, paper_sim_road, traffic_route
from vehicle_stack.stack.live import open_bus, run_loop
from vehicle_stack.stack.pipeline import Pipeline

LONG = os.environ.get("VEHICLE_STACK_LONG_TESTS") == "1"
HISTORY_BYTES_PER_TICK = 700  # measured 450-520 (ForceCommand, solve time, errors)
SLACK_BYTES = 1_000_000


@dataclass(frozen=True)
class Soak:
    frames: int
    duration_s: float
    growth_bytes: int  # from the end of the first minute to the end, after gc
    ticks_after_first_minute: int
    p99_first_us: float
    p99_last_us: float
    commands: int

    @property
    def growth_mb_per_hour(self) -> float:
        return self.growth_bytes / 1e6 * 3600.0 / (self.duration_s - 60.0)


def soak(log: Path, route: Route, grade_map: GradeMap, n_max: int) -> Soak:
    cfg = Config()
    pipeline = make_pipeline(
        cfg, Codec(load_profile("vehicle_stack")), References(route, grade_map)
    )
    lat = np.zeros(n_max)
    clock = np.zeros(n_max)
    n, ticks_at_minute, base = 0, 0, 0
    gc.collect()
    tracemalloc.start()
    try:
        for frame in read_log(log):
            t0 = time.thread_time_ns()
            pipeline.process(frame)
            lat[n] = time.thread_time_ns() - t0
            clock[n] = pipeline.clock
            n += 1
            if not base and pipeline.clock >= 60.0:
                gc.collect()
                base, ticks_at_minute = (
                    tracemalloc.get_traced_memory()[0],
                    len(pipeline.control.commands),
                )
        gc.collect()
        end = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert pipeline.frames == n == pipeline.used + sum(pipeline.rejected.values())
    assert pipeline.rejected == {} and pipeline.monitor.events == {}
    lat, clock = lat[:n] / 1e3, clock[:n]
    first, last = lat[clock < 60.0], lat[clock > clock[-1] - 60.0]
    return Soak(
        frames=n,
        duration_s=float(clock[-1]),
        growth_bytes=end - base,
        ticks_after_first_minute=len(pipeline.control.commands) - ticks_at_minute,
        p99_first_us=float(np.percentile(first, 99)),
        p99_last_us=float(np.percentile(last, 99)),
        commands=len(pipeline.control.commands),
    )


def check(result: Soak) -> None:
    ts = Config().mpc.ts_s
    assert abs(result.commands - result.duration_s / ts) <= 2  # one per period, none lost
    # flat but for the documented history
    history = result.ticks_after_first_minute * HISTORY_BYTES_PER_TICK
    assert result.growth_bytes <= history + SLACK_BYTES, result
    # the last minute is no slower than the first: the CPU time of this thread per frame
    # (wall time would count what other jobs of a loaded machine take); 10x, as the cost
    # of a frame growing with the history would be far more over the hour
    assert result.p99_last_us <= 10.0 * result.p99_first_us, result


@pytest.mark.slow
def test_soak_bundled_drive_4_min() -> None:
    route = load_route(REPLAY_DIR / "paper-sim.route.csv")
    gm = load_grade_map(REPLAY_DIR / "paper-sim.map.csv")
    result = soak(REPLAY_DIR / "paper-sim.log", route, gm, 40_000)
    assert result.frames == 37_299 and result.duration_s > 230.0
    check(result)


def one_hour_scenario(seed: int = 11) -> Scenario:
    """The ``flat`` scenario's sensors on 45 km of traffic route over the paper's road."""
    rng = np.random.default_rng(seed)
    route, dwell = traffic_route(45_000.0, rng)
    road = paper_sim_road(45_500.0)
    flat = build_scenario("flat", seed)
    return replace(flat, name="soak", road=road, prior_map=road, route=route, dwell_s=dwell)


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="one hour of driving: VEHICLE_STACK_LONG_TESTS=1")
def test_soak_one_hour(tmp_path: Path) -> None:
    scenario = one_hour_scenario()
    assert scenario.route is not None
    log = tmp_path / "hour.blf"
    frames = sensor_frames(scenario, drive(scenario), Codec(load_profile("vehicle_stack")))
    n = write_log(log, frames)
    del frames
    result = soak(log, scenario.route, scenario.prior_map, n + 10)
    print(result, f"{result.growth_mb_per_hour:.2f} MB per hour")
    assert result.frames == n and result.duration_s > 3590.0
    check(result)


# ------------------------------------------------------------------------ live, full load
BUS_LOAD_FPS = 4000  # 500 kbit/s of 8-byte standard frames (~125 bits each with stuffing)


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class TimedPipeline(Pipeline):
    """The pipeline, recording for each frame its age when handled (rx stamp to done)."""

    ages: np.ndarray
    clocks: np.ndarray
    n: int = 0

    def process(self, frame: can.Message) -> list[can.Message]:
        out = super().process(frame)
        if self.n < self.ages.size:
            self.ages[self.n] = time.time() - frame.timestamp
            self.clocks[self.n] = self.clock
            self.n += 1
        return out


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="10 minutes live: VEHICLE_STACK_LONG_TESTS=1")
def test_live_10_min_at_full_bus_load() -> None:
    """The first 10 minutes of the bundled hilly drive in real time on a python-can
    virtual bus, filled up to 4000 frames/s with other ids: the loop keeps up (no backlog:
    the latency p99 of the last minute as the first's), RSS stays flat, every frame is
    counted."""
    minutes = float(os.environ.get("VEHICLE_STACK_LIVE_MINUTES", "10"))
    log = REPLAY_DIR / "hilly-drive.blf"
    route = load_route(REPLAY_DIR / "hilly-drive.route.csv")
    gm = load_grade_map(REPLAY_DIR / "hilly-drive.map.csv")
    pipeline = TimedPipeline(
        Config(), Codec(load_profile("vehicle_stack")), gm, References(route, gm)
    )
    n_max = int(BUS_LOAD_FPS * 60 * minutes * 1.1)
    # written through now, so that their pages are resident before RSS is watched
    pipeline.ages, pipeline.clocks = np.full(n_max, np.nan), np.full(n_max, np.nan)
    channel = f"vs-soak-{os.getpid()}"
    stack_bus = open_bus("virtual", channel)
    peer = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    loop = threading.Thread(target=run_loop, args=(stack_bus, pipeline, stop))
    rng = np.random.default_rng(5)
    filler = [
        can.Message(arbitration_id=int(i), data=rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
        for i in rng.integers(0x400, 0x7FF, size=256)
    ]
    drive = iter(read_log(log))
    first = next(drive)
    sent, rss = 0, []
    loop.start()
    start = time.perf_counter()
    try:
        nxt = first
        k = 0
        while (now := time.perf_counter() - start) < 60.0 * minutes:
            while nxt.timestamp - first.timestamp <= now:  # the drive, in real time
                peer.send(nxt)
                sent += 1
                nxt = next(drive)
            target = int(now * (BUS_LOAD_FPS - 160))  # and the rest of the bus
            while k < target:
                peer.send(filler[k % len(filler)])
                sent += 1
                k += 1
            if not rss or now - rss[-1][0] >= 10.0:
                rss.append((now, rss_bytes()))
            time.sleep(0.002)
    finally:
        time.sleep(1.0)  # the last frames through the loop
        stop.set()
        loop.join(timeout=10.0)
        stack_bus.shutdown()
        peer.shutdown()
    assert pipeline.frames == sent == pipeline.used + sum(pipeline.rejected.values())
    # the filler is unknown; on a starved machine the virtual bus may stamp a frame and
    # queue it only after the loop's idle poll moved the clock past it (live clock race)
    late = pipeline.rejected["timestamp_backwards"]
    assert set(pipeline.rejected) <= {"unknown_id", "timestamp_backwards"}
    assert late <= 1e-3 * sent, late
    ages, clocks = pipeline.ages[: pipeline.n], pipeline.clocks[: pipeline.n]
    minute = (clocks // 60.0).astype(int)
    p99 = [float(np.percentile(ages[minute == m], 99)) for m in range(int(minute[-1]) + 1)]
    p99_first, p99_last = p99[0], p99[-1]
    base = next(b for t, b in rss if t >= 60.0)
    growth = max(b for _, b in rss) - base
    print(
        f"live {minutes} min at {sent / (60 * minutes):.0f} frames/s: latency p99 first "
        f"{p99_first * 1e3:.2f} ms, last {p99_last * 1e3:.2f} ms; "
        f"RSS growth {growth / 1e6:.1f} MB; rejected {dict(pipeline.rejected)}; "
        f"commands {len(pipeline.control.commands)}; "
        f"p99 per minute (ms) {[round(x * 1e3, 1) for x in p99]}"
    )
    # wall-clock latency on a machine shared by other jobs: measured p99 1-7 ms in the first
    # minute and 1-34 ms in the last over two runs, so 10x; a loop falling behind would
    # build a backlog, ages growing minute by minute without bound
    assert p99_last <= 10.0 * p99_first + 0.01
    assert float(np.max(ages)) < 1.0
    assert growth < 10e6
