"""The CAN bus as the live stack uses it: its state and error counts (``BusMonitor``),
the link of its interface, and sending frames on it.

The bus's state (``ok``, ``error``, ``down``) goes into every health message. SocketCAN
error frames are received (``CAN_RAW_ERR_FILTER`` all classes) and counted by class; a
bus-off, a failed receive or send with ENETDOWN/ENODEV, or the interface's link going
down (``/sys/class/net/IF``: IFF_UP clear or operstate ``down``) makes it ``down``. While
it is down nothing is sent (the frames are counted as suppressed); it is back once the
link is up again (or, on buses without a link to look at, once a send succeeds after
``retry_s``). Times are arguments (the caller's monotonic clock).
"""

from __future__ import annotations

import errno
import logging
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can

log = logging.getLogger(__name__)

SEND_TIMEOUT_S = 0.01
IFF_UP = 0x1
DOWN_ERRNOS = frozenset({errno.ENETDOWN, errno.ENODEV, errno.ENXIO})
# linux/can/error.h: error classes in the error frame's id, controller details in data[1]
ERROR_CLASSES = (
    (0x001, "tx_timeout"),
    (0x002, "lost_arbitration"),
    (0x004, "controller"),
    (0x008, "protocol"),
    (0x010, "transceiver"),
    (0x020, "no_ack"),
    (0x040, "bus_off"),
    (0x080, "bus_error"),
    (0x100, "restarted"),
)
CONTROLLER_DETAILS = (
    (0x01, "rx_overflow"),
    (0x02, "tx_overflow"),
    (0x04, "rx_warning"),
    (0x08, "tx_warning"),
    (0x10, "rx_passive"),
    (0x20, "tx_passive"),
    (0x40, "active"),
)

LinkProbe = Callable[[], bool | None]  # True up, False down, None: cannot tell


def error_classes(frame: can.Message) -> list[str]:
    """The classes of a SocketCAN error frame (``controller_*`` with the detail)."""
    out = [name for bit, name in ERROR_CLASSES if frame.arbitration_id & bit]
    if "controller" in out and len(frame.data) > 1:
        details = [f"controller_{n}" for bit, n in CONTROLLER_DETAILS if frame.data[1] & bit]
        if details:
            out.remove("controller")
            out += details
    return out or ["unspecified"]


def sysfs_link(channel: str, root: Path = Path("/sys/class/net")) -> LinkProbe:
    """The link of a network interface from sysfs; a missing interface is down."""
    base = root / channel

    def up() -> bool:
        try:
            flags = int((base / "flags").read_text(), 16)
            oper = (base / "operstate").read_text().strip()
        except (OSError, ValueError):
            return False
        return bool(flags & IFF_UP) and oper != "down"

    return up


def _no_link() -> None:
    return None


def link_probe(bus: can.BusABC) -> LinkProbe:
    """sysfs for a SocketCAN bus, nothing for the others."""
    channel = getattr(bus, "channel", None)
    if type(bus).__name__ == "SocketcanBus" and isinstance(channel, str) and channel:
        return sysfs_link(channel)
    return _no_link


@dataclass
class BusMonitor:
    """The bus's state, its error counts and what the loop received and sent."""

    link: LinkProbe = _no_link
    retry_s: float = 0.5  # down at least this long before it can be back
    error_hold_s: float = 2.0  # ``error`` for this long after the last error
    link_check_s: float = 0.05  # how often the link is looked at while up
    state: str = "ok"
    received: int = 0
    sent: int = 0
    suppressed: int = 0  # frames not sent because the bus was down
    down_events: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    _down_since: float | None = None
    _down_total_s: float = 0.0
    _last_error: float = -float("inf")
    _next_link_check: float = -float("inf")
    _probing: bool = False  # back on a bus without a link: the next send decides
    changed: bool = False  # the state changed since the caller last looked

    def _set(self, state: str) -> None:
        if state != self.state:
            log.warning("bus %s (was %s)", state, self.state)
            self.state = state
            self.changed = True

    def _go_down(self, now: float) -> None:
        if self._down_since is None:
            self._down_since = now
            if not self._probing:
                self.down_events += 1
        self._probing = False
        self._set("down")

    def _come_back(self, now: float) -> None:
        assert self._down_since is not None
        self._down_total_s += now - self._down_since
        self._down_since = None
        self._set("error" if now - self._last_error < self.error_hold_s else "ok")

    def on_frame(self, frame: can.Message, now: float) -> None:
        self.received += 1
        if not frame.is_error_frame:
            return
        classes = error_classes(frame)
        self.errors.update(classes)
        if "bus_off" in classes:
            self._go_down(now)
        elif "controller_active" in classes or classes == ["restarted"]:
            self._last_error = -float("inf")
        else:
            self._last_error = now

    def on_failure(self, direction: str, exc: Exception, now: float) -> None:
        code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
        name = errno.errorcode.get(code, "failed") if isinstance(code, int) else "failed"
        self.errors[f"{direction}_{name}"] += 1
        if code in DOWN_ERRNOS or self._probing:
            self._go_down(now)
        else:
            self._last_error = now

    def update(self, now: float) -> None:
        """Look at the link (while down: every call; while up: every link_check_s)."""
        if self.state != "down" and now < self._next_link_check:
            self._expire_error(now)
            return
        self._next_link_check = now + self.link_check_s
        link = self.link()
        if link is False:
            self._go_down(now)
        elif self._down_since is not None and now - self._down_since >= self.retry_s:
            self._probing = link is None
            self._come_back(now)
        else:
            self._expire_error(now)

    def _expire_error(self, now: float) -> None:
        if self.state == "error" and now - self._last_error >= self.error_hold_s:
            self._set("ok")
        elif self.state == "ok" and now - self._last_error < self.error_hold_s:
            self._set("error")

    def sent_ok(self) -> None:
        self.sent += 1
        self._probing = False

    def snapshot(self, now: float) -> dict[str, object]:
        """The ``bus`` block of the health message."""
        down_s = self._down_total_s
        if self._down_since is not None:
            down_s += now - self._down_since
        return {
            "state": self.state,
            "link_up": self.link(),
            "errors": dict(sorted(self.errors.items())),
            "down_events": self.down_events,
            "down_s": down_s,
            "suppressed_frames": self.suppressed,
            "sent": self.sent,
            "received": self.received,
        }


def send_frames(
    bus: can.BusABC,
    frames: list[can.Message],
    mon: BusMonitor,
    clock: Callable[[], float],
    rx_frame: can.Message | None = None,
    cmd_id: int | None = None,
    loop_latency: Callable[[float], None] | None = None,
) -> None:
    """Hand the frames to the bus (none while it is down; a failed send is counted, never
    retried); with ``rx_frame`` the loop latency, the time from the input frame's rx
    timestamp to its command (``cmd_id``) handed to the bus, goes to ``loop_latency``
    (microseconds)."""
    for frame in frames:
        if mon.state == "down":
            mon.suppressed += 1
            continue
        try:
            bus.send(frame, timeout=SEND_TIMEOUT_S)
        except (can.CanError, OSError) as exc:
            mon.on_failure("tx", exc, time.monotonic())
            continue
        mon.sent_ok()
        if loop_latency is not None and rx_frame is not None and frame.arbitration_id == cmd_id:
            loop_latency((clock() - rx_frame.timestamp) * 1e6)
