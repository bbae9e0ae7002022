"""``fleet replay`` on the bundled folder, Ctrl-C keeping the finished rows, and
``fleet baseline-set``."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import BUNDLED_PAPER_LOG, REPLAY_DIR, default_sigint, replay_json, run_cli
from tests.fleet.conftest import FleetDrives
from vehicle_stack.fleet.table import read_table


@pytest.mark.slow
def test_the_bundled_replay_folder_runs_as_a_fleet(tmp_path: Path) -> None:
    run = run_cli(["fleet", "replay", str(REPLAY_DIR), "--out", str(tmp_path), "--json"])
    assert run.rc == 0, run.err
    rows = {r["drive"]: r for r in read_table(Path(run.json()["table"]))}
    assert sorted(rows) == ["hilly-drive", "paper-sim"]
    assert all(r["ok"] for r in rows.values())
    single = replay_json(BUNDLED_PAPER_LOG)
    assert rows["paper-sim"]["commands_sha256"] == single["commands_sha256"]
    assert rows["paper-sim"]["ekf.rmse_m"] == single["ekf"]["rmse_m"]


def test_ctrl_c_keeps_the_rows_finished_so_far(fleet_drives: FleetDrives, tmp_path: Path) -> None:
    listing = tmp_path / "drives.csv"
    logs = [fleet_drives.folder / "a.log", fleet_drives.long, fleet_drives.folder / "b.log"]
    listing.write_text("log\n" + "".join(f"{p}\n" for p in logs))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "vehicle_stack", "fleet", "replay", str(listing)]
    cmd += ["--out", str(out), "--workers", "1", "--json"]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,  # the child takes Ctrl-C whatever this process left set
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "drives" / "a" / "replay.json").exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        time.sleep(0.5)  # the long drive is running
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    summary = json.loads(stdout)
    assert summary["interrupted"] is True
    rows = read_table(Path(summary["table"]))
    assert [r["drive"] for r in rows] == ["a"]
    assert rows[0]["commands_sha256"] == fleet_drives.single["a"]["commands_sha256"]


def test_baseline_set_then_no_regression(tmp_path: Path) -> None:
    folder = tmp_path / "set"
    made = run_cli(
        [
            "fleet",
            "baseline-set",
            str(folder),
            "--drives",
            "1",
            "--no-bundled",
            "--workers",
            "1",
            "--json",
        ]
    )
    assert made.rc == 0, made.err
    listing = folder / "drives.csv"
    assert listing.read_text().splitlines()[0] == "log"
    baseline = folder / "baseline.parquet"
    assert made.json()["baseline_written"] == str(baseline)
    assert [r["drive"] for r in read_table(baseline)] == ["paper-sim-seed1"]
    again = run_cli(
        [
            "fleet",
            "replay",
            str(listing),
            "--out",
            str(tmp_path / "again"),
            "--baseline",
            str(baseline),
            "--workers",
            "1",
            "--json",
        ]
    )
    assert again.rc == 0, again.err
    assert again.json()["regressions"] == []


def test_record_writes_each_drives_mcap(fleet_drives: FleetDrives, tmp_path: Path) -> None:
    from vehicle_stack.telemetry.recorder import read_mcap

    run = run_cli(
        [
            "fleet",
            "replay",
            str(fleet_drives.folder / "a.log"),
            "--out",
            str(tmp_path),
            "--workers",
            "1",
            "--record",
            "--json",
        ]
    )
    assert run.rc == 0, run.err
    written = json.loads((tmp_path / "drives" / "a" / "replay.json").read_text())
    assert written["mcap"] == str(tmp_path / "drives" / "a" / "replay.mcap")
    assert written["commands_sha256"] == fleet_drives.single["a"]["commands_sha256"]
    assert len(list(read_mcap(Path(written["mcap"])))) == written["recording"]["messages"] > 0
