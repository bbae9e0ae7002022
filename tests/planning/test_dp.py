"""The DP planner (planning/dp.py) and its traffic-flow baseline (the plan command:
tests/commands/test_plan.py).

The brute force enumerates every input sequence of the same discretization (the grid
inputs and the two landing inputs at every stage, the same bounds and the same rule that
a speed within 1e-4 node of a node is that node) with the exact dynamics and cost: the DP's
trajectory is one of those sequences, so it can be no cheaper, and with interpolation on a
fine speed grid it must come close.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from vehicle_stack.io.plan_inputs import load_inputs
from vehicle_stack.model.vehicle import (
    J_PER_KWH,
    VehicleParams,
    air_drag,
    gravity_force,
    rolling_resistance,
)
from vehicle_stack.planning import dp
from vehicle_stack.planning.route import Route

VEH = VehicleParams()
KMH = 3.6


# ------------------------------------------------------------------ brute force
def _next_w(grid: dp.StageGrid, k: Any, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The grid's stage model (vehicle.py forces at the grid's grade of the step) solved
    for the next speed squared: Eq. 11 (drag at v_k), or the drag at the mean of v^2."""
    p, ds, m = grid.grade[k], grid.ds_m, VEH.mass_kg
    if grid.stage_model == "eq11":
        f_total = u - air_drag(VEH, v) - rolling_resistance(VEH, p) - gravity_force(VEH, p)
        eq11: np.ndarray = v * v + 2.0 * ds * f_total / m
        return eq11
    f_start = u - 0.5 * air_drag(VEH, v) - rolling_resistance(VEH, p) - gravity_force(VEH, p)
    out: np.ndarray = (v * v + 2.0 * ds * f_start / m) / (1.0 + ds * VEH.drag_factor / m)
    return out


def _next_state(grid: dp.StageGrid, k: int, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The next speed of the stage model, NaN where the car stops short."""
    w = _next_w(grid, k, v, u)
    return np.where(w >= 0.0, np.sqrt(np.maximum(w, 0.0)), np.nan)


def _landing_input(grid: dp.StageGrid, k: int, v: np.ndarray, target: float) -> np.ndarray:
    p = grid.grade[k]
    if grid.stage_model == "eq11":
        drag = air_drag(VEH, v)
    else:
        drag = 0.5 * (air_drag(VEH, v) + air_drag(VEH, target))
    resist = drag + rolling_resistance(VEH, p) + gravity_force(VEH, p)
    return VEH.mass_kg * (target**2 - v * v) / (2.0 * grid.ds_m) + resist


def _snap(pos: np.ndarray) -> np.ndarray:
    """The DP's rule: a position within EPS_NODE below a node is the node."""
    node = np.floor(pos + dp.EPS_NODE)
    return np.where(pos < node, node, pos)


def brute_force(grid: dp.StageGrid, gamma: float, n_inputs: int) -> float:
    """Minimum cost over all input sequences (exhaustive, no merging of paths)."""
    u_grid = np.linspace(VEH.u_min_n, VEH.u_max_n, n_inputs)
    dv = grid.dv_mps
    v = np.zeros(1)
    cost = np.zeros(1)
    for k in range(grid.n_steps):
        lo, hi = int(grid.lo[k + 1]), int(grid.hi[k + 1])
        cand_v, cand_u = [], []
        for uj in u_grid:
            pos = _next_state(grid, k, v, np.full_like(v, uj)) / dv
            snapped = _snap(pos)
            # an input that lands on a node is replaced by the one landing there exactly
            on_node = snapped == np.round(snapped)
            exact = np.clip(_landing_input(grid, k, v, snapped * dv), VEH.u_min_n, VEH.u_max_n)
            cand_v.append(snapped * dv)
            cand_u.append(np.where(on_node, exact, uj))
        pmin = _next_state(grid, k, v, np.full_like(v, VEH.u_min_n)) / dv
        pmax = _next_state(grid, k, v, np.full_like(v, VEH.u_max_n)) / dv
        pmin = np.where(np.isnan(pmin), -1.0, pmin)
        for target in (lo, hi):
            ok = ~np.isnan(pmax) & (pmin - dp.EPS_NODE <= target) & (target <= pmax + dp.EPS_NODE)
            ok &= (v > 0.0) | (target > 0)
            ul = np.clip(_landing_input(grid, k, v, target * dv), VEH.u_min_n, VEH.u_max_n)
            cand_v.append(np.where(ok, float(target * dv), np.nan))
            cand_u.append(ul)
        vn = np.stack(cand_v, axis=1)  # paths x candidates
        un = np.stack(cand_u, axis=1)
        vv = np.broadcast_to(v[:, None], vn.shape)
        dev = KMH * (vv - grid.v_max_mps[k])
        step = grid.ds_m * (KMH * 0.5 * (vv + vn) * np.maximum(un, 0.0) + gamma * dev * dev)
        keep = (vn >= lo * dv) & (vn <= hi * dv) & ~((vv == 0.0) & (vn == 0.0))
        cost = (cost[:, None] + step)[keep]
        v = vn[keep]
    assert np.all(v == 0.0)
    return float(np.min(cost))


def tiny_route(seed: int) -> Route:
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, 61.0, 10.0)
    v_max = rng.uniform(4.0, 7.0, size=s.size)
    v_max[-1] = 0.0
    grade = rng.uniform(-0.04, 0.04, size=s.size)
    return Route.from_limits(s, v_max, grade)


