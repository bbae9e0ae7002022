"""``vehicle-stack experiment paper-planner``: the paper's table, the sweep and the Pareto plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vehicle_stack.cli import main


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_experiment_paper_planner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, stdout, err = run(capsys, "experiment", "paper-planner", "--json", "--out", str(tmp_path))
    assert rc == 0, err
    data = json.loads(stdout)
    rows = data["rows"]
    assert [r["profile"] for r in rows] == [
        "traffic flow",
        "optimal",
        "optimal",
        "improvement",
        "improvement",
    ]
    assert [r["gamma"] for r in rows] == [None, 10.0, 0.1, 10.0, 0.1]
    for r in rows[:3]:
        assert {"energy_kwh", "trip_time_min", "paper_energy_kwh", "paper_trip_time_min"} <= set(r)
    for r in rows[3:]:
        assert {"energy_pct", "trip_time_pct", "paper_energy_pct", "paper_trip_time_pct"} <= set(r)
    assert Path(data["pareto_png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data["sweep"]) >= 5
    acc = data["acceptance"]
    assert acc["gamma_10_saving_at_least_40_pct"]
    assert acc["gamma_0.1_saves_more_and_takes_longer"]
    assert acc["bounds_hold"]
    rc, stdout, _ = run(capsys, "experiment", "paper-planner", "--out", str(tmp_path))
    assert rc == 0 and "improvement [%] (gamma=10)" in stdout
