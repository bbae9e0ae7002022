"""``vehicle-stack run``: the stack live on a python-can bus until SIGINT/SIGTERM.

The loop is the replay's pipeline fed from ``bus.recv``: a frame's own timestamp is the
clock (kernel rx time on SocketCAN); when the bus is silent the control ticks still run
on the wall clock, so the watchdog's safe command comes even if every input stops. The
stack sends only on the bus the user named, and on stop it sends the safe command first.
A bus that fails (bus-off, interface down, ENOBUFS) is counted and reported; nothing is
sent while sends fail, and the loop goes on receiving until the bus is back.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import can

from vehicle_stack.errors import InputError
from vehicle_stack.pipeline import Pipeline

log = logging.getLogger(__name__)


@dataclass
class LiveStats:
    received: int = 0
    sent: int = 0
    send_errors: Counter[str] = field(default_factory=Counter)
    bus_errors: int = 0


def open_bus(interface: str, channel: str, **kwargs: Any) -> can.BusABC:
    """The named bus; an interface that cannot be opened is an InputError."""
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        raise InputError(f"cannot open CAN bus {interface}:{channel}: {exc}") from None


def run_loop(
    bus: can.BusABC,
    pipeline: Pipeline,
    stop: threading.Event,
    poll_s: float = 0.02,
    clock: Any = time.time,
) -> LiveStats:
    """Receive, process, send until ``stop`` is set; then send the safe command."""
    stats = LiveStats()
    while not stop.is_set():
        try:
            frame = bus.recv(timeout=poll_s)
        except (can.CanError, OSError) as exc:
            stats.bus_errors += 1
            log.warning("receive failed: %s", exc)
            time.sleep(poll_s)
            continue
        if frame is not None:
            stats.received += 1
            out = pipeline.process(frame)
        else:
            out = pipeline.poll(clock())
        _send(bus, out, stats)
    _send(bus, pipeline.safe_stop(clock()), stats)
    return stats


def _send(bus: can.BusABC, frames: list[can.Message], stats: LiveStats) -> None:
    for frame in frames:
        try:
            bus.send(frame, timeout=0.01)
            stats.sent += 1
        except (can.CanError, OSError) as exc:
            stats.send_errors[type(exc).__name__] += 1


def stop_on_signals(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` (the loop then sends the safe command)."""

    def handler(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