@pytest.mark.parametrize("stage_model", ["eq11", "mean"])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("gamma", [10.0, 0.1])
@pytest.mark.parametrize("n_inputs", [5, 9])
def test_dp_against_brute_force(
    seed: int, gamma: float, n_inputs: int, stage_model: dp.StageModel
) -> None:
    grid = dp.stage_grid(tiny_route(seed), dv_mps=0.02, stage_model=stage_model)
    best = brute_force(grid, gamma, n_inputs)
    for dtype in (np.float32, np.float64):
        res = dp.solve(grid, gamma, n_inputs, dtype=dtype)
        cost = res.profile.cost
        assert cost >= best * (1.0 - 1e-12)  # it is one of the enumerated sequences
        # interpolation could leave it above the optimum; on these grids it finds it
        assert cost == pytest.approx(best, rel=1e-9)
    # and the DP's cost is the exact cost of its own sequence
    p = res.plan
    assert cost == pytest.approx(dp.profile_cost(grid, p.v_ref_mps, p.u_n, gamma), rel=1e-12)


def test_brute_force_finds_the_optimum_of_a_two_step_route() -> None:
    """0 -> v1 -> 0 in two steps: the exact optimum by hand, both methods reach it."""
    route = Route.from_limits(np.array([0.0, 10.0, 20.0]), np.array([6.0, 6.0, 0.0]))
    grid = dp.stage_grid(route, dv_mps=0.01)
    gamma = 10.0
    # by hand: v1 = lo or hi of the feasible band, or any grid input; cost of each choice
    dense = np.linspace(grid.v_lo_mps[1], grid.v_hi_mps[1], 20001)
    u0 = VEH.mass_kg * dense**2 / (2 * grid.ds_m) + rolling_resistance(VEH, 0.0)
    u1 = (
        VEH.mass_kg * (0.0 - dense**2) / (2 * grid.ds_m)
        + air_drag(VEH, dense)
        + rolling_resistance(VEH, 0.0)
    )
    ok = (u0 <= VEH.u_max_n) & (u1 >= VEH.u_min_n)
    c = grid.ds_m * (
        KMH * 0.5 * dense * np.maximum(u0, 0)
        + gamma * (KMH * 6.0) ** 2
        + KMH * 0.5 * dense * np.maximum(u1, 0)
        + gamma * (KMH * (dense - 6.0)) ** 2
    )
    exact = float(np.min(c[ok]))
    best = brute_force(grid, gamma, 61)
    res = dp.solve(grid, gamma, 61)
    assert exact <= best * (1 + 1e-9)
    assert best <= res.profile.cost * (1 + 1e-12)
    assert res.profile.cost <= exact * 1.001


# -------------------------------------------------------------- the bundled route
@pytest.fixture(scope="module")
def bundled_grid() -> dp.StageGrid:
    inputs = load_inputs("urban-12km")
    return dp.stage_grid(inputs.route, None, inputs.grade_map)


@pytest.fixture(scope="module")
def bundled_plans(bundled_grid: dp.StageGrid) -> dict[float, dp.DPResult]:
    return {g: dp.solve(bundled_grid, g) for g in (10.0, 0.1)}


