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
    data = json.loads(stdout)
    # exit 1 exactly when an acceptance check that stands fails, the failed ones named on
    # stderr; the withdrawn gamma = 10 pair (issue 18) is shown, not judged: on the bundled
    # route gamma = 10 takes +39 % trip time, beyond its 30 %, and the exit code is 0
    withdrawn = data["withdrawn_checks"]
    assert set(withdrawn) == {
        "gamma_10_saving_at_least_40_pct",
        "gamma_10_time_increase_at_most_30_pct",
    }
    failed = [k for k, ok in data["acceptance"].items() if not ok and k not in withdrawn]
    assert failed == [] and rc == 0, err
    assert not data["acceptance"]["gamma_10_time_increase_at_most_30_pct"]
    assert data["worst_case"].startswith("worst against the paper: gamma = ")
    assert data["worst_case"].endswith(
        "acceptance ok (withdrawn, shown only: gamma_10_time_increase_at_most_30_pct off)"
    )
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
    assert data["worst_case"] in stdout
    assert "off  gamma_10_time_increase_at_most_30_pct (withdrawn" in stdout


def test_paper_planner_worst_case_names_the_farthest_from_the_paper() -> None:
    from vehicle_stack.experiments.paper_planner import worst_case

    rows = [
        {
            "profile": "improvement",
            "gamma": 10.0,
            "energy_pct": 42.0,
            "paper_energy_pct": 47.8,
            "trip_time_pct": -39.0,
            "paper_trip_time_pct": -26.0,
        },
        {
            "profile": "improvement",
            "gamma": 0.1,
            "energy_pct": 43.7,
            "paper_energy_pct": 55.5,
            "trip_time_pct": -54.2,
            "paper_trip_time_pct": -53.9,
        },
    ]
    assert worst_case(rows, {"a": True, "bounds_hold": False}) == (
        "worst against the paper: gamma = 10, trip time +39.0 % (paper +26.0 %); "
        "acceptance FAILED: bounds_hold"
    )
    rows[1]["energy_pct"] = 30.0
    assert worst_case(rows, {"a": True, "gamma_10_time_increase_at_most_30_pct": False}) == (
        "worst against the paper: gamma = 0.1, energy saving 30.0 % (paper 55.5 %); "
        "acceptance ok (withdrawn, shown only: gamma_10_time_increase_at_most_30_pct off)"
    )
