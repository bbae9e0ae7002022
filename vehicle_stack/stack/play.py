"""``vehicle-stack play``: a log's frames on a bus, canplayer's job with the stack's pacing.

Every frame of the log is sent, in the log's order, on the one bus given. ``realtime``
paces them by ``replay.paced`` on a ``FrameClock`` of their own, the clock the stack
would keep for them: a frame is waited for at most ``MAX_GAP_S`` past that clock, so a
bogus stamp far ahead cannot stall the play and a pause of the log plays as about 1 s.
Frames off the clock (a bad stamp, re-sent old frames) are sent all the same: a player
does not judge its frames, the stack on the bus does. ``loop`` plays the log again from
its start (a new clock per pass) until ``stop``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import can

from vehicle_stack.can.bus import BusMonitor, link_probe, send_frames
from vehicle_stack.stack.clock import FrameClock, Verdict
from vehicle_stack.stack.replay import paced


@dataclass
class PlayStats:
    frames: int = 0  # read from the log, all passes
    passes: int = 0  # passes completed
    wall_s: float = 0.0
    monitor: BusMonitor = field(default_factory=BusMonitor)


def clocked(frames: Iterable[can.Message], clock: FrameClock) -> Iterator[can.Message]:
    """The frames, moving ``clock`` with each frame on it (what the pipeline does for the
    frames that pass its checks), after the frame was handed on."""
    for frame in frames:
        yield frame
        decision = clock.frame(frame.timestamp)
        if decision.verdict is Verdict.ON_CLOCK:
            clock.advance(decision.t)


def play(
    frames: Callable[[], Iterable[can.Message]],
    bus: can.BusABC,
    realtime: bool = False,
    loop: bool = False,
    stop: threading.Event | None = None,
) -> PlayStats:
    """Send ``frames()`` on ``bus`` (once, or again and again with ``loop``) until they
    end or ``stop`` is set. A failed send is counted in the monitor, never retried;
    nothing is sent while the bus is down (``can/bus.py``)."""
    stop = stop or threading.Event()
    stats = PlayStats(monitor=BusMonitor(link=link_probe(bus)))
    mon = stats.monitor
    wall0 = time.perf_counter()
    while not stop.is_set():
        clock = FrameClock()
        source: Iterable[can.Message] = frames()
        if realtime:
            source = paced(clocked(source, clock), clock)
        for frame in source:
            if stop.is_set():
                break
            stats.frames += 1
            mon.update(time.monotonic())
            out = can.Message(
                timestamp=frame.timestamp,
                arbitration_id=frame.arbitration_id,
                is_extended_id=frame.is_extended_id,
                is_remote_frame=frame.is_remote_frame,
                is_error_frame=frame.is_error_frame,
                is_fd=frame.is_fd,
                bitrate_switch=frame.bitrate_switch,
                error_state_indicator=frame.error_state_indicator,
                dlc=frame.dlc,
                data=frame.data,
                is_rx=False,
            )
            send_frames(bus, [out], mon, time.time)
        else:
            stats.passes += 1
        if not loop:
            break
    stats.wall_s = time.perf_counter() - wall0
    return stats
