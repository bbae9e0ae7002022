"""The live loop on a python-can virtual bus: frames in, commands out, safe stop."""

from __future__ import annotations

import errno
import itertools
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest

from vehicle_stack.can.bus import BusMonitor, error_classes, link_probe, sysfs_link
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import read_log
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_route
from vehicle_stack.messages import CommandMode
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.live import bus_health, open_bus, run_loop
from vehicle_stack.stack.pipeline import Pipeline

REPLAY = Path(__file__).resolve().parents[2] / "replay"
WAIT_S = 30.0  # for what a loaded machine may delay; the tests end as soon as it came


@dataclass
class WatchedMonitor(BusMonitor):
    """The bus monitor, noting (time.time(), state) at each change of state: in the loop's
    own thread, so a frame the loop sent after a change (stamped by the virtual bus with
    time.time() as it is sent) is stamped after it, however late the loop runs."""

    changes: list[tuple[float, str]] = field(default_factory=list)

    def _set(self, state: str) -> None:
        if state != self.state:
            self.changes.append((time.time(), state))
        super()._set(state)


def _wait_processed(pipeline: Pipeline, n: int) -> None:
    """Until the loop has taken the n frames sent (it may lag behind them under load)."""
    deadline = time.monotonic() + WAIT_S
    while pipeline.frames < n and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pipeline.frames == n


def _paper_pipeline(
    publish: Callable[[str, object], None] | None = None, monitor: BusMonitor | None = None
) -> tuple[Codec, Pipeline]:
    codec = Codec(load_profile("vehicle_stack"))
    gm = load_grade_map(REPLAY / "paper-sim.map.csv")
    refs = References(load_route(REPLAY / "paper-sim.route.csv"), gm)
    health = bus_health(monitor) if monitor is not None else None
    pipeline = Pipeline(Config(), codec, gm, refs, publish=publish, bus_health=health)
    return codec, pipeline


def test_live_loop_on_a_virtual_bus_commands_and_stops_safely() -> None:
    codec, pipeline = _paper_pipeline()
    stack_bus = open_bus("virtual", "vs-live-test")
    peer = can.Bus(interface="virtual", channel="vs-live-test")
    stop = threading.Event()
    result: dict = {}
    loop = threading.Thread(
        target=lambda: result.setdefault("s", run_loop(stack_bus, pipeline, stop))
    )
    loop.start()
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    for msg in can.MessageSync([f for f in frames if f.timestamp - t0 < 3.0], timestamps=True):
        peer.send(msg)
    # then the inputs stop: the watchdog must take over (within 3 control periods of the
    # stack's clock: tests/faults/test_sensor_faults.py); the wait is for frames, its
    # timeout only ends a stuck run (a loaded machine may deschedule the loop for a while)
    received = []
    while (m := peer.recv(timeout=WAIT_S)) is not None and len(received) < 200:
        received.append(m)
        if m.arbitration_id == 0x200 and len(received) > 25:
            break
    stop.set()
    loop.join(timeout=WAIT_S)
    while (m := peer.recv(timeout=0.2)) is not None:
        received.append(m)
    stack_bus.shutdown()
    peer.shutdown()
    cmds = [m for m in received if m.arbitration_id == 0x200]
    assert (0x200, False) not in codec.rx  # the stack's own command is output, not input
    dbc = codec.messages["VS_FORCE_CMD"]
    modes = [CommandMode(int(dbc.decode(m.data, decode_choices=False)["MODE"])) for m in cmds]
    assert len(cmds) >= 10
    assert CommandMode.TRACKING in modes
    assert modes[-1] == CommandMode.SAFE_COAST  # the stop command
    assert result["s"].sent == len(pipeline.control.commands) + pipeline.status_frames
    assert any(c.mode == CommandMode.SAFE_COAST for c in pipeline.control.commands[:-1])


def test_open_bus_names_the_bus_when_it_cannot() -> None:
    with pytest.raises(InputError, match="nosuch:can9"):
        open_bus("nosuch", "can9")


