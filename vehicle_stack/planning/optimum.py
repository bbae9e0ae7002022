"""The DP planner's converged optimum: grid refinement, one evaluation model, equal trip time.

The DP of ``dp.py`` solves the paper's problem on a grid (stages every ds, speeds every dv,
a finite input set). Its converged optimum is the limit of the same solver as the grid is
refined: ``refine`` solves a sequence of ``Level`` s, each finer in ds, dv and inputs, and
reports how much the energy moves between the last two.

One model for every plan. A plan's own energy is that of its own grid's model (by
default Eq. 11 with the drag at the step's start speed and the grade at its start), which
is first-order in ds: the same speeds cost about 1.5 % more on a 2 m model than on the
10 m model they were planned on (urban-12km, gamma = 10); ``dp``'s ``stage_model="mean"``
(the step's mean grade) brings that to 1.1 %, what is left being mostly the positive part
of inputs that change sign within a coasting step. Plans of different grids are therefore compared
by ``evaluate``: the speeds of each step are taken at constant force (v^2 linear in s, the
step dynamics of Eq. 11), and the inputs, energy and trip time recomputed with the same
forces on stages of ``EVAL_DS_M`` (0.25 m), where halving the step moves the energy by
about 0.02 %. ``Evaluation.u_*_n`` show how far outside the input limits the plan's
speeds need the car to go under that model.

Equal trip time. The reference is the energy-optimal plan of the default plan's trip
time: the same DP with gamma = 0 and a cost per second of trip time (``time_weight``),
the weight found by ``match_trip_time``. Matching gamma instead is possible
(``weight="gamma"``) but is no reference: plans of the paper's cost at equal trip time
are not the least energy for that time, and finer grids need another gamma for the same
time (10 -> 14 on urban-12km), so their gamma plans can use more energy than the coarse
one. ``match_trip_time`` is regula falsi (Illinois) on log weight against log trip time,
which falls monotonically as the weight grows. ``scipy.optimize.brentq`` would iterate
to a tight root; the plan's trip time is a step function of the weight at the grid's
resolution, so the stopping rule is a tolerance on the trip time itself.

Why refinement and not a continuous polish (OSQP, SLSQP) of the DP's plan: a polish
optimizes the speeds of the same stages (ds fixed), so it removes the speed and input
grid's error but not the stage length's, which is the larger part: on urban-12km at
gamma = 10, dv 0.1 -> 0.02 m/s with 61 -> 241 inputs at ds 10 m moves the evaluated
energy by 0.06 %, ds 10 -> 2 m at dv 0.1 m/s by 1.7 %. Refinement converges all three,
at seconds a solve on the bundled routes (docs/planner.md, "The converged optimum").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import VehicleParams, traction_energy_kwh
from vehicle_stack.planning import dp
from vehicle_stack.planning.reference import Plan
from vehicle_stack.planning.route import Route


@dataclass(frozen=True)
class Level:
    """One grid: stage length, speed step and number of grid inputs."""

    ds_m: float
    dv_mps: float
    n_inputs: int

    def label(self) -> str:
        return f"ds {self.ds_m:g} m, dv {self.dv_mps:g} m/s, {self.n_inputs} inputs"


DEFAULT = Level(10.0, 0.1, 61)  # the planner's grid (plan, replay, the bundled drives)
# finer in ds, dv and inputs at each level; the last is the reference grid
LEVELS = (Level(5.0, 0.05, 121), Level(2.5, 0.025, 241), Level(2.0, 0.02, 241))
EVAL_DS_M = 0.25  # stage length of the common evaluation model
TIME_WEIGHT0 = 1e4  # start of the time-weight search (cost units per s: ~3.6 x power in W)
CONVERGED_PCT = 0.1  # energy change between the last two levels that counts as converged
MATCH_TOL = 1e-3  # relative trip-time tolerance of match_trip_time (the issue allows 5e-3)
_MAX_MATCH_SOLVES = 40
Weight = Literal["time", "gamma"]  # what match_trip_time varies (module docstring)


@dataclass(frozen=True)
class Evaluation:
    """A plan's energy and trip time on the common model, and the inputs it needs there."""

    energy_kwh: float
    trip_time_s: float
    u_min_n: float
    u_max_n: float


@dataclass(frozen=True)
class Matched:
    """A plan at a target trip time: the weight found, its evaluation and the solves."""

    result: dp.DPResult
    evaluation: Evaluation
    weight: Weight
    value: float  # the time weight (gamma = 0) or the gamma found
    target_s: float
    solves: int

    @property
    def trip_time_err(self) -> float:
        """Relative evaluated trip-time error (plan / target - 1)."""
        return self.evaluation.trip_time_s / self.target_s - 1.0


@dataclass(frozen=True)
class Refinement:
    """The plans of a sequence of levels, all at one target trip time."""

    levels: tuple[Level, ...]
    plans: tuple[Matched, ...]

    @property
    def energies_kwh(self) -> list[float]:
        return [m.evaluation.energy_kwh for m in self.plans]

    @property
    def last_change_pct(self) -> float:
        """Evaluated energy change between the last two levels, in % of the last."""
        e = self.energies_kwh
        if len(e) < 2:
            raise InputError("refinement: need at least two levels")
        return 100.0 * abs(e[-1] - e[-2]) / e[-1]

    @property
    def converged(self) -> bool:
        return self.last_change_pct < CONVERGED_PCT

    @property
    def reference(self) -> Matched:
        """The finest level's plan: the converged reference."""
        return self.plans[-1]


def grid_for(
    route: Route,
    level: Level,
    grade_map: GradeMap | None = None,
    vehicle: VehicleParams | None = None,
    stage_model: dp.StageModel = "eq11",
) -> dp.StageGrid:
    return dp.stage_grid(route, vehicle, grade_map, level.ds_m, level.dv_mps, stage_model)


