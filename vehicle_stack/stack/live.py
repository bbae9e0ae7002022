"""``vehicle-stack run``: the stack live on a python-can bus until SIGINT/SIGTERM.

The loop is the replay's pipeline fed from ``bus.recv``: a frame's own timestamp is the
clock (on SocketCAN the kernel's rx time, SO_TIMESTAMPNS, which python-can always sets);
when the bus is silent the control ticks still run on the wall clock, so the watchdog's
safe command comes even if every input stops. The stack sends only on the bus the user
named, and on stop it sends the safe command first.

The bus's state (``can/bus.py``: ``ok``, ``error``, ``down``) goes into every health
message, and at once when it changes. While the bus is down nothing is sent and the loop
goes on receiving and ticking.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from types import FrameType
from typing import Any

import can

from vehicle_stack.can.bus import BusMonitor, link_probe, send_frames
from vehicle_stack.errors import InputError
from vehicle_stack.stack.pipeline import Pipeline

log = logging.getLogger(__name__)


def live_bus_kwargs(interface: str | None) -> dict[str, Any]:
    """The stack's own bus keyword arguments: on SocketCAN error frames are received and
    the stack's own frames are not."""
    if interface == "socketcan":
        return {"ignore_rx_error_frames": False, "receive_own_messages": False}
    return {}


def open_bus(interface: str, channel: str, **kwargs: Any) -> can.BusABC:
    """The named bus (``live_bus_kwargs`` under ``kwargs``); an interface that cannot be
    opened is an InputError. The commands open theirs from python-can's options
    (``commands/_bus.py``, ``open_bus_from_args``)."""
    kwargs = {**live_bus_kwargs(interface), **kwargs}
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        raise InputError(f"cannot open CAN bus {interface}:{channel}: {exc}") from None


def bus_health(mon: BusMonitor) -> Callable[[], dict[str, object]]:
    """The ``bus`` block of the health message, on the monitor's monotonic clock (the
    pipeline's ``bus_health``)."""
    return lambda: mon.snapshot(time.monotonic())


def run_loop(
    bus: can.BusABC,
    pipeline: Pipeline,
    stop: threading.Event,
    poll_s: float = 0.02,
    clock: Callable[[], float] = time.time,
    monitor: BusMonitor | None = None,
) -> BusMonitor:
    """Receive, process, send until ``stop`` is set; then send the safe command (also
    when anything escapes the loop). ``monitor``: the bus's, whose ``bus_health`` the
    pipeline was built with (a new one when None: the health then has no bus block); it
    runs on the monotonic clock (an NTP step cannot hold the bus down or stop the link
    checks). With no frame the control ticks run on ``clock`` in the frames' own time
    base: the offset of the last frame the pipeline used (so an interface stamping from
    boot, not the epoch, and a bogus stamp cannot move it)."""
    mon = monitor if monitor is not None else BusMonitor(link=link_probe(bus))
    cmd = pipeline.codec.profile.command
    cmd_id = pipeline.codec.messages[cmd.message].frame_id if cmd is not None else None
    latency = pipeline.health_windows.loop_latency.add
    rx_failures = 0  # in a row
    base = 0.0  # frame time minus clock() at the last used frame
    try:
        while not stop.is_set():
            mon.update(time.monotonic())
            frame = None
            try:
                frame = bus.recv(timeout=poll_s)
                rx_failures = 0
            except (can.CanError, OSError) as exc:
                mon.on_failure("rx", exc, time.monotonic())
                rx_failures += 1
                stop.wait(poll_s)  # no busy loop on a failing bus
                if rx_failures == 1:
                    # frames may still be queued behind the error (ENETDOWN comes first):
                    # no tick on the wall clock before them, or they would be behind it
                    continue
            if frame is not None:
                mon.on_frame(frame, time.monotonic())
                used = pipeline.used
                out = pipeline.process(frame)
                if pipeline.used != used:
                    base = frame.timestamp - clock()
            else:
                out = pipeline.poll(clock() + base)
            send_frames(bus, out, mon, clock, frame, cmd_id, latency)
            if mon.changed:
                mon.changed = False
                _publish_health_now(pipeline)
    finally:
        mon.update(time.monotonic())
        send_frames(bus, pipeline.safe_stop(clock() + base), mon, clock)
    return mon


def _publish_health_now(pipeline: Pipeline) -> None:
    """A bus state change is reported at once, not at the next 1 Hz health message."""
    if pipeline.publish is not None and pipeline.frame_clock.t0_us is not None:
        pipeline.publish("health", pipeline.health(pipeline.clock))


def stop_on_signals(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` (the loop then sends the safe command)."""

    def handler(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
