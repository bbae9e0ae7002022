"""A run published through Zenoh to a recorder subprocess (``replay --record``, ``demo``).

The stack's publisher listens on a free loopback port; ``vehicle-stack record`` is started
as another process connecting to it. Publishing starts once the recorder's subscription is
seen; at the end the publisher's queue is drained, the recorder is asked (Zenoh query) until
it has received everything published, then stopped with SIGINT, which finishes the file.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from vehicle_stack.config import TelemetryConfig
from vehicle_stack.errors import InputError
from vehicle_stack.telemetry.publisher import TelemetryPublisher
from vehicle_stack.telemetry.recorder import stats_key
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint

log = logging.getLogger(__name__)

START_TIMEOUT_S = 30.0
DRAIN_TIMEOUT_S = 60.0


class RecordedRun:
    def __init__(
        self,
        out: Path,
        vehicle_id: str,
        config: TelemetryConfig,
        lossless: bool = True,  # offline: a replay faster than real time is recorded whole
        flush_s: float | None = None,
    ) -> None:
        self.out = out
        self.endpoint = endpoint = free_tcp_endpoint()
        self.publisher = TelemetryPublisher(
            vehicle_id,
            listen=[endpoint],
            queue_size=config.queue_size,
            key_root=config.key_root,
            lossless=lossless,
            cache_samples=config.cache_samples,
        )
        cmd = [
            sys.executable,
            "-m",
            "vehicle_stack",
            "record",
            "--out",
            str(out),
            "--connect",
            endpoint,
            "--key",
            config.recorder_key,
            "--flush-s",
            str(flush_s if flush_s is not None else config.flush_s),
            "--status-s",
            "0",  # the run's own progress says it all
            "--parent-pid",  # a killed run does not leave its recorder behind
            str(os.getpid()),
        ]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        if not self.publisher.wait_matched(START_TIMEOUT_S):
            self._abort()
            raise InputError(f"{out}: the recorder did not subscribe in {START_TIMEOUT_S:.0f} s")

    def _abort(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.publisher.close(drain=False)

    def recorder_stats(self) -> dict[str, Any] | None:
        for data in self.publisher.query(stats_key(self.proc.pid), timeout_s=1.0):
            value = json.loads(data)
            if isinstance(value, dict):
                return value
        return None

    def finish(self) -> dict[str, Any]:
        """Drain, wait for the recorder to have it all, SIGINT it; its exit JSON plus the
        published count."""
        self.publisher.drain()
        published = self.publisher.count
        deadline = time.monotonic() + DRAIN_TIMEOUT_S
        while time.monotonic() < deadline and self.proc.poll() is None:
            stats = self.recorder_stats()
            if stats is not None and stats["received"] + stats["dropped"] >= published:
                break
            time.sleep(0.05)
        else:
            log.warning("recorder: not everything published was seen before the stop")
        self.proc.send_signal(signal.SIGINT)
        stdout, _ = self.proc.communicate(timeout=DRAIN_TIMEOUT_S)
        dropped = self.publisher.dropped
        self.publisher.close()
        try:
            result = json.loads(stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            raise InputError(
                f"{self.out}: the recorder exited with {self.proc.returncode}"
            ) from None
        return {
            "path": str(self.out),
            "messages": result["messages"],
            "published": published,
            "publish_dropped": dropped,
            "recorder_dropped": result["dropped"],
            "recorder_missed": result.get("missed", 0),
            "topics": result["topics"],
            "bytes": self.out.stat().st_size,
        }
