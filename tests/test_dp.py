"""The DP planner (planning/dp.py), its traffic-flow baseline, and the plan/experiment CLI.

The brute force enumerates every input sequence of the same discretization (the grid
inputs and the two landing inputs at every stage, the same bounds and the same rule that
a speed within 1e-4 node of a node is that node) with the exact dynamics and cost: the DP's
trajectory is one of those sequences, so it can be no cheaper, and with interpolation on a
fine speed grid it must come close.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vehicle_stack.cli import main
from vehicle_stack.io.plan_inputs import load_inputs
from vehicle_stack.io.route_files import load_plan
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
def _next_state(grid: dp.StageGrid, k: int, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Exact Eq. 11 (vehicle.py forces), NaN where the car stops short."""
    p = grid.grade[k]
    f_total = u - air_drag(VEH, v) - rolling_resistance(VEH, p) - gravity_force(VEH, p)
    w = v * v + 2.0 * grid.ds_m * f_total / VEH.mass_kg
    return np.where(w >= 0.0, np.sqrt(np.maximum(w, 0.0)), np.nan)


def _landing_input(grid: dp.StageGrid, k: int, v: np.ndarray, target: float) -> np.ndarray:
    p = grid.grade[k]
    resist = air_drag(VEH, v) + rolling_resistance(VEH, p) + gravity_force(VEH, p)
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


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("gamma", [10.0, 0.1])
@pytest.mark.parametrize("n_inputs", [5, 9])
def test_dp_against_brute_force(seed: int, gamma: float, n_inputs: int) -> None:
    grid = dp.stage_grid(tiny_route(seed), dv_mps=0.02)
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
    # the inputs drive the plan: Eq. 11 holds step by step
    f_total = u[:-1] - air_drag(VEH, v[:-1]) - rolling_resistance(VEH, grid.grade[:-1])
    f_total = f_total - gravity_force(VEH, grid.grade[:-1])
    w = v[:-1] ** 2 + 2 * grid.ds_m * f_total / VEH.mass_kg
    assert np.max(np.abs(np.sqrt(np.maximum(w, 0.0)) - v[1:])) < 1e-6
    # time and energy from the same accounting
    v_mean = 0.5 * (v[:-1] + v[1:])
    assert plan.t_s[-1] == pytest.approx(np.sum(grid.ds_m / v_mean), rel=1e-12)
    energy = np.sum(np.maximum(u[:-1], 0.0)) * grid.ds_m / J_PER_KWH
    assert bundled_plans[gamma].profile.energy_kwh == pytest.approx(energy, rel=1e-9)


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


# ---------------------------------------------------------------------------- CLI
PLAN_KEYS = {
    "energy_kwh",
    "trip_time_s",
    "baseline_energy_kwh",
    "baseline_trip_time_s",
    "energy_saving_pct",
    "solve_s",
}


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_plan_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.csv"
    rc, stdout, err = run(
        capsys, "plan", "--route", "urban-12km", "--gamma", "10", "--out", str(out), "--json"
    )
    assert rc == 0, err
    data = json.loads(stdout)
    assert set(data) >= PLAN_KEYS
    assert data["bounds_hold"] is True
    assert data["energy_saving_pct"] == pytest.approx(
        100 * (1 - data["energy_kwh"] / data["baseline_energy_kwh"])
    )
    plan = load_plan(out)
    assert plan.s_m[0] == 0.0 and plan.s_m[-1] == 12000.0
    assert plan.v_ref_mps[0] == 0.0 and plan.v_ref_mps[-1] == 0.0
    assert math.isclose(plan.t_s[-1], data["trip_time_s"], rel_tol=1e-6)


def test_cli_plan_route_file_with_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A route without grade takes it from --map (the bundled replay's route and map)."""
    replay = Path(__file__).resolve().parent.parent / "replay"
    out = tmp_path / "p.csv"
    rc, stdout, err = run(
        capsys,
        "plan",
        "--route",
        str(replay / "paper-sim.route.csv"),
        "--map",
        str(replay / "paper-sim.map.csv"),
        "--gamma",
        "1",
        "--out",
        str(out),
        "--json",
        "--ds",
        "20",
        "--inputs",
        "31",
    )
    assert rc == 0, err
    data = json.loads(stdout)
    assert set(data) >= PLAN_KEYS and data["ds_m"] == 20.0 and data["inputs"] == 31


def test_cli_experiment_paper_planner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, stdout, err = run(capsys, "experiment", "paper-planner", "--json", "--out", str(tmp_path))
    data = json.loads(stdout)
    # exit 1 exactly when an acceptance check fails (on the bundled route gamma = 10 takes
    # +39 % trip time, beyond the 30 % of the check), the failed ones named on stderr
    failed = [k for k, ok in data["acceptance"].items() if not ok]
    assert rc == (1 if failed else 0), err
    assert all(k in err for k in failed)
    assert data["worst_case"].startswith("worst against the paper: gamma = ")
    assert ("acceptance FAILED: " + ", ".join(failed)) in data["worst_case"] or not failed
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
    assert rc == (1 if failed else 0) and "improvement [%] (gamma=10)" in stdout
    assert data["worst_case"] in stdout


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
    assert worst_case(rows, {"a": True, "b": False}) == (
        "worst against the paper: gamma = 10, trip time +39.0 % (paper +26.0 %); "
        "acceptance FAILED: b"
    )
    rows[1]["energy_pct"] = 30.0
    assert worst_case(rows, {"a": True}) == (
        "worst against the paper: gamma = 0.1, energy saving 30.0 % (paper 55.5 %); acceptance ok"
    )


def write_route(path: Path, rows: list[str]) -> Path:
    path.write_text("s_m,v_max_mps,v_min_mps,grade\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    "case",
    ["missing", "nan", "unknown_name", "negative_gamma", "no_grade", "map_too_short", "steep"],
)
def test_cli_plan_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    route = tmp_path / "r.csv"
    extra: list[str] = []
    gamma = "10"
    if case == "missing":
        route = tmp_path / "nope.csv"
    elif case == "nan":
        write_route(route, ["0,10,5,0", "10,nan,5,0", "20,0,0,0"])
    elif case == "unknown_name":
        route = Path("no-such-route")
    elif case == "negative_gamma":
        write_route(route, ["0,10,5,0", "10,10,5,0", "20,0,0,0"])
        gamma = "-1"
    elif case == "no_grade":
        route.write_text("s_m,v_max_mps,v_min_mps\n0,10,5\n10,10,5\n20,0,0\n")
    elif case == "map_too_short":
        route.write_text("s_m,v_max_mps,v_min_mps\n0,10,5\n100,10,5\n200,0,0\n")
        m = tmp_path / "m.csv"
        m.write_text("s_m,altitude_m,grade\n0,0,0\n50,0,0\n")
        extra = ["--map", str(m)]
    elif case == "steep":  # 40 % up: u_max cannot even start the car
        write_route(route, ["0,10,5,0.4", "10,10,5,0.4", "20,0,0,0.4"])
    rc, stdout, err = run(
        capsys,
        "plan",
        "--route",
        str(route),
        "--gamma",
        gamma,
        "--out",
        str(tmp_path / "p.csv"),
        "--json",
        *extra,
    )
    assert rc == 2
    assert stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    if case in ("missing", "nan", "no_grade"):
        assert str(route) in lines[0]