def test_bus_down_sends_nothing_is_reported_and_recovers() -> None:
    """A virtual bus whose link the test takes down for 1.5 s (on a kernel vcan0 the same
    is ``ip link set vcan0 down``: tests/system/test_vcan.py): nothing goes out while it is down,
    the health names it at once, and commands resume when it is back."""
    health: list[dict] = []

    def publish(topic: str, msg: object) -> None:
        if topic == "health":
            health.append(dict(msg))  # type: ignore[call-overload]

    link = {"up": True}
    monitor = WatchedMonitor(link=lambda: link["up"], retry_s=0.3)
    codec, pipeline = _paper_pipeline(publish, monitor)
    stack_bus = open_bus("virtual", "vs-live-down")
    peer = can.Bus(interface="virtual", channel="vs-live-down")
    stop = threading.Event()
    loop = threading.Thread(
        target=run_loop, args=(stack_bus, pipeline, stop, 0.02, time.time, monitor)
    )
    loop.start()
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    received: list[can.Message] = []
    phases = {}
    sent = 0
    try:
        for msg in can.MessageSync([f for f in frames if f.timestamp - t0 < 5.0], timestamps=True):
            rel = msg.timestamp - t0
            if rel >= 1.5 and "down" not in phases:
                phases["down"] = time.time()  # (before: the loop may look at once)
                link["up"] = False
            if rel >= 3.0 and "up" not in phases:
                phases["up"] = time.time()
                link["up"] = True
            peer.send(msg)
            sent += 1
            while (m := peer.recv(timeout=0)) is not None:
                received.append(m)
        _wait_processed(pipeline, sent)
    finally:
        stop.set()
        loop.join(timeout=WAIT_S)
        while (m := peer.recv(timeout=0.1)) is not None:
            received.append(m)
        stack_bus.shutdown()
        peer.shutdown()
    # the loop's own record: down after the test took the link down, back after it was up
    # again and the retry (0.3 s) had passed; whatever the load, nothing was sent between
    changes = monitor.changes
    assert [s for _, s in changes] == ["down", "ok"], changes
    (t_down, _), (t_back, _) = changes
    assert phases["down"] <= t_down and phases["up"] <= t_back
    assert t_back - t_down >= 0.3 - 0.01  # (the monitor runs on the monotonic clock)
    down_window = [m for m in received if t_down < m.timestamp < t_back]
    after = [m for m in received if m.timestamp > t_back and m.arbitration_id == 0x200]
    assert down_window == []
    assert len(after) >= 5
    assert monitor.down_events == 1 and monitor.suppressed > 0
    states = [h["bus"]["state"] for h in health if h["bus"] is not None]
    assert "down" in states and states[-1] == "ok"
    first_down = next(h for h in health if h["bus"]["state"] == "down")
    assert first_down["bus"]["link_up"] is False
    dbc = codec.messages["VS_FORCE_CMD"]
    modes = [CommandMode(int(dbc.decode(m.data, decode_choices=False)["MODE"])) for m in after]
    assert CommandMode.TRACKING in modes  # control is back, not stuck in the safe state


