"""The outage experiment: one 1 km outage of a real car from a known position (the full
family takes minutes: ``vehicle-stack experiment outage --seeds 1-10``)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from vehicle_stack.commands.experiment import seed_list
from vehicle_stack.experiments.outage import CONFIG, metrics, render, run_seed, summary


def test_a_1km_outage_learns_the_tire_error_and_beats_velocity_integration() -> None:
    """Seed 5: a 1.2 % short tire on an 80 Hz Toyota-like car with an offset accelerometer.
    The growing window's fixes learn the scale within 0.4 % by 1 km; the map-aided error
    at 1 km is under half of velocity integration's, inside its 2-sigma band."""
    sc, track, est = run_seed(5, CONFIG, 1000.0)
    tire = float(np.mean(sc.sensors.tire_radius_error))
    assert abs(tire) > 0.01
    assert est.filter is not None and abs(est.filter.eps - tire) < 0.004
    # from 200 m on, every 100 m (a few featureless or, before 300 m, uninformative)
    assert est.updates["start_fix"] >= 3
    row = metrics(track)
    assert abs(row["final_1km_m"]) < 0.5 * abs(row["final_1km_vi_m"])
    assert row["rmse_1km_m"] < 0.5 * row["rmse_1km_vi_m"]
    assert row["coverage_2sigma"] >= 0.9
    result = {"seeds": [5], "rows": [{**row, "seed": 5, "tire_error": tire, "wheel_rate_hz": 80.0}]}
    result.update(summary([row]))
    result["estimator"] = "map_odometry"
    assert "ratio map-aided / VI" in render(result)


def test_seed_lists() -> None:
    assert seed_list("1-10") == list(range(1, 11))
    assert seed_list("11-20") == list(range(11, 21))
    assert seed_list("3,7-8") == [3, 7, 8]
    for bad in ("", "5-1", "a", "-3"):
        with pytest.raises(argparse.ArgumentTypeError):
            seed_list(bad)


def test_seeds_are_refused_by_an_experiment_without_them(tmp_path) -> None:
    from vehicle_stack.cli import main

    assert main(["experiment", "paper-localization", "--seeds", "1", "--out", str(tmp_path)]) == 2
