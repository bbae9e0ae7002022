"""Regression against a baseline table: the tolerance table, and the CLI's exit 1 with
its diff table (drive, field, baseline, now)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tests.conftest import run_cli
from tests.fleet.conftest import FleetDrives, FleetRunResult
from vehicle_stack.fleet.regression import EXACT, IGNORE, compare, diff_table, tolerance
from vehicle_stack.fleet.table import read_table, write_table


def row(**kw: Any) -> dict[str, Any]:
    base = {"drive": "d", "ok": True, "error": None, "commands_sha256": "ab", "frames": 10}
    base.update({"ekf.rmse_m": 0.2, "control.energy_kwh": 0.5, "wall_s": 3.0})
    return {**base, **kw}


def test_the_tolerance_table() -> None:
    assert tolerance("commands_sha256") == EXACT
    assert tolerance("wall_s") == IGNORE and tolerance("worker") == IGNORE
    assert tolerance("ekf.rmse_m") == (0.01, 1e-6)
    assert compare([row()], [row(wall_s=9.0, **{"ekf.rmse_m": 0.205})]) == []
    diffs = compare([row()], [row(commands_sha256="cd", **{"ekf.rmse_m": 0.25})])
    assert [(d.field, d.baseline, d.now) for d in diffs] == [
        ("commands_sha256", "ab", "cd"),
        ("ekf.rmse_m", 0.2, 0.25),
    ]
    assert [d.field for d in compare([row()], [row(frames=11)])] == ["frames"]
    assert [d.field for d in compare([row()], [row(**{"control.energy_kwh": 0.51})])] == [
        "control.energy_kwh"
    ]
    missing = compare([row(), row(drive="e")], [row(), row(drive="new")])
    assert [(d.drive, d.field) for d in missing] == [("e", "drive")]  # a new drive is not one
    failing = compare([row()], [row(ok=False, error="x: unreadable", commands_sha256=None)])
    assert {d.field for d in failing} == {"ok", "error", "commands_sha256"}
    text = diff_table(diffs).splitlines()
    assert text[0].split() == ["drive", "field", "baseline", "now"]
    assert text[1].split() == ["d", "commands_sha256", "ab", "cd"]


def test_a_regression_exits_1_with_its_diff_table(
    local_fleet: FleetRunResult, fleet_drives: FleetDrives, tmp_path: Path
) -> None:
    rows = [r for r in read_table(Path(local_fleet.result["table"])) if r["drive"] in "ab"]
    assert [r["drive"] for r in rows] == ["a", "b"]
    assert compare(rows, rows) == []
    tampered = [dict(r) for r in rows]
    tampered[0]["commands_sha256"] = "0" * 64
    tampered[1]["ekf.rmse_m"] += 0.5
    write_table(tampered, tmp_path / "tampered")
    base = ["fleet", "replay", str(fleet_drives.folder), "--workers", "1", "--json"]
    run = run_cli(
        [*base, "--out", str(tmp_path / "r1"), "--baseline", str(tmp_path / "tampered.parquet")]
    )
    assert run.rc == 1, run.err
    found = [(d["drive"], d["field"]) for d in run.json()["regressions"]]
    assert found == [("a", "commands_sha256"), ("b", "ekf.rmse_m")]
    table = [
        line.split() for line in run.err.splitlines() if line.startswith(("drive ", "a ", "b "))
    ]
    assert table[0] == ["drive", "field", "baseline", "now"]
    assert table[1] == ["a", "commands_sha256", "0" * 64, rows[0]["commands_sha256"]]
    # --update-baseline writes this run's table; it is no regression against itself
    new = tmp_path / "new.parquet"
    update = run_cli(
        [*base, "--out", str(tmp_path / "r2"), "--baseline", str(new), "--update-baseline"]
    )
    assert update.rc == 0, update.err
    assert update.json()["baseline_written"] == str(new)
    assert compare(read_table(new), read_table(Path(run.json()["table"]))) == []
    assert compare(read_table(new.with_suffix(".csv")), rows) == []


def test_a_reference_column_checks_commands_against_a_reference_replay(
    fleet_drives: FleetDrives, tmp_path: Path
) -> None:
    ref_a = tmp_path / "a.replay.json"
    ref_a.write_text(json.dumps(fleet_drives.single["a"]))
    listing = tmp_path / "drives.csv"
    short = fleet_drives.folder
    # b's reference is a's replay: its commands differ
    listing.write_text(f"log,reference\n{short / 'a.log'},{ref_a}\n{short / 'b.log'},{ref_a}\n")
    run = run_cli(
        ["fleet", "replay", str(listing), "--out", str(tmp_path / "o"), "--workers", "1", "--json"]
    )
    assert run.rc == 1, run.err
    assert run.json()["regressions"] == [
        {
            "drive": "b",
            "field": "reference.commands_sha256",
            "baseline": fleet_drives.single["a"]["commands_sha256"],
            "now": fleet_drives.single["b"]["commands_sha256"],
        }
    ]
