"""Zenoh publisher that never blocks the control loop.

``publish(topic, msg)`` (the pipeline's hook) only appends ``(topic, msg)`` to a bounded
queue; a full queue drops the message and counts it. A background thread turns messages
into JSON (schemas.py) and ``put``s them with congestion control BLOCK (DROP lost about
half of them at full rate). A missing peer is fine: publishing into nothing is a no-op.

``lossless=True`` (offline replay with ``--record`` only) makes a full queue wait instead
of dropping, so that a replay faster than real time is recorded completely.

The publishers are Zenoh's advanced publishers (``zenoh.ext``): each keeps its last
``cache_samples`` samples and announces itself (publisher detection) with sequence numbers
(sample-miss detection, a sporadic heartbeat). A recorder up before the stack is routed to
it only after discovery, seconds later (4 s measured, 31 of 200 messages recorded with a
plain publisher); its advanced subscriber detects the late publisher and fetches that
history, so it records the run from its first message, and reports the gaps it cannot
recover (recorder.py). ``cache_samples=0``: plain publishers.

``log_path``: the same thread also appends the messages of ``log_topics`` (the health by
default) to a JSON-lines file, one ``{"topic": ..., "payload": ...}`` per line, flushed per
line (``run --health-log``); ``zenoh_on=False`` writes only that file.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from pathlib import Path

import zenoh
import zenoh.ext

from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.telemetry.schemas import TOPICS, key_expr, to_payload
from vehicle_stack.telemetry.zenoh_conf import zenoh_config

log = logging.getLogger(__name__)

POLL_S = 0.001  # the publisher thread's poll period when idle
HEARTBEAT_S = 1.0  # the advanced publishers' sporadic heartbeat (last sequence number)


class TelemetryPublisher:
    def __init__(
        self,
        vehicle_id: str,
        listen: Sequence[str] = (),
        connect: Sequence[str] = (),
        queue_size: int = 10000,
        key_root: str = "vehicle",
        lossless: bool = False,
        topics: Sequence[str] = TOPICS,
        log_path: Path | None = None,
        log_topics: Sequence[str] = ("health",),
        zenoh_on: bool = True,
        cache_samples: int = 2000,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.lossless = lossless
        self.queue_size = queue_size
        self.dropped = 0
        self.published: Counter[str] = Counter()  # put on Zenoh, per topic
        self.errors = 0
        # A deque polled by the publisher thread: append/popleft are atomic, and the
        # control thread never takes a lock or wakes a thread (a Condition's notify cost
        # ~15 us per message in GIL hand-overs).
        self._items: deque[tuple[str, object, int | None]] = deque()
        # the frames' time base (us of the clock's zero: ``FrameClock.t0_us``), read when a
        # message is queued; with it a payload gets ``t_log_ns`` (schemas.py)
        self.time_base_us: Callable[[], int | None] | None = None
        self._submitted = 0
        self._done = 0
        self._session = zenoh.open(zenoh_config(listen, connect)) if zenoh_on else None
        self._publishers: dict[str, zenoh.Publisher | zenoh.ext.AdvancedPublisher] = {}
        # plain publishers on the same keys, never put on: the advanced publisher has no
        # matching status, these tell when a subscriber (the recorder) is routed
        self._probes: dict[str, zenoh.Publisher] = {}
        self._key_root = key_root
        self._cache_samples = cache_samples
        if self._session is not None:
            for topic in topics:
                self._declare(topic)
        self._log_topics = frozenset(log_topics)
        # without Zenoh only the logged topics have anywhere to go
        self._only = None if self._session is not None else self._log_topics
        self._log = log_path.open("a", encoding="utf-8") if log_path is not None else None
        self._closed = False
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)
        self._thread.start()

    def _declare(self, topic: str) -> zenoh.Publisher | zenoh.ext.AdvancedPublisher:
        assert self._session is not None
        key = key_expr(self.vehicle_id, topic, self._key_root)
        block = zenoh.CongestionControl.BLOCK
        pub: zenoh.Publisher | zenoh.ext.AdvancedPublisher
        if self._cache_samples > 0:
            pub = zenoh.ext.declare_advanced_publisher(
                self._session,
                key,
                congestion_control=block,
                cache=zenoh.ext.CacheConfig(self._cache_samples),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=HEARTBEAT_S
                ),
                publisher_detection=True,
            )
            self._probes[topic] = self._session.declare_publisher(key)
        else:
            pub = self._session.declare_publisher(key, congestion_control=block)
            self._probes[topic] = pub
        self._publishers[topic] = pub
        return pub

    # -- control thread ------------------------------------------------------------------
    def publish(self, topic: str, msg: object) -> None:
        """Enqueue; never waits (unless lossless). Safe to call after close (no-op)."""
        if self._closed or (self._only is not None and topic not in self._only):
            return
        if len(self._items) >= self.queue_size:
            if not self.lossless:
                self.dropped += 1
                return
            while len(self._items) >= self.queue_size:
                time.sleep(POLL_S)
        self._submitted += 1
        base = self.time_base_us
        self._items.append((topic, msg, base() if base is not None else None))

    # -- background thread ---------------------------------------------------------------
    def _run(self) -> None:
        items = self._items
        while True:
            if not items:
                if self._stopping:
                    return
                time.sleep(POLL_S)
                continue
            topic, msg, base_us = items.popleft()
            try:
                payload = to_payload(msg, base_us)
                if topic == "health":
                    payload["telemetry_dropped"] = self.dropped
                data = json.dumps(payload, separators=(",", ":"))
                if self._log is not None and topic in self._log_topics:
                    self._log.write(f'{{"topic":{json.dumps(topic)},"payload":{data}}}\n')
                    self._log.flush()
                if self._session is not None:
                    pub = self._publishers.get(topic) or self._declare(topic)
                    pub.put(data.encode())
                self.published[topic] += 1
            except Exception:  # a bad message must not kill the publisher thread
                self.errors += 1
                if self.errors <= 3:
                    log.exception("telemetry: cannot publish on %s", topic)
            finally:
                self._done += 1

    def drain(self) -> None:
        """Wait until everything queued so far has been put on Zenoh."""
        target = self._submitted
        while self._done < target and self._thread.is_alive():
            time.sleep(POLL_S)

    def query(self, key: str, timeout_s: float = 1.0) -> list[bytes]:
        """Payloads of the replies to a Zenoh query (e.g. the recorder's counts)."""
        out: list[bytes] = []
        if self._session is None:
            return out
        for reply in self._session.get(key, timeout=timeout_s):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def matched(self) -> bool:
        """Every declared publisher has a matching subscriber (e.g. the recorder)."""
        # a MatchingStatus at run time (the stubs say bool): accept both
        return bool(self._probes) and all(
            bool(getattr(p.matching_status, "matching", p.matching_status))
            for p in self._probes.values()
        )

    @property
    def zenoh_on(self) -> bool:
        return self._session is not None

    def wait_subscribers(self, timeout_s: float) -> float | None:
        """Before control starts: wait at most ``timeout_s`` for a subscriber on every topic
        (``run``; the recorder up first is then routed before the first message, and the
        cache is the fallback). Returns the wait in s, None if none came (or no Zenoh)."""
        if self._session is None or timeout_s <= 0:
            return None
        t0 = time.monotonic()
        return time.monotonic() - t0 if self.wait_matched(timeout_s) else None

    def wait_matched(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.matched():
                return True
            time.sleep(0.02)
        return self.matched()

    @property
    def submitted(self) -> int:
        """Messages queued so far (dropped ones are not)."""
        return self._submitted

    @property
    def count(self) -> int:
        return sum(self.published.values())

    def close(self, drain: bool = True) -> None:
        """Drain the queue (or not), undeclare the publishers, then close the session."""
        if self._closed:
            return
        self._closed = True
        if not drain:
            self._items.clear()
        self._stopping = True
        self._thread.join()
        for pub in self._publishers.values():
            pub.undeclare()
        if self._cache_samples > 0:  # else the probes are the publishers
            for probe in self._probes.values():
                probe.undeclare()
        self._publishers.clear()
        self._probes.clear()
        if self._session is not None:
            self._session.close()
        if self._log is not None:
            self._log.close()

    def __enter__(self) -> TelemetryPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_publisher(
    config: Config, vehicle_id: str, log_path: Path | None = None
) -> TelemetryPublisher | None:
    """The live stack's publisher from the config's ``[telemetry]`` (None: turned off and
    no health log); ``vehicle_id``: the key expressions' (``Config.topic_id``)."""
    tel = config.telemetry
    if not tel.enabled and log_path is None:
        return None
    if log_path is not None:
        try:
            log_path.open("a").close()
        except OSError as exc:
            raise InputError(f"{log_path}: cannot write the health log: {exc}") from None

    def publisher(zenoh_on: bool) -> TelemetryPublisher:
        return TelemetryPublisher(
            vehicle_id,
            listen=tel.listen,
            connect=tel.connect,
            queue_size=tel.queue_size,
            key_root=tel.key_root,
            cache_samples=tel.cache_samples,
            log_path=log_path,
            zenoh_on=zenoh_on,
        )

    try:
        return publisher(tel.enabled)
    except Exception as exc:  # zenoh raises ZError; telemetry must never stop the stack
        log.warning("telemetry off: cannot open Zenoh: %s", exc)
        return publisher(False) if log_path is not None else None