def evaluate(
    plan: Plan,
    route: Route,
    grade_map: GradeMap | None = None,
    vehicle: VehicleParams | None = None,
    ds_m: float = EVAL_DS_M,
) -> Evaluation:
    """Energy, trip time and input range of a plan's speeds on stages of ``ds_m``.

    Between the plan's stages v^2 is linear in s (constant force, Eq. 11); the inputs come
    from Eq. 11 on the fine stages (``dp.inputs_along``), the energy and time with the
    planner's accounting (positive traction work, dt = ds / mean speed).
    """
    veh = vehicle if vehicle is not None else VehicleParams()
    s0, s1 = float(plan.s_m[0]), float(plan.s_m[-1])
    n = max(1, math.ceil((s1 - s0) / ds_m - 1e-9))
    s = np.linspace(s0, s1, n + 1)
    v = np.sqrt(np.interp(s, plan.s_m, plan.v_ref_mps**2))
    step = (s1 - s0) / n
    u = dp.inputs_along(veh, step, dp.stage_grade(route, grade_map, s), v)
    v_mean = 0.5 * (v[:-1] + v[1:])
    dt = step / v_mean
    return Evaluation(
        traction_energy_kwh(u, v_mean, dt), float(np.sum(dt)), float(u.min()), float(u.max())
    )


def solve_weighted(grid: dp.StageGrid, level: Level, weight: Weight, value: float) -> dp.DPResult:
    """The DP with the time weight ``value`` and gamma = 0, or with gamma = ``value``."""
    if weight == "time":
        return dp.solve(grid, 0.0, level.n_inputs, time_weight=value)
    return dp.solve(grid, value, level.n_inputs)


def match_trip_time(
    route: Route,
    level: Level,
    target_s: float,
    value0: float,
    grade_map: GradeMap | None = None,
    vehicle: VehicleParams | None = None,
    tol: float = MATCH_TOL,
    weight: Weight = "time",
    stage_model: dp.StageModel = "eq11",
) -> Matched:
    """The plan on ``level`` whose evaluated trip time is within ``tol`` of ``target_s``.

    Varies the time weight (gamma = 0: the energy-optimal plan of that trip time) or
    gamma (the paper's cost). Starts at ``value0``, brackets the target by factors of 4,
    then regula falsi (Illinois) on (log weight, log trip time). Raises InputError when
    no weight in [1e-6, 1e8] reaches the target (it is outside the grid's front) or 40
    solves do not get within ``tol`` (the trip time jumps over the target).
    """
    if not (math.isfinite(target_s) and target_s > 0.0):
        raise InputError(f"target trip time must be > 0 s, got {target_s!r}")
    if not (math.isfinite(value0) and value0 > 0.0):
        raise InputError(f"the start weight must be > 0, got {value0!r}")
    grid = grid_for(route, level, grade_map, vehicle, stage_model)
    solves = 0

    def at(log_w: float) -> tuple[float, Matched]:
        nonlocal solves
        solves += 1
        res = solve_weighted(grid, level, weight, math.exp(log_w))
        ev = evaluate(res.plan, route, grade_map, vehicle)
        m = Matched(res, ev, weight, math.exp(log_w), target_s, solves)
        return math.log(ev.trip_time_s / target_s), m

    x0 = math.log(value0)
    f0, m0 = at(x0)
    if abs(f0) <= tol:
        return m0
    # trip time falls as the weight grows: too slow (f > 0) -> larger weight
    step = math.log(4.0) if f0 > 0.0 else -math.log(4.0)
    x1, f1 = x0, f0
    while (f1 > 0.0) == (f0 > 0.0):
        x0, f0 = x1, f1
        x1 = x0 + step
        if not math.log(1e-6) <= x1 <= math.log(1e8):
            raise InputError(
                f"no {weight} weight in [1e-6, 1e8] gives a trip time of {target_s:.1f} s here"
            )
        f1, m1 = at(x1)
        if abs(f1) <= tol:
            return m1
    side = 0
    while solves < _MAX_MATCH_SOLVES:
        x = x1 - f1 * (x1 - x0) / (f1 - f0)
        f, m = at(x)
        if abs(f) <= tol:
            return m
        if (f > 0.0) == (f1 > 0.0):  # replace the end of the same sign (Illinois)
            x1, f1 = x, f
            if side == 1:
                f0 *= 0.5
            side = 1
        else:
            x0, f0 = x, f
            if side == -1:
                f1 *= 0.5
            side = -1
    raise InputError(
        f"trip time {target_s:.1f} s not matched within {tol:.1%} in {solves} solves "
        "(the plan's trip time jumps over it)"
    )


def refine(
    route: Route,
    target_s: float,
    levels: tuple[Level, ...] = LEVELS,
    grade_map: GradeMap | None = None,
    vehicle: VehicleParams | None = None,
    tol: float = MATCH_TOL,
    value0: float = TIME_WEIGHT0,
    stage_model: dp.StageModel = "eq11",
) -> Refinement:
    """Each level's energy-optimal plan at evaluated trip time ``target_s`` (each level's
    time weight starts the next level's search), all in ``stage_model``."""
    plans: list[Matched] = []
    value = value0
    for level in levels:
        m = match_trip_time(
            route, level, target_s, value, grade_map, vehicle, tol, stage_model=stage_model
        )
        plans.append(m)
        value = m.value
    return Refinement(tuple(levels), tuple(plans))


def energy_gap_pct(plan: Evaluation, reference: Evaluation) -> float:
    """How much more energy ``plan`` uses than ``reference`` on the common model, in %."""
    return 100.0 * (plan.energy_kwh / reference.energy_kwh - 1.0)
