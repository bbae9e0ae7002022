"""Fleet runs on a LocalCluster: the same hashes and metrics as single replays, a corrupt
log failing only its own row, a timeout, an unreachable scheduler."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

from tests.conftest import run_cli
from tests.fleet.conftest import FleetDrives, FleetRunResult
from vehicle_stack.fleet.table import read_table

DETERMINISTIC = ("commands_sha256", "frames", "frames_used", "duration_s")


def test_each_drive_as_its_single_replay(
    local_fleet: FleetRunResult, fleet_drives: FleetDrives
) -> None:
    assert local_fleet.rc == 3, local_fleet.stderr  # one drive failed
    rows = {r["drive"]: r for r in read_table(Path(local_fleet.result["table"]))}
    assert sorted(rows) == ["a", "b", "bad", "long"]
    for name in ("a", "b", "long"):
        single = fleet_drives.single[name]
        row = rows[name]
        assert row["ok"] is True and row["error"] is None
        for key in DETERMINISTIC:
            assert row[key] == single[key], (name, key)
        assert row["ekf.rmse_m"] == single["ekf"]["rmse_m"]
        assert row["control.energy_kwh"] == single["control"]["energy_kwh"]
        written = json.loads((local_fleet.out / "drives" / name / "replay.json").read_text())
        assert written["commands_sha256"] == single["commands_sha256"]
    assert len({rows[n]["commands_sha256"] for n in ("a", "b", "long")}) == 3
    assert (local_fleet.out / "fleet.png").stat().st_size > 10_000


def test_a_corrupt_log_fails_its_row_with_the_replay_reason(
    local_fleet: FleetRunResult,
) -> None:
    single = run_cli(["replay", str(local_fleet.listing.parent / "bad.log")])
    assert single.rc == 2
    reason = single.err.strip().removeprefix("vehicle-stack: ")
    assert "\n" not in reason and "unreadable" in reason
    assert local_fleet.result["failed"] == {"bad": reason}
    assert local_fleet.result["replayed"] == 3
    rows = {r["drive"]: r for r in read_table(Path(local_fleet.result["table"]))}
    assert rows["bad"]["ok"] is False and rows["bad"]["error"] == reason
    assert rows["bad"]["commands_sha256"] is None
    assert not (local_fleet.out / "drives" / "bad" / "replay.json").exists()


def test_the_csv_table_is_the_parquet_table(local_fleet: FleetRunResult) -> None:
    parquet = read_table(Path(local_fleet.result["table"]))
    csv_rows = read_table(Path(local_fleet.result["csv"]))
    assert [r["drive"] for r in csv_rows] == [r["drive"] for r in parquet]
    assert [r["commands_sha256"] for r in csv_rows] == [r["commands_sha256"] for r in parquet]
    assert [r["frames"] for r in csv_rows] == [r["frames"] for r in parquet]


def test_a_drive_past_its_timeout_is_cancelled(fleet_drives: FleetDrives, tmp_path: Path) -> None:
    run = run_cli(
        [
            *("fleet", "replay", str(fleet_drives.long), "--out", str(tmp_path)),
            *("--workers", "1", "--timeout-s", "0.5", "--json"),
        ]
    )
    assert run.rc == 3, run.err
    reason = run.json()["failed"]["long"]
    match = re.fullmatch(r"timed out after 0\.5 s \((\d+) frames replayed\)", reason)
    assert match is not None, reason
    assert int(match[1]) % 10_000 == 0 and int(match[1]) < 37_000  # at a check, before the end
    row = read_table(Path(run.json()["table"]))[0]
    assert row["ok"] is False and row["task_wall_s"] < 30


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_unreachable_scheduler_is_exit_2_one_line(
    fleet_drives: FleetDrives, tmp_path: Path
) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "vehicle_stack", "fleet", "replay", str(fleet_drives.folder)]
    cmd += ["--out", str(tmp_path), "--scheduler", address, "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"vehicle-stack: fleet: scheduler {address} unreachable")