@pytest.fixture(scope="module")
def bundled_mean_plan() -> dp.DPResult:
    """The gamma = 0.1 plan of urban-12km in the "mean" stage model."""
    inputs = load_inputs("urban-12km")
    return dp.plan_route(inputs.route, 0.1, None, inputs.grade_map, stage_model="mean")


@pytest.mark.parametrize("gamma", [10.0, 0.1])
def test_constraints_hold_exactly(
    bundled_grid: dp.StageGrid, bundled_plans: dict[float, dp.DPResult], gamma: float
) -> None:
    grid = bundled_grid
    plan = bundled_plans[gamma].plan
    v, u = plan.v_ref_mps, plan.u_n
    assert v[0] == 0.0 and v[-1] == 0.0
    assert np.all(v >= grid.v_lo_mps) and np.all(v <= grid.v_hi_mps)
    assert np.all(v <= grid.v_max_mps)
    held = ~grid.given_way
    assert np.all(v[held] >= grid.v_min_mps[held])
    assert np.all(v[grid.v_max_mps == 0.0] == 0.0)  # every stop
    assert np.all(u >= VEH.u_min_n) and np.all(u <= VEH.u_max_n)
    assert dp.bounds_hold(grid, v)
    # v_min gave way only where the limits force the single speed U (see the docstring)
    gw = grid.given_way
    assert np.all(grid.v_lo_mps[gw] == grid.v_hi_mps[gw])
    # the inputs drive the plan: the stage model holds step by step
    w = _next_w(grid, np.arange(grid.n_steps), v[:-1], u[:-1])
    assert np.max(np.abs(np.sqrt(np.maximum(w, 0.0)) - v[1:])) < 1e-6
    # time and energy from the same accounting
    v_mean = 0.5 * (v[:-1] + v[1:])
    assert plan.t_s[-1] == pytest.approx(np.sum(grid.ds_m / v_mean), rel=1e-12)
    energy = np.sum(np.maximum(u[:-1], 0.0)) * grid.ds_m / J_PER_KWH
    assert bundled_plans[gamma].profile.energy_kwh == pytest.approx(energy, rel=1e-9)


def test_stage_grade_is_the_mean_grade_of_the_step() -> None:
    """Stages every 25 m on a grade sampled every 10 m: each step's grade is the integral
    of the piecewise linear grade over it, so the gravity work of the route is exact."""
    rng = np.random.default_rng(3)
    s = np.arange(0.0, 501.0, 10.0)
    grade = rng.uniform(-0.06, 0.06, size=s.size)
    route = Route.from_limits(s, np.full(s.size, 10.0), grade)
    grid = dp.stage_grid(route, ds_m=25.0, stage_model="mean")
    dense = np.linspace(0.0, 500.0, 500_001)
    g = np.interp(dense, s, grade)
    for k in range(grid.n_steps):
        sel = (dense >= grid.s_m[k]) & (dense <= grid.s_m[k + 1])
        mean = np.trapezoid(g[sel], dense[sel]) / grid.ds_m
        assert grid.grade[k] == pytest.approx(mean, abs=1e-9)
    total = np.sum(grid.grade[:-1]) * grid.ds_m
    assert total == pytest.approx(np.trapezoid(grade, s), rel=1e-12)
    # the point grade at the stage (Eq. 11 as written) is far off on this road
    point = dp.stage_grid(route, ds_m=25.0).grade
    assert np.array_equal(point, np.interp(grid.s_m, s, grade))
    assert np.max(np.abs(grid.grade[:-1] - point[:-1])) > 0.01


def test_step_input_is_the_mean_input_along_the_step(bundled_mean_plan: dp.DPResult) -> None:
    """In the "mean" stage model, with v^2 linear in s over each step, Eq. 11 on 0.05 m
    stages needs inputs whose mean over the step is the plan's input (the point grade at
    the stage misses it by up to 155 N on this route)."""
    plan, grid = bundled_mean_plan.plan, bundled_mean_plan.grid
    n = 200  # 0.05 m stages per 10 m step
    s = np.linspace(plan.s_m[0], plan.s_m[-1], grid.n_steps * n + 1)
    v = np.sqrt(np.interp(s, plan.s_m, plan.v_ref_mps**2))
    inputs = load_inputs("urban-12km")
    fine = dp.inputs_along(VEH, s[1] - s[0], dp.stage_grade(inputs.route, None, s), v)
    mean = fine.reshape(grid.n_steps, n).mean(axis=1)
    assert np.max(np.abs(mean - plan.u_n[:-1])) < 1.0  # N, of +-3000 N
    # and the plan's own accounting is that of its inputs
    assert dp.bounds_hold(grid, plan.v_ref_mps)
    w = _next_w(grid, np.arange(grid.n_steps), plan.v_ref_mps[:-1], plan.u_n[:-1])
    assert np.max(np.abs(np.sqrt(np.maximum(w, 0.0)) - plan.v_ref_mps[1:])) < 1e-6


