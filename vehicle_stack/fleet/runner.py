"""Running the drives on Dask: a ``LocalCluster`` on 127.0.0.1 or an existing scheduler,
one task per drive (``task.replay_drive``), at most ``WINDOW_PER_THREAD`` tasks a worker
thread in flight, ``retries`` for tasks whose worker died, a deadline per task, and
Ctrl-C keeping the outcomes finished so far."""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError
from vehicle_stack.fleet.drives import Drive
from vehicle_stack.fleet.task import Outcome, replay_drive

WINDOW_PER_THREAD = 2  # tasks in flight per worker thread: one running, one queued
CONNECT_TIMEOUT_S = 5.0
HANG_GRACE_S = 30.0  # past the task-side deadline, the client cancels the future itself
RETRIES = 2


@dataclass
class FleetRun:
    outcomes: list[Outcome] = field(default_factory=list)
    interrupted: bool = False
    workers: int = 0
    scheduler: str = ""
    wall_s: float = 0.0


def open_client(workers: int, scheduler: str | None) -> Any:
    """A Dask client: to ``scheduler`` (InputError, one line, when unreachable) or to a new
    ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1, no dashboard."""
    from distributed import Client, LocalCluster

    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"fleet: scheduler {scheduler} unreachable: {reason}") from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            client.close()
            raise InputError(
                f"fleet: scheduler {scheduler} has no workers after {CONNECT_TIMEOUT_S:g} s"
            ) from None
        return client
    with warnings.catch_warnings():
        # with the dashboard off the scheduler still serves its health routes, on
        # 127.0.0.1 (its host) at 8787 or, when taken, any free port: that is no news
        warnings.filterwarnings("ignore", message="Port 8787 is already in use")
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    return Client(cluster)


def _failed(drive: Drive, reason: str) -> Outcome:
    return Outcome(drive.name, str(drive.log), False, reason, "", 0.0, 0.0, None)


def run_fleet(
    drives: Sequence[Drive],
    out: Path,
    workers: int = 2,
    scheduler: str | None = None,
    record: bool = False,
    timeout_s: float | None = None,
    retries: int = RETRIES,
    on_outcome: Callable[[Outcome], None] | None = None,
    on_start: Callable[[FleetRun], None] | None = None,
) -> FleetRun:
    """Every drive replayed once; outcomes in the order they finished. ``on_start`` is
    called once the cluster is up, ``on_outcome`` as each drive finishes."""
    from distributed import wait

    run = FleetRun()
    t0 = time.perf_counter()
    client = open_client(workers, scheduler)
    try:
        run.scheduler = str(client.scheduler.address)
        threads = max(1, sum(client.nthreads().values()))
        run.workers = len(client.nthreads())
        if on_start is not None:
            on_start(run)
        queue = list(drives)[::-1]
        pending: dict[Any, tuple[Drive, float]] = {}
        backstop = None if timeout_s is None else WINDOW_PER_THREAD * timeout_s + HANG_GRACE_S

        def finish(outcome: Outcome) -> None:
            run.outcomes.append(outcome)
            if on_outcome is not None:
                on_outcome(outcome)

        try:
            while queue or pending:
                while queue and len(pending) < WINDOW_PER_THREAD * threads:
                    d = queue.pop()
                    fut = client.submit(
                        replay_drive,
                        d,
                        out,
                        record,
                        timeout_s,
                        key=f"replay-{d.name}-{time.time_ns()}",
                        retries=retries,
                        pure=False,
                    )
                    pending[fut] = (d, time.monotonic())
                try:
                    done = wait(list(pending), timeout=1.0, return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    done = set()
                for fut in done:
                    d, _ = pending.pop(fut)
                    if fut.status == "finished":
                        finish(fut.result())
                    elif fut.status == "error":
                        exc = fut.exception()
                        finish(_failed(d, f"{type(exc).__name__}: {exc}".splitlines()[0]))
                    else:  # cancelled or lost by the scheduler
                        finish(_failed(d, f"task {fut.status}"))
                if backstop is not None:
                    now = time.monotonic()
                    for fut, (d, started) in list(pending.items()):
                        if now - started > backstop:
                            fut.cancel()
                            del pending[fut]
                            finish(_failed(d, f"timed out after {timeout_s:g} s (cancelled)"))
        except KeyboardInterrupt:
            run.interrupted = True
            client.cancel(list(pending))
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None:
            cluster.close()
        run.wall_s = time.perf_counter() - t0
    return run
