"""The per-drive task: the same function as ``vehicle-stack replay`` (``replay_log``), its
JSON written to ``OUT/drives/NAME/replay.json`` (with ``record``, its MCAP beside it), and
an outcome the table makes one row of. Runs on a Dask worker or in-process alike."""

from __future__ import annotations

import json
import os
import resource
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError
from vehicle_stack.fleet.drives import Drive

PROGRESS_EVERY = 10_000  # frames between replay_json's progress calls (the deadline check)


class DriveTimeout(Exception):
    """A drive's replay ran past its deadline (``--timeout-s``)."""


@dataclass(frozen=True)
class Outcome:
    """What a task returns: the replay JSON, or the one-line reason it failed."""

    drive: str
    log: str
    ok: bool
    error: str | None
    worker: str  # host:pid of the process that ran it
    task_wall_s: float
    worker_rss_mb: float  # the worker's resident memory after the task
    replay: dict[str, Any] | None
    started_unix: float = 0.0  # when the task began and ended on its worker (epoch s)
    finished_unix: float = 0.0


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def rss_mb() -> float:
    """This process's resident set size now (Linux /proc), else its peak (getrusage)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def drive_dir(out: Path, name: str) -> Path:
    return out / "drives" / name


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Written whole or not at all (a rerun after a killed worker overwrites it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def replay_drive(
    drive: Drive, out: Path, record: bool = False, timeout_s: float | None = None
) -> Outcome:
    """Replay one drive as ``vehicle-stack replay`` does.

    A bad log or input (InputError) and a replay past ``timeout_s`` (checked every
    PROGRESS_EVERY frames) fail this drive's outcome with a one-line reason; anything
    else raises, for Dask to retry."""
    from vehicle_stack.stack.replay import replay_log

    t0, started = time.perf_counter(), time.time()
    folder = drive_dir(out, drive.name)
    folder.mkdir(parents=True, exist_ok=True)

    def deadline(frames: int) -> None:
        if timeout_s is not None and time.perf_counter() - t0 > timeout_s:
            raise DriveTimeout(f"timed out after {timeout_s:g} s ({frames} frames replayed)")

    result: dict[str, Any] | None = None
    error: str | None = None
    try:
        result = replay_log(
            drive.log,
            config_path=drive.config,
            profile=drive.profile,
            map_path=drive.map,
            route_path=drive.route,
            plan_path=drive.plan,
            record=folder / "replay.mcap" if record else None,
            progress=deadline if timeout_s is not None else None,
        )
    except (InputError, DriveTimeout) as exc:
        error = str(exc)
    if result is not None:
        _write_json(folder / "replay.json", result)
    return Outcome(
        drive=drive.name,
        log=str(drive.log),
        ok=error is None,
        error=error,
        worker=worker_id(),
        task_wall_s=time.perf_counter() - t0,
        worker_rss_mb=rss_mb(),
        replay=result,
        started_unix=started,
        finished_unix=time.time(),
    )
