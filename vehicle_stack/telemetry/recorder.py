"""Zenoh to MCAP (``vehicle-stack record``): a separate process from the stack.

Subscribes to ``vehicle/**`` (configurable); the subscriber callback only enqueues (a slow
callback would block Zenoh's receive thread). The main thread writes MCAP: one channel per
key expression (topic = key expression), registered with its JSON schema on the key's first
message, schema encoding ``jsonschema``, message encoding ``json``, zstd chunks, log_time =
the payload's ``t_log_ns`` (the frames' own time: ns since the epoch for a log with
absolute stamps, so a recording lines up with the drive's other recordings), else its
``t_ns`` (the stack's clock), else the receive time; publish_time = receive time. The chunk in
progress is ended and the file flushed at least every ``flush_s`` (<= 1 s), so a kill -9
loses at most that; SIGINT/SIGTERM finish the file with its summary and index.

The subscriber is Zenoh's advanced subscriber (``zenoh.ext``): it detects the stack's
advanced publishers when they appear, even after itself, and fetches their cached history
(publisher.py), so a recorder started before the stack records it from its first message.
Gaps it detects and cannot recover (sample-miss listener: a source and a count) are
counted in ``missed`` and listed in ``gaps`` of the exit JSON, and written in each file's
MCAP metadata ``vehicle_stack.recorder`` (``missed``, ``gaps`` as JSON). Samples that left
the publisher's cache before the recorder joined are not reported by Zenoh.

The advanced subscriber of eclipse-zenoh 1.10 drops a publisher's cached history when that
publisher's live samples reach it first (its history arrives older than what it has
delivered): a recorder joining a running stack lost the start of some topics, silently
(seen here in about 1 join in 3 with 12 topics on a loaded machine). So the recorder
checks each source's first sequence number: when it is not 0, a thread of its own asks
that publisher's cache for the samples before it (the query zenoh-ext's own recovery
sends: ``KEY/@adv/*/<zid>/<eid>/**?_sn=..N``) and writes what comes back
(``recovered`` in the exit JSON). They follow the live ones in the file; their log_time
puts them in place for a reader in log-time order (Foxglove, ``iter_messages``).

A queryable ``vehicle_stack/recorder/<pid>`` answers with the counts so far (a replay
waits on it before stopping the recorder, so that nothing in flight is cut off).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO, Any

import zenoh
import zenoh.ext
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from zstandard import ZstdError

from vehicle_stack.io.progress import StatusLine
from vehicle_stack.telemetry.schemas import SCHEMAS, topic_of
from vehicle_stack.telemetry.zenoh_conf import zenoh_config

STATS_ROOT = "vehicle_stack/recorder"
GENERIC_SCHEMA: dict[str, Any] = {"type": "object"}
METADATA_NAME = "vehicle_stack.recorder"
MAX_GAPS = 100  # gaps listed (all are counted)
HISTORY_TIMEOUT_S = 10.0  # a publisher's cache answering the recorder's own history query


def stats_key(pid: int) -> str:
    return f"{STATS_ROOT}/{pid}"


class Recorder:
    def __init__(
        self,
        out: Path,
        key: str = "vehicle/**",
        listen: Sequence[str] = (),
        connect: Sequence[str] = (),
        flush_s: float = 0.5,
        queue_size: int = 1_000_000,
        chunk_size: int = 1024 * 1024,
        rotate_mb: float | None = None,
        rotate_s: float | None = None,
    ) -> None:
        self.out = out
        self.key = key
        self.files: list[Path] = []
        self.rotate_bytes = rotate_mb * 1e6 if rotate_mb else None
        self.rotate_s = rotate_s or None
        self._chunk_size = chunk_size
        self.flush_s = min(flush_s, 1.0)
        self.received = 0
        self.written = 0
        self.dropped = 0
        self.topics: dict[str, int] = {}  # key expression -> messages written
        self.missed = 0  # samples the advanced subscriber saw missing
        self.gaps: list[dict[str, Any]] = []  # the first MAX_GAPS: source, missed, t_ns
        self._file_gaps: list[dict[str, Any]] = []  # of the file being written
        self._file_missed = 0
        self._queue: queue.Queue[tuple[str, bytes, int]] = queue.Queue(maxsize=queue_size)
        self.recovered = 0  # samples fetched from a publisher's cache by the recorder itself
        self._first_sn: dict[tuple[str, int], int] = {}  # source (zid, eid) -> first sn
        self._early_sn: dict[tuple[str, int], set[int]] = {}  # written, below the first
        self._sources_lock = threading.Lock()
        self._history_wanted: queue.Queue[tuple[str, int, int]] = queue.Queue()
        self._stop = threading.Event()
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        out.parent.mkdir(parents=True, exist_ok=True)
        self._open(out)
        self._session = zenoh.open(zenoh_config(listen, connect))
        self._sub = zenoh.ext.declare_advanced_subscriber(
            self._session,
            key,
            self._on_sample,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
            recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
            subscriber_detection=True,
        )
        self._misses = self._sub.sample_miss_listener(self._on_miss)
        self._stats = self._session.declare_queryable(stats_key(os.getpid()), self._on_query)
        self._history = threading.Thread(target=self._fetch_history, name="history", daemon=True)
        self._history.start()

    def _open(self, path: Path) -> None:
        self.files.append(path)
        self._file: IO[bytes] = path.open("wb")
        self._writer = Writer(
            self._file, compression=CompressionType.ZSTD, chunk_size=self._chunk_size
        )
        self._writer.start(profile="", library="vehicle-stack")
        self._file.flush()
        self._channels = {}
        self._opened = time.monotonic()

    def _maybe_rotate(self) -> None:
        """A new file (``NAME.001.mcap``, ...) once this one is past its size or age; the
        finished one keeps its summary and index."""
        too_big = self.rotate_bytes is not None and self._file.tell() >= self.rotate_bytes
        too_old = self.rotate_s is not None and time.monotonic() - self._opened >= self.rotate_s
        if too_big or too_old:
            self._finish_file()
            n = len(self.files)
            self._open(self.out.with_name(f"{self.out.stem}.{n:03d}{self.out.suffix}"))

    # -- Zenoh threads: enqueue only ----------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        if self._admit(sample, recovered=False):
            self._enqueue(sample)

    def _admit(self, sample: zenoh.Sample, recovered: bool) -> bool:
        """Each source's samples once. Its first one sets where the recorder's own history
        query ends; below it, Zenoh's late history (it came out of order here, too) and the
        recorder's replies are told apart by sequence number."""
        info = sample.source_info
        if info is None:
            return not recovered
        source, sn = (str(info.source_id.zid), int(info.source_id.eid)), int(info.source_sn)
        with self._sources_lock:
            first = self._first_sn.setdefault(source, sn)
            if first == sn and not recovered:
                if sn > 0:  # what is before it in the publisher's cache
                    self._history_wanted.put((*source, sn))
                return True
            if sn >= first:
                return not recovered  # Zenoh's live ones; replies were asked for less
            early = self._early_sn.setdefault(source, set())
            if sn in early:
                return False
            early.add(sn)
            return True

    def _enqueue(self, sample: zenoh.Sample) -> None:
        try:
            self._queue.put_nowait((str(sample.key_expr), sample.payload.to_bytes(), 0))
            self.received += 1
        except queue.Full:
            self.dropped += 1

    def _fetch_history(self) -> None:
        """Until stopped: the cached samples before a source's first one (module doc)."""
        while not self._stop.is_set():
            try:
                zid, eid, sn = self._history_wanted.get(timeout=0.1)
            except queue.Empty:
                continue
            selector = f"{self.key}/@adv/*/{zid}/{eid}/**?_sn=..{sn - 1}"
            replies = self._session.get(
                selector,
                accept_replies=zenoh.ReplyKeyExpr.ANY,  # the samples keep their own keys
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=HISTORY_TIMEOUT_S,
            )
            for reply in replies:
                if reply.ok is not None and self._admit(reply.ok, recovered=True):
                    self._enqueue(reply.ok)
                    self.recovered += 1

    def _on_miss(self, miss: zenoh.ext.Miss) -> None:
        n = int(miss.nb)
        gap = {"source": str(miss.source), "missed": n, "t_ns": time.time_ns()}
        self.missed += n
        self._file_missed += n
        if len(self.gaps) < MAX_GAPS:
            self.gaps.append(gap)
        if len(self._file_gaps) < MAX_GAPS:
            self._file_gaps.append(gap)

    def _finish_file(self) -> None:
        """The gaps seen while this file was open as its metadata, then summary and index."""
        gaps, self._file_gaps = self._file_gaps, []
        missed, self._file_missed = self._file_missed, 0
        self._writer.add_metadata(METADATA_NAME, {"missed": str(missed), "gaps": json.dumps(gaps)})
        self._writer.finish()
        self._file.close()

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, json.dumps(self.stats()).encode())

    def stats(self) -> dict[str, Any]:
        return {
            "received": self.received,
            "written": self.written,
            "dropped": self.dropped,
            "missed": self.missed,
        }

    # -- writer (main thread) -----------------------------------------------------------
    def _channel(self, key: str) -> int:
        cid = self._channels.get(key)
        if cid is None:
            topic = topic_of(key)
            schema = SCHEMAS.get(topic, GENERIC_SCHEMA)
            name = str(schema.get("title", topic))
            sid = self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
            cid = self._writer.register_channel(key, "json", sid)
            self._channels[key] = cid
            self._sequence[cid] = 0
        return cid

    def _write(self, key: str, data: bytes) -> None:
        now = time.time_ns()
        log_time = now
        try:
            payload = json.loads(data)
            for name in ("t_log_ns", "t_ns"):  # the frames' own time first
                stamp = payload.get(name)
                if isinstance(stamp, int) and stamp >= 0:
                    log_time = stamp
                    break
        except (ValueError, AttributeError):
            pass  # not our JSON: still recorded, at the receive time
        cid = self._channel(key)
        seq = self._sequence[cid]
        self._sequence[cid] = seq + 1
        self._writer.add_message(cid, log_time, data, now, sequence=seq)
        self.written += 1
        self.topics[key] = self.topics.get(key, 0) + 1

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> dict[str, Any]:
        """Write until stop(); then finish the file. Returns the exit JSON (docs/design.md)."""
        last_flush = time.monotonic()
        dirty = False
        while not self._stop.is_set():
            timeout = max(self.flush_s - (time.monotonic() - last_flush), 0.0)
            try:
                key, data, _ = self._queue.get(timeout=min(timeout, 0.1))
                self._write(key, data)
                dirty = True
            except queue.Empty:
                pass
            if time.monotonic() - last_flush >= self.flush_s:
                if dirty:
                    self._writer.flush()  # ends the chunk in progress, writes, flushes
                    dirty = False
                    self._maybe_rotate()
                last_flush = time.monotonic()
        return self.finish()

    def finish(self) -> dict[str, Any]:
        self._history.join()
        self._misses.undeclare()
        self._sub.undeclare()
        self._stats.undeclare()
        while True:
            try:
                key, data, _ = self._queue.get_nowait()
            except queue.Empty:
                break
            self._write(key, data)
        self._finish_file()
        self._session.close()
        return {
            "messages": self.written,
            "topics": dict(sorted(self.topics.items())),
            "dropped": self.dropped,
            "missed": self.missed,
            "recovered": self.recovered,
            "gaps": self.gaps,
            "out": str(self.out),
            "files": [str(f) for f in self.files],
        }