def test_health_has_rates_latency_solver_and_bus() -> None:
    health: list[dict] = []
    stack_bus = open_bus("virtual", "vs-live-health")
    monitor = BusMonitor(link=link_probe(stack_bus))
    _, pipeline = _paper_pipeline(lambda t, m: health.append(m) if t == "health" else None, monitor)
    peer = can.Bus(interface="virtual", channel="vs-live-health")
    stop = threading.Event()
    loop = threading.Thread(
        target=run_loop, args=(stack_bus, pipeline, stop, 0.02, time.time, monitor)
    )
    loop.start()
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    sent = 0
    for msg in can.MessageSync([f for f in frames if f.timestamp - t0 < 3.5], timestamps=True):
        peer.send(msg)
        sent += 1
    _wait_processed(pipeline, sent)
    stop.set()
    loop.join(timeout=WAIT_S)
    stack_bus.shutdown()
    peer.shutdown()
    # the rates over each period add up to the frames used
    used = sum(
        rate * (b["t"] - a["t"])
        for a, b in itertools.pairwise(health)
        for rate in b["input_rate_hz"].values()
    )
    assert used == pytest.approx(health[-1]["frames_used"] - health[0]["frames_used"], abs=0.5)
    last = health[-1]
    rates = last["input_rate_hz"]
    # paper-sim: wheel speeds 50 Hz, IMU 100 Hz. The frames' clock is their send time (the
    # virtual bus stamps them), paced by this test's thread: on a loaded machine a rate
    # over one period is anything, but per message the counts behind the rates are two
    # IMU frames to each wheel-speed frame
    assert rates["VS_WHEEL_SPEEDS"] > 0 and rates["VS_IMU"] > 0, rates
    counted = {
        name: sum(
            b["input_rate_hz"].get(name, 0.0) * (b["t"] - a["t"])
            for a, b in itertools.pairwise(health)
        )
        for name in ("VS_WHEEL_SPEEDS", "VS_IMU")
    }
    assert counted["VS_WHEEL_SPEEDS"] > 100, counted  # 3.5 s at 50 Hz, less the first period
    assert counted["VS_IMU"] == pytest.approx(2 * counted["VS_WHEEL_SPEEDS"], abs=4), counted
    lat = last["loop_latency"]
    assert lat["n"] >= 3 and 0 < lat["p50_us"] <= lat["p99_us"] <= lat["max_us"]
    assert math.isfinite(lat["max_us"])
    assert last["solve"]["n"] >= 3 and last["solver_status"] == "solved"
    # every command computed on a frame has its compute time, one computed on a wall-clock
    # tick (no frame waiting: how often depends on the scheduling) has none; per health
    # period the two counts agree only on a quiet machine (a command computed with the
    # health message has its compute time in the next period)
    assert last["compute_latency"]["n"] > 0
    assert 0 < pipeline.health_windows.compute_latency.total <= len(pipeline.control.solve_ns)
    assert last["bus"]["state"] == "ok" and last["bus"]["sent"] > 0
    assert last["estimate"]["sigma_s_m"] is not None


def test_error_frames_are_classified_and_bus_off_is_down() -> None:
    passive = can.Message(
        is_error_frame=True, arbitration_id=0x004, data=[0, 0x10, 0, 0, 0, 0, 0, 0]
    )
    assert error_classes(passive) == ["controller_rx_passive"]
    ack = can.Message(is_error_frame=True, arbitration_id=0x020 | 0x080, data=bytes(8))
    assert error_classes(ack) == ["no_ack", "bus_error"]
    mon = BusMonitor(link=lambda: None, retry_s=0.5, error_hold_s=2.0)
    mon.on_frame(passive, 10.0)
    mon.update(10.0)
    assert mon.state == "error"
    mon.on_frame(can.Message(is_error_frame=True, arbitration_id=0x040, data=bytes(8)), 11.0)
    assert mon.state == "down" and mon.down_events == 1
    mon.update(11.2)
    assert mon.state == "down"  # held for retry_s
    mon.update(11.6)
    assert mon.state == "error"  # back (probing: no link to look at), errors still recent
    mon.on_failure("tx", can.CanOperationError("no", errno.ENOBUFS), 11.7)
    assert mon.state == "down" and mon.down_events == 1  # the probe failed: still one event
    mon.update(12.3)
    mon.sent_ok()
    mon.update(14.0)
    assert mon.state == "ok"
    snap = mon.snapshot(14.0)
    assert snap["errors"] == {"bus_off": 1, "controller_rx_passive": 1, "tx_ENOBUFS": 1}
    assert abs(snap["down_s"] - (0.6 + 0.6)) < 1e-9


def test_enetdown_is_down_until_the_link_is_back() -> None:
    link = {"up": False}
    mon = BusMonitor(link=lambda: link["up"], retry_s=0.5)
    mon.on_failure("rx", OSError(errno.ENETDOWN, "Network is down"), 1.0)
    assert mon.state == "down"
    mon.update(5.0)
    assert mon.state == "down"  # the link is still down
    link["up"] = True
    mon.update(5.1)
    assert mon.state == "ok" and mon.errors == {"rx_ENETDOWN": 1}


def test_sysfs_link_reads_the_real_interfaces() -> None:
    assert sysfs_link("lo")() is True  # loopback: IFF_UP, operstate "unknown"
    assert sysfs_link("nosuch9")() is False  # a missing interface is down
