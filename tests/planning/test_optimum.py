"""The DP planner against its converged optimum (planning/optimum.py).

The short route is the first 1.5 km of the bundled urban-12km (one signal stop at
1010 m, real grade): long enough for the stop and the climbs to matter, short enough that
a refinement to ds = 2 m takes seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.errors import InputError
from vehicle_stack.io.plan_inputs import load_inputs
from vehicle_stack.planning import dp, optimum
from vehicle_stack.planning.route import Route

MATCH_PCT = 0.5  # the equal-trip-time tolerance


@pytest.fixture(scope="module")
def short_route() -> Route:
    r = load_inputs("urban-12km").route
    keep = r.s_m <= 1500.0
    v_max = r.v_max_mps[keep].copy()
    v_max[-1] = 0.0
    assert r.grade is not None
    return Route(r.s_m[keep], v_max, 0.5 * v_max, r.grade[keep])


@pytest.fixture(scope="module")
def default_plan(short_route: Route) -> tuple[dp.DPResult, optimum.Evaluation]:
    res = dp.plan_route(short_route, 0.1)
    return res, optimum.evaluate(res.plan, short_route)


@pytest.fixture(scope="module")
def refinement(
    short_route: Route, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> optimum.Refinement:
    return optimum.refine(short_route, default_plan[1].trip_time_s)


def test_evaluation_on_the_plans_own_stages_is_the_plans_accounting(
    short_route: Route, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> None:
    res, _ = default_plan
    ev = optimum.evaluate(res.plan, short_route, ds_m=res.grid.ds_m)
    assert ev.trip_time_s == pytest.approx(res.profile.trip_time_s, rel=1e-12)
    assert ev.energy_kwh == pytest.approx(res.profile.energy_kwh, rel=1e-5)


def test_mean_stage_model_accounts_nearer_the_converged_evaluation(
    short_route: Route, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> None:
    """The plan's own energy against the converged evaluation of its speeds: the "mean"
    stage model (mean grade, drag at the mean of v^2) is nearer than Eq. 11 as written."""
    eq11, ev_eq11 = default_plan
    mean = dp.plan_route(short_route, 0.1, stage_model="mean")
    ev_mean = optimum.evaluate(mean.plan, short_route)
    err_eq11 = abs(eq11.profile.energy_kwh / ev_eq11.energy_kwh - 1.0)
    err_mean = abs(mean.profile.energy_kwh / ev_mean.energy_kwh - 1.0)
    assert err_mean < err_eq11


def test_evaluation_model_is_converged_in_its_step(
    short_route: Route, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> None:
    res, ev = default_plan
    half = optimum.evaluate(res.plan, short_route, ds_m=optimum.EVAL_DS_M / 2.0)
    assert abs(half.energy_kwh / ev.energy_kwh - 1.0) < 1e-3
    assert abs(half.trip_time_s / ev.trip_time_s - 1.0) < 1e-4


def test_every_level_matches_the_trip_time(refinement: optimum.Refinement) -> None:
    for m in refinement.plans:
        assert abs(m.trip_time_err) * 100.0 <= MATCH_PCT
        assert abs(m.trip_time_err) <= optimum.MATCH_TOL


def test_refinement_converges(refinement: optimum.Refinement) -> None:
    assert refinement.levels[-1] == optimum.Level(2.0, 0.02, 241)
    assert refinement.last_change_pct < optimum.CONVERGED_PCT
    assert refinement.converged


def test_reference_uses_no_more_energy_than_the_default_dp(
    refinement: optimum.Refinement, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> None:
    _, ev = default_plan
    assert refinement.reference.evaluation.energy_kwh <= ev.energy_kwh
    assert optimum.energy_gap_pct(ev, refinement.reference.evaluation) >= 0.0


def test_gamma_can_be_matched_too(
    short_route: Route, default_plan: tuple[dp.DPResult, optimum.Evaluation]
) -> None:
    """Matching gamma on the default grid to a trip time finds a plan within tolerance."""
    _, ev = default_plan
    target = 0.95 * ev.trip_time_s
    m = optimum.match_trip_time(short_route, optimum.DEFAULT, target, 0.1, weight="gamma", tol=2e-3)
    assert abs(m.evaluation.trip_time_s / target - 1.0) <= 2e-3
    assert m.value > 0.1  # faster: more weight on tracking


def test_time_weight_trades_energy_for_time(short_route: Route) -> None:
    grid = dp.stage_grid(short_route)
    slow = dp.solve(grid, 0.0, time_weight=3e3)
    fast = dp.solve(grid, 0.0, time_weight=3e4)
    assert fast.profile.trip_time_s < slow.profile.trip_time_s
    assert fast.profile.energy_kwh > slow.profile.energy_kwh
    for res, w in ((slow, 3e3), (fast, 3e4)):
        assert dp.bounds_hold(grid, res.plan.v_ref_mps)
        energy_term = dp.profile_cost(grid, res.plan.v_ref_mps, res.plan.u_n, 0.0)
        assert res.profile.cost == pytest.approx(
            energy_term + w * res.profile.trip_time_s, rel=1e-12
        )


def test_bad_targets_are_input_errors(short_route: Route) -> None:
    with pytest.raises(InputError, match="trip time must be > 0"):
        optimum.match_trip_time(short_route, optimum.DEFAULT, 0.0, 1e4)
    with pytest.raises(InputError, match="start weight must be > 0"):
        optimum.match_trip_time(short_route, optimum.DEFAULT, 100.0, np.nan)
    with pytest.raises(InputError, match="time_weight"):
        dp.solve(dp.stage_grid(short_route), 0.0, time_weight=-1.0)
    with pytest.raises(InputError, match="stage_model"):
        dp.stage_grid(short_route, stage_model="exact")  # type: ignore[arg-type]