def record(
    out: Path,
    key: str,
    listen: Sequence[str],
    connect: Sequence[str],
    flush_s: float,
    rotate_mb: float | None = None,
    rotate_s: float | None = None,
    status_s: float = 0.0,
    parent_pid: int | None = None,
) -> dict[str, Any]:
    """The ``record`` command: run until SIGINT/SIGTERM; ``status_s``: a status line on
    stderr that often (messages, rate, drops, gaps, bytes). ``parent_pid``: also stop,
    finishing the file, once that process is no longer this one's parent (it died: a
    ``replay --record`` killed, even with SIGKILL, does not leave its recorder behind)."""
    # handlers first: a signal that arrives while the session opens still stops cleanly
    started: list[Recorder] = []
    stopping = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stopping.set()
        for r in started:
            r.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rec = Recorder(out, key, listen, connect, flush_s, rotate_mb=rotate_mb, rotate_s=rotate_s)
    started.append(rec)
    if stopping.is_set():
        rec.stop()
    if parent_pid is not None:
        threading.Thread(
            target=_stop_when_orphaned, args=(parent_pid, stopping, rec), daemon=True
        ).start()
    status = StatusLine("record", status_s, rec.stats, _status_text).start()
    try:
        return rec.run()
    finally:
        status.stop()


