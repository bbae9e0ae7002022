"""``experiment map-assess``: one outage seed, map assess's predictions at its start against
the drive (the 20-seed figure is docs/estimation.md's, measured, not a test)."""

from __future__ import annotations

import math

import pytest

from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.sensor_spec import sensor_spec
from vehicle_stack.estimation.assess import model_from_config
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.experiments import map_assess
from vehicle_stack.experiments.bound import PRIORS


def test_one_seed() -> None:
    spec = sensor_spec(load_profile(map_assess.PROFILE))
    family = model_from_config(map_assess.family_config(), spec)
    defaults = model_from_config(EstimatorConfig(), spec)
    row = map_assess.run_one(1, family, defaults)
    assert all(math.isfinite(v) for v in row.values())
    # velocity integration's sigma is the family's scale prior times the kilometre
    assert row["predicted_vi_m"] == pytest.approx(PRIORS["outage"].eps_std * 1000.0, rel=0.01)
    # the grade helps from this start: every bound is well below velocity integration's
    for key in ("predicted_m", "predicted_defaults_m", "trajectory_bound_m"):
        assert row[key] < 0.5 * row["predicted_vi_m"]
    # slower than map assess's 50 km/h: more samples a metre, a lower bound
    assert row["mean_speed_kmh"] < map_assess.SPEED_KMH
    assert row["predicted_at_drive_speed_m"] < row["predicted_m"]