def test_finer_grid_changes_the_cost_by_less_than_one_percent(
    bundled_grid: dp.StageGrid, bundled_plans: dict[float, dp.DPResult]
) -> None:
    inputs = load_inputs("urban-12km")
    fine = dp.stage_grid(inputs.route, None, inputs.grade_map, ds_m=5.0, dv_mps=0.05)
    coarse = bundled_plans[10.0].profile
    res = dp.solve(fine, 10.0).profile
    assert res.cost == pytest.approx(coarse.cost, rel=0.01)
    assert res.energy_kwh == pytest.approx(coarse.energy_kwh, rel=0.01)
    # (at ds = 5 m the stages between the route's 10 m samples see v_max interpolated
    # across its steps: a slightly different route, hence a looser bound on the time)
    assert res.trip_time_s == pytest.approx(coarse.trip_time_s, rel=0.02)


def test_gamma_trades_energy_for_time(
    bundled_grid: dp.StageGrid, bundled_plans: dict[float, dp.DPResult]
) -> None:
    base = dp.traffic_flow_profile(bundled_grid)
    p10, p01 = bundled_plans[10.0].profile, bundled_plans[0.1].profile
    assert p01.energy_kwh < p10.energy_kwh < base.energy_kwh
    assert base.trip_time_s < p10.trip_time_s < p01.trip_time_s


# ------------------------------------------------------------------- the baseline
def flat_route(length: float, v: float) -> Route:
    s = np.arange(0.0, length + 1.0, 10.0)
    v_max = np.full(s.size, v)
    v_max[-1] = 0.0
    return Route.from_limits(s, v_max, np.zeros(s.size))


def test_baseline_cruises_at_drag_plus_rolling_power() -> None:
    """Two flat routes at the same v_max: the extra length is cruised at v_max with
    u = k v^2 + m g Cr, so it costs exactly that force times the distance."""
    speed = 12.0
    short = dp.traffic_flow_profile(dp.stage_grid(flat_route(1000.0, speed)))
    long = dp.traffic_flow_profile(dp.stage_grid(flat_route(3000.0, speed)))
    force = VEH.drag_factor * speed**2 + VEH.mass_kg * VEH.g * VEH.rolling_coefficient
    assert long.energy_kwh - short.energy_kwh == pytest.approx(force * 2000.0 / J_PER_KWH)
    assert long.trip_time_s - short.trip_time_s == pytest.approx(2000.0 / speed)


def test_baseline_uses_the_limits_to_accelerate_and_brake() -> None:
    grid = dp.stage_grid(flat_route(1000.0, 12.0))
    base = dp.traffic_flow_profile(grid)
    v, u = base.plan.v_ref_mps, base.plan.u_n
    assert v[0] == 0.0 and v[-1] == 0.0 and np.all(v <= grid.v_max_mps + 1e-12)
    assert u[0] == pytest.approx(VEH.u_max_n)  # leaves at full force
    assert u[-2] == pytest.approx(VEH.u_min_n)  # and brakes at the limit into the end
    cruise = (v[:-1] == 12.0) & (v[1:] == 12.0)
    assert np.allclose(u[:-1][cruise], VEH.drag_factor * 144.0 + rolling_resistance(VEH, 0.0))
    # the energy is the positive traction work of these inputs, in kWh
    e = np.sum(np.maximum(u[:-1], 0.0)) * grid.ds_m / J_PER_KWH
    assert base.energy_kwh == pytest.approx(e, rel=1e-12)
    # the DP never needs more energy than the baseline at any gamma (same model)
    assert dp.solve(grid, 1000.0).profile.energy_kwh <= base.energy_kwh * (1 + 1e-9)
