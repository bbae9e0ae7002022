"""experiment bound: the scenarios' models for the bound, and one run against it."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.experiments.bound import PRIORS, monte_carlo, render, run_seed, summarize
from vehicle_stack.sim import outage
from vehicle_stack.sim.scenarios import _hilly_sensors, build_scenario


def test_priors_are_the_scenarios_draws() -> None:
    """The bound's start distributions against the scenarios' own draws (their std, or
    their RMS where the draw is not centred on its nominal value)."""
    rng = np.random.default_rng(7)
    hilly = [_hilly_sensors(rng) for _ in range(4000)]
    eps = np.array([np.mean(m.tire_radius_error) for m in hilly])
    p = PRIORS["hilly-drive"]
    assert np.std(eps) == pytest.approx(p.eps_std, rel=0.05)
    assert np.std([m.accel_offset_mps2 for m in hilly]) == pytest.approx(p.bias_std_mps2, rel=0.05)
    rate = np.array([m.accel_bias_rate_mps2_per_s for m in hilly])
    assert np.sqrt(np.mean(rate**2)) == pytest.approx(p.bias_rate_std_mps3, rel=0.05)
    cars = [outage.real_car(rng) for _ in range(4000)]
    p = PRIORS["outage"]
    eps = np.array([np.mean(m.tire_radius_error) for m in cars])
    assert np.sqrt(np.mean(eps**2)) == pytest.approx(p.eps_std, rel=0.05)
    offset = np.array([m.accel_offset_mps2 for m in cars])
    assert np.sqrt(np.mean(offset**2)) == pytest.approx(p.bias_std_mps2, rel=0.05)
    assert all(m.accel_bias_rate_mps2_per_s == 0.0 for m in cars)
    scale = [build_scenario("paper-sim", k).sensors.tire_radius_error[0] for k in range(400)]
    assert np.std(scale) == pytest.approx(PRIORS["paper-sim"].eps_std, rel=0.1)


@pytest.mark.slow
def test_paper_sim_run_against_the_bound() -> None:
    row = run_seed("paper-sim", 1)
    mo = row["map_odometry"]
    assert 0.2 < mo["bound_rmse_m"] < 0.5
    assert mo["efficiency"] == pytest.approx(mo["rmse_m"] / mo["bound_rmse_m"])
    # the map is exact on paper-sim and there is no bias: those bounds are the bound
    assert row["bound_exact_map_m"] == pytest.approx(mo["bound_rmse_m"])
    assert row["bound_bias_known_m"] == pytest.approx(mo["bound_rmse_m"])
    # a scale prior of 1 % instead of the scenario's 0.05 % can only raise it
    assert row["bound_wide_scale_prior_m"] > mo["bound_rmse_m"]
    result = {
        "rows": [row],
        "scenarios": summarize([row]),
        "target_efficiency": 1.2,
        "monte_carlo": monte_carlo(seeds=2, duration_s=5.0),
    }
    text = render(result)
    assert "paper-sim" in text and "Monte Carlo (2 seeds" in text
