"""A python-can interface that carries CAN frames between processes over Zenoh:
``interface="zenoh"`` (the ``can.interface`` entry point in pyproject.toml), so that
python-can's own tools (``python -m can.logger -i zenoh -c vs``, ``can.player``,
``can.viewer``) and ``cantools monitor`` join the stack's bus by name, on any machine,
without vcan.

- The channel is a key-expression suffix: the frames of channel ``vs`` are the samples
  of ``vehicle_stack/can/vs``.
- Endpoints are explicit, never multicast: ``listen`` and ``connect`` (a string, several
  separated by commas, or a list), from the bus keyword arguments (``--bus-kwargs
  listen=tcp/127.0.0.1:7450``, or python-can's config file) or else the environment
  (``VEHICLE_STACK_CAN_LISTEN``, ``VEHICLE_STACK_CAN_CONNECT``); default ``connect`` to
  ``tcp/127.0.0.1:7450``. A bus that listens is a Zenoh peer, the hub: it routes the
  frames of every bus connected to it; a bus that only connects is a client of it.
- Every bus sees every frame of the others on its channel, in the order each sender sent
  them, never its own unless ``receive_own_messages``. A frame sent before another bus is
  connected is not seen by it, as on a real bus; ``wait_s`` (2 s) bounds how long a new
  bus waits for a peer on its channel before it returns (python-can's player sends at
  once), ``wait_s=0`` waits not at all.
- Reliable and blocking: a frame is never dropped by Zenoh's congestion control, and each
  receiver queues what it has not read yet.
- A received frame's timestamp is its arrival in this bus's queue (``time.time()``), as
  SocketCAN stamps a frame when it reaches the socket: a receiver that looks at its
  queue, finds it empty and moves its clock on (the stack's watchdog ticks) never gets a
  frame stamped before that. ``timestamps="tx"`` gives the sender's send time instead
  (the same stamp at every receiver, but one that arrives late is in the past).
- A frame on the wire: version, the sender's id, the send time, arbitration id, flags,
  dlc, the data (``pack``/``unpack``; 23 bytes + data).

This module, and no other of ``can/``, opens a Zenoh session (docs/design.md, import
rules): it is CAN-side I/O that python-can loads by its entry point, so it cannot reach
Zenoh through ``telemetry/``.
"""

from __future__ import annotations

import json
import os
import queue
import secrets
import struct
import threading
import time
from collections.abc import Sequence
from typing import Any

import can
import zenoh

KEY_PREFIX = "vehicle_stack/can"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7450"
ENV_LISTEN = "VEHICLE_STACK_CAN_LISTEN"
ENV_CONNECT = "VEHICLE_STACK_CAN_CONNECT"
VERSION = 1
CLOSE_TIMEOUT_S = 5.0
HEADER = struct.Struct("<BQdIBB")  # version, sender, timestamp, id, flags, dlc
FLAGS = (
    "is_extended_id",
    "is_remote_frame",
    "is_error_frame",
    "is_fd",
    "bitrate_switch",
    "error_state_indicator",
)


def pack(msg: can.Message, sender: int, timestamp: float) -> bytes:
    flags = sum(1 << i for i, name in enumerate(FLAGS) if getattr(msg, name))
    head = HEADER.pack(VERSION, sender, timestamp, msg.arbitration_id, flags, msg.dlc)
    return head + bytes(msg.data)


def unpack(payload: bytes) -> tuple[int, can.Message]:
    """(sender, frame) of a packed frame; ValueError when it is not one."""
    if len(payload) < HEADER.size or payload[0] != VERSION:
        raise ValueError("not a vehicle_stack CAN frame")
    _, sender, timestamp, arb_id, flags, dlc = HEADER.unpack_from(payload)
    kw = {name: bool(flags >> i & 1) for i, name in enumerate(FLAGS)}
    data = payload[HEADER.size :]
    return sender, can.Message(timestamp=timestamp, arbitration_id=arb_id, dlc=dlc, data=data, **kw)


def matching(pub: zenoh.Publisher) -> bool:
    """A subscriber of another session matches (zenoh 1.x returns a MatchingStatus; its
    stubs say bool)."""
    status: Any = pub.matching_status
    return bool(getattr(status, "matching", status))