PARENT_POLL_S = 0.5


def _stop_when_orphaned(parent_pid: int, stopping: threading.Event, rec: Recorder) -> None:
    """Stop the recorder once ``parent_pid`` is no longer the parent (re-parented: the
    parent died)."""
    while not stopping.wait(PARENT_POLL_S):
        if os.getppid() != parent_pid:
            print(
                f"vehicle-stack: record: parent {parent_pid} is gone: finishing the file",
                file=sys.stderr,
            )
            stopping.set()
            rec.stop()


def _status_text(now: dict[str, Any], last: dict[str, Any], dt: float) -> str:
    rate = (now["received"] - last["received"]) / dt
    return (
        f"{now['received']:,} messages ({rate:,.0f}/s), {now['written']:,} written, "
        f"dropped {now['dropped']}, missed {now['missed']}"
    )


# -- reading back ------------------------------------------------------------------------
@dataclass(frozen=True)
class Recorded:
    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    def json(self) -> dict[str, Any]:
        value = json.loads(self.data)
        assert isinstance(value, dict)
        return value


def read_mcap(path: Path) -> Iterator[Recorded]:
    """Every message of a finished MCAP file, in file order (the official reader)."""
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            yield Recorded(
                channel.topic,
                message.log_time,
                message.publish_time,
                message.sequence,
                message.data,
            )


def read_mcap_tolerant(path: Path) -> list[Recorded]:
    """The messages of a possibly unfinished file (recorder killed): records are read in
    order until the file ends or a record is cut off; no summary or index needed."""
    channels: dict[int, Channel] = {}
    out: list[Recorded] = []
    with path.open("rb") as f:
        reader = StreamReader(f)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    continue
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels[record.channel_id]
                    out.append(
                        Recorded(
                            ch.topic,
                            record.log_time,
                            record.publish_time,
                            record.sequence,
                            record.data,
                        )
                    )
        except (McapError, EOFError, ValueError, KeyError, struct.error, ZstdError):
            pass  # the cut-off record: everything before it is kept
    return out
