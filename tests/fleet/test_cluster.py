"""A real multi-process Dask cluster, started here: ``dask scheduler`` and two ``dask
worker`` processes on 127.0.0.1 (no nanny: a worker is its own process, so kill -9 ends
it). The fleet run against it gives the local run's table; a worker killed mid-task has
its drive rerun on the other worker, and the table is still the same."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import run_cli
from tests.fleet.conftest import FleetDrives, FleetRunResult
from tests.fleet.test_runner import free_port
from vehicle_stack.fleet.table import read_table, stable

DASK = Path(sys.executable).parent / "dask"
START_TIMEOUT_S = 90.0


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]]


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = (tmp_path / "dask.log").open("wb")
    common = {"stdout": logs, "stderr": subprocess.STDOUT, "cwd": tmp_path}
    scheduler = subprocess.Popen(
        [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        **common,  # type: ignore[call-overload]
    )
    worker_cmd = [str(DASK), "worker", address, "--host", "127.0.0.1", "--nthreads", "1"]
    worker_cmd += ["--no-nanny", "--no-dashboard", "--death-timeout", "60"]
    procs = [scheduler]
    try:
        workers = [subprocess.Popen(worker_cmd, **common) for _ in range(2)]  # type: ignore[call-overload]
        procs += workers
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield Cluster(address, scheduler, workers)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)
        logs.close()


def test_a_cluster_run_is_the_local_run(
    cluster: Cluster, local_fleet: FleetRunResult, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    run = run_cli(
        [
            *("fleet", "replay", str(local_fleet.listing), "--out", str(out)),
            *("--scheduler", cluster.address, "--json"),
        ]
    )
    assert run.rc == 3, run.err  # the corrupt log, as locally
    assert run.json()["workers"] == 2
    rows = read_table(Path(run.json()["table"]))
    assert stable(rows) == stable(read_table(Path(local_fleet.result["table"])))
    assert len({r["worker"] for r in rows if r["ok"]}) == 2  # both workers took drives


def test_a_worker_killed_mid_task_is_rerun_and_the_table_unchanged(
    cluster: Cluster, local_fleet: FleetRunResult, tmp_path: Path
) -> None:
    from distributed import Client

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "vehicle_stack", "fleet", "replay", str(local_fleet.listing)]
    cmd += ["--out", str(out), "--scheduler", cluster.address, "--json"]
    fleet = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with Client(cluster.address, timeout=30) as client:
            pids = client.run(os.getpid)
            deadline = time.monotonic() + 120
            victim = None
            while victim is None and time.monotonic() < deadline:
                if (out / "drives" / "long").exists():  # the long drive's task has started
                    for addr, keys in client.processing().items():
                        if any(str(k).startswith("replay-long-") for k in keys):
                            victim = addr
                time.sleep(0.2)
            assert victim is not None, "the long drive never started"
            time.sleep(1.0)  # well inside its replay (about 37,000 frames)
            assert not (out / "drives" / "long" / "replay.json").exists()
            os.kill(pids[victim], signal.SIGKILL)
        stdout, stderr = fleet.communicate(timeout=300)
    finally:
        if fleet.poll() is None:
            fleet.kill()
            fleet.communicate()
    assert fleet.returncode == 3, stderr
    summary = json.loads(stdout)
    assert list(summary["failed"]) == ["bad"]
    rows = read_table(Path(summary["table"]))
    assert stable(rows) == stable(read_table(Path(local_fleet.result["table"])))
    long_row = next(r for r in rows if r["drive"] == "long")
    assert not long_row["worker"].endswith(f":{pids[victim]}")  # rerun elsewhere
    survivors = [p for p in cluster.workers if p.poll() is None]
    assert len(survivors) == 1
    assert long_row["worker"].endswith(f":{survivors[0].pid}")


def test_a_scheduler_without_workers_is_exit_2_one_line(
    fleet_drives: FleetDrives, tmp_path: Path
) -> None:
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    cmd = [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
    scheduler = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with Client(address, timeout=START_TIMEOUT_S):
            pass
        fleet = [sys.executable, "-m", "vehicle_stack", "fleet", "replay"]
        fleet += [str(fleet_drives.folder), "--out", str(tmp_path), "--scheduler", address]
        proc = subprocess.run(fleet, capture_output=True, text=True, timeout=120)
    finally:
        scheduler.terminate()
        scheduler.wait(timeout=20)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"vehicle-stack: fleet: scheduler {address} has no workers after 5 s"
    ]