def endpoints(value: str | Sequence[str] | None) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [e.strip() for e in value.split(",") if e.strip()]
    return [str(e) for e in value]


def session_config(listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """Multicast scouting off, explicit endpoints (as ``telemetry/zenoh_conf.py``, which
    ``can/`` does not import); a listening bus is a peer (it routes for its clients),
    a connecting one a client."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"' if listen else '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5(
        "connect/retry", "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}"
    )
    return conf


class ZenohBus(can.BusABC):
    """CAN frames between processes over Zenoh (module docstring)."""

    def __init__(
        self,
        channel: Any = "vs",
        listen: str | Sequence[str] | None = None,
        connect: str | Sequence[str] | None = None,
        receive_own_messages: bool = False,
        wait_s: float = 2.0,
        timestamps: str = "rx",
        **kwargs: Any,
    ) -> None:
        if timestamps not in ("rx", "tx"):
            raise can.CanInitializationError(f"timestamps={timestamps!r}: 'rx' or 'tx'")
        self._rx_stamps = timestamps == "rx"
        channel = str(channel) if channel not in (None, "") else "vs"
        if any(c in channel for c in "*$?#"):
            raise can.CanInitializationError(f"zenoh channel {channel!r}: no wildcards")
        listen_eps = endpoints(listen if listen is not None else os.environ.get(ENV_LISTEN))
        connect_eps = endpoints(connect if connect is not None else os.environ.get(ENV_CONNECT))
        if not listen_eps and not connect_eps:
            connect_eps = [DEFAULT_ENDPOINT]
        self.channel = channel
        self.channel_info = f"Zenoh bus channel {channel} ({KEY_PREFIX}/{channel}; "
        self.channel_info += ", ".join(
            [*(f"listen {e}" for e in listen_eps), *(f"connect {e}" for e in connect_eps)]
        )
        self.channel_info += ")"
        self._id = secrets.randbits(64)
        self._own = bool(receive_own_messages)
        self._queue: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._closed = True  # until the session is open: nothing to shut down
        self._closing = False  # shutdown began: samples are ignored
        try:
            self._session = zenoh.open(session_config(listen_eps, connect_eps))
        except zenoh.ZError as exc:
            raise can.CanInitializationError(f"zenoh bus {channel}: {exc}") from None
        key = f"{KEY_PREFIX}/{channel}"
        self._sub = self._session.declare_subscriber(key, self._on_sample)
        self._pub = self._session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            allowed_destination=zenoh.Locality.REMOTE,
        )
        self._closed = False
        super().__init__(channel=channel, **kwargs)
        deadline = time.monotonic() + max(0.0, float(wait_s))
        while not matching(self._pub) and time.monotonic() < deadline:
            time.sleep(0.01)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            sender, msg = unpack(sample.payload.to_bytes())
        except ValueError:
            return
        if sender != self._id and not self._closing:
            if self._rx_stamps:
                msg.timestamp = time.time()
            msg.channel = self.channel
            self._queue.put(msg)

    @property
    def peers(self) -> bool:
        """Another bus on this channel is connected (its frames would reach it)."""
        return matching(self._pub)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            msg = self._queue.get(timeout=timeout) if timeout != 0 else self._queue.get_nowait()
        except queue.Empty:
            return None, False
        return msg, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._closed:
            raise can.CanOperationError("zenoh bus is shut down")
        now = time.time()
        self._pub.put(pack(msg, self._id, now))
        if self._own:
            echo = unpack(pack(msg, self._id, now))[1]
            echo.channel, echo.is_rx = self.channel, False
            self._queue.put(echo)

    def shutdown(self) -> None:
        """Close the session from a thread of its own, joined with a bound
        (CLOSE_TIMEOUT_S): a tool's exit is never held up longer by Zenoh."""
        if not getattr(self, "_closed", True):
            self._closed = self._closing = True
            closer = threading.Thread(target=self._close, name="zenoh-bus-close", daemon=True)
            closer.start()
            closer.join(CLOSE_TIMEOUT_S)
        super().shutdown()

    def _close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
        self._session.close()
