"""The held-out check's path (``experiment track-outage``), one seed: a RAV4's candump log
and its GNSS track, ``map build`` from the track, ``replay --reference --record`` through
the CLI, the estimates read back from the MCAP (the whole family takes minutes:
``vehicle-stack experiment track-outage --seeds 1-10``)."""

from __future__ import annotations

from pathlib import Path

from vehicle_stack.experiments.track_outage import render, run_one, summary


def test_a_car_log_and_its_gnss_track_localize_as_a_user_runs_them(tmp_path: Path) -> None:
    """Seed 1 (a Toyota, 80 Hz) with a survey-grade altitude: the window grows from the
    reference's first fix and the map-aided estimate beats velocity integration over the km,
    inside its 2-sigma band, with an estimate at 10 Hz in the recording."""
    row = run_one(1, "exact", tmp_path / "exact-1")
    assert row["profile"] == "toyota_rav4"
    assert row["growing_fixes"] >= 1
    assert row["rmse_m"] < row["rmse_vi_m"] and abs(row["final_m"]) < abs(row["final_vi_m"])
    assert row["coverage_2sigma"] >= 0.9
    assert row["estimates"] >= 100
    result = {"length_m": 1000.0, "seeds": [1], "rows": [row], **summary([row])}
    assert result["acceptance"]["exact_estimates"]
    assert "exact: mean RMSE" in render(result)
