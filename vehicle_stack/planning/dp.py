"""Energy-optimal speed planning by dynamic programming (paper: High-Level Planner).

The paper's problem (Eqs. 11-13), in distance s along the route:

    min  sum_k ( v_k u_p,k + gamma (v_k - v_max,k)^2 ) ds
    s.t. v_{k+1} = sqrt(v_k^2 + 2 ds F_total,k / m),   F_total = u - F_airdrag(v_k)
                                                          - F_rolling(p_k) - F_gravity(p_k)
         v_lo,k <= v_k <= v_hi,k,   u_min <= u_k <= u_max,   v_0 = v_N = 0

with u_p = max(u, 0) and the forces of ``vehicle.py``.

Stage model (``stage_model``)
    ``"eq11"`` (the default): Eq. 11 as written, the grade p_k at the stage and the drag at
    v_k standing for the whole step; first order in ds. ``"mean"``: the same form (v_{k+1}^2
    affine in v_k^2 and u, so the same tables and solve time) with p_k the step's mean
    grade over [s_k, s_k+1] (the integral of the map's piecewise linear grade: the gravity
    work of the step is exact) and the drag billed at the mean of v^2 over the step,
    k (v_k^2 + v_{k+1}^2) / 2 (``step_model``); with v^2 linear in s over the step, the
    step's input is then the mean of the input the road needs along it.
    Measured against the converged optimum (docs/planner.md, "The converged optimum"):
    ``"mean"`` brings the default DP within 1 % of it at gamma = 0.1 on the three routes
    (+0.2 to +0.7 %, against +0.3 to +1.1 %) and shrinks the gap at gamma = 10 (+1.8 to
    +2.2 %, against +2.3 to +2.5 %; the rest is the paper's tracking term); the mean grade
    is what matters, the drag at the mean of v^2 moves the energy by 0.05 % and the exact
    solution of the v^2 dynamics with quadratic drag by the same to four digits. It is not
    the default: on the closed-loop test stretch of urban-12km its gamma = 10 plan brakes
    into the stop at 1720 m, on a 5 % descent, at -2855 N in the last step (-2621 N with
    "eq11"), the MPC stops 5 m short and the stretch's tracking RMSE is 0.83 m/s (0.36);
    on three other 1.2 km stretches it is equal or lower (tests/sim/test_closed_loop.py).

Discretization
    Stages s_k = s_0 + k ds for k = 0..N, N = ceil(L / ds) (ds is shortened to L / N so
    that the last stage is the destination). A stage takes the lowest route v_max of the
    route samples within half a step of it ([s_k - ds/2, s_k + ds/2)), so that a stop
    (v_max = 0) is never stepped over; with no sample there, v_max is interpolated.
    Speeds on the grid v = i dv, i = 0..floor(max v_max / dv); inputs ``n_inputs``
    equally spaced in [u_min, u_max], plus, per state, the two inputs that land exactly
    on the lowest and the highest feasible speed node of the next stage (without them a
    band narrower than one input step in v^2, as in a slow dip or at a stop, has no
    feasible input at all).

Bounds: how v_min gives way
    v_min cannot hold at standstill. U(s) is the fastest motion the input limits allow:
    from standstill at the origin at u_max, never above v_max(s), and able to stop at
    u_min at every stop (v_max = 0) and at the destination (and to slow down for every
    drop of v_max): U = min(forward sweep at u_max, backward sweep at u_min), each step
    rounded down to a grid node, so that U is itself a feasible grid trajectory. The
    bounds the planner enforces are

        v_hi(s) = U(s) <= v_max(s),      v_lo(s) = min(v_min(s) rounded up to the grid, U(s)),

    so v_min gives way exactly where it is faster than the limits allow (right after the
    origin and each stop, and before each stop and the destination); there the band is the
    single speed U and the plan accelerates or brakes at the limit, like the traffic-flow
    profile. States of the band from which no input reaches the next stage's feasible
    speeds (e.g. too slow to meet a rising v_min) are dropped too: ``StageGrid.lo``/``hi``
    are the feasible node ranges. In the forward sweep a speed that comes within 1e-4 node
    below a node (1e-5 m/s at dv = 0.1) is that node, its input the one landing there
    exactly: the bounds then hold exactly on the output, without tolerance.

Cost
    Units: v in km/h in both terms and u in N, so the cost per metre is
    v_kmh u_p + gamma (v_kmh - v_max_kmh)^2 (the paper does not state gamma's unit; this
    convention is the one that puts gamma = 10 and 0.1 nearest its two points).
    Power is billed at the step's mean speed (v_k + v_{k+1}) / 2 by default
    (``power_speed="mean"``): under the constant acceleration of Eq. 11 that is the exact
    time-average speed of the step, so u_p (v_k + v_{k+1}) / 2 is its mean power and the
    sum converges as ds shrinks. The start speed v_k that the paper's Eq. 12 writes
    (``power_speed="start"``) is first-order in ds: halving ds and dv moves the cost by
    2-4 % on the bundled route, against 0.3-0.6 % with the mean speed; it also favours
    pulse-and-glide. The tracking term uses v_k and v_max,k as written.

Solution
    Backward sweep of the cost-to-go on the grid (linear interpolation in v between nodes,
    float32 tables, vectorized over states x inputs), then a forward sweep from v_0 = 0
    (float64) that re-optimizes at the actual, off-grid state with the same input set
    against the interpolated cost-to-go. An infeasible route (the limits cannot drive it
    within the bounds) raises InputError naming the position.

Energy: positive traction work sum(max(u, 0) v dt) = sum(max(u, 0)) ds through
``vehicle.traction_energy_kwh``, with dt = ds / mean speed (exact under constant
acceleration), the same accounting for the plan and for the traffic-flow baseline.

Why one module of about 650 lines: the stage grid, the bounds and the two sweeps are one
algorithm that shares its invariants (node rounding, the landing inputs, the feasible node
ranges); split, the parts would have to export those private helpers to each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import (
    VehicleParams,
    gravity_force,
    rolling_resistance,
    traction_energy_kwh,
)
from vehicle_stack.planning.reference import Plan
from vehicle_stack.planning.route import Route

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
PowerSpeed = Literal["mean", "start"]
StageModel = Literal["eq11", "mean"]

KMH_PER_MPS = 3.6
EPS_NODE = 1e-4  # a speed this close to a node (in node units) is the node
_BIG = 1e30  # cost-to-go of an infeasible node (finite: 0 * _BIG must stay 0)
_INFEASIBLE = 1e20  # any candidate cost above this is infeasible
_BLOCK_ELEMENTS = 200_000  # states x inputs per block of precomputed tables
_MAX_GRID = 20_000_000  # stages x speed nodes (the cost-to-go table is 4 bytes each)


@dataclass(frozen=True)
class StageGrid:
    """The discretized route: stages, bounds after give-way, and the step dynamics.

    In node units (speed / dv) the dynamics of the step from stage k is
    ``P^2 = a i^2 + b u + c_k`` with ``(a, f) = step_model(vehicle, ds)``,
    ``b = 2 f ds / (m dv^2)`` and ``c_k = -2 f ds (F_rolling + F_gravity)(p_k) / (m dv^2)``,
    p_k the grid's grade of the step (module docstring, "Stage model").
    """

    s_m: Array  # stage positions, N + 1
    ds_m: float
    dv_mps: float
    v_max_mps: Array  # the route's upper bound at each stage (the cost's v_max)
    v_min_mps: Array  # the route's lower bound at each stage
    grade: Array  # grade of the step that starts at each stage (point or mean: stage_model)
    lo: IntArray  # feasible speed nodes lo[k]..hi[k] at stage k
    hi: IntArray
    a: float
    c: Array  # c_k, N values (one per step)
    n_nodes: int  # speed nodes 0..n_nodes-1
    vehicle: VehicleParams
    b: float  # b per newton: 2 f ds / (m dv^2)
    stage_model: StageModel

    @property
    def n_steps(self) -> int:
        return int(self.s_m.size - 1)

    @property
    def v_lo_mps(self) -> Array:
        return np.asarray(self.lo * self.dv_mps, dtype=np.float64)

    @property
    def v_hi_mps(self) -> Array:
        return np.asarray(self.hi * self.dv_mps, dtype=np.float64)

    @property
    def given_way(self) -> npt.NDArray[np.bool_]:
        """Stages where the lower bound is below the route's v_min (it gave way)."""
        return self.v_lo_mps < self.v_min_mps


@dataclass(frozen=True)
class Profile:
    """A speed profile on the stages with its inputs and accounting."""

    plan: Plan
    energy_kwh: float
    trip_time_s: float
    cost: float  # the planner's objective of this profile (for the gamma it was made with)


@dataclass(frozen=True)
class DPResult:
    profile: Profile
    grid: StageGrid
    gamma: float
    n_inputs: int
    power_speed: PowerSpeed

    @property
    def plan(self) -> Plan:
        return self.profile.plan


# ------------------------------------------------------------------------ discretization
def _floor_node(v: float, dv: float) -> int:
    return math.floor(v / dv + EPS_NODE)


def _ceil_node(v: float, dv: float) -> int:
    return math.ceil(v / dv - EPS_NODE)


def _stage_values(route: Route, s: Array, ds: float) -> tuple[Array, Array]:
    """v_max (lowest sample within half a step, else interpolated) and v_min at the stages."""
    n = s.size - 1
    k = np.clip(np.floor((route.s_m - s[0]) / ds + 0.5).astype(np.int64), 0, n)
    v_max = np.full(n + 1, np.inf)
    np.minimum.at(v_max, k, route.v_max_mps)
    empty = ~np.isfinite(v_max)
    v_max[empty] = np.interp(s[empty], route.s_m, route.v_max_mps)
    v_min = np.minimum(np.interp(s, route.s_m, route.v_min_mps), v_max)
    return v_max, v_min


def stage_grade(route: Route, grade_map: GradeMap | None, s: Array) -> Array:
    """Grade at positions s: the map's, else the route's column, else flat (checked)."""
    if grade_map is not None:
        grade = np.asarray(grade_map.grade_at(s), dtype=np.float64)
    elif route.grade is not None:
        grade = np.interp(s, route.s_m, route.grade)
    else:
        grade = np.zeros_like(s)
    if not np.all(np.isfinite(grade)) or np.any(np.abs(grade) >= 1.0):
        raise InputError("route: grade must be finite with |grade| < 1 (sin of the slope)")
    return grade


def stage_grid(
    route: Route,
    vehicle: VehicleParams | None = None,
    grade_map: GradeMap | None = None,
    ds_m: float = 10.0,
    dv_mps: float = 0.1,
    stage_model: StageModel = "eq11",
) -> StageGrid:
    """Discretize a route and compute the bounds the planner enforces (module docstring).

    The grade comes from ``grade_map`` if given, else from the route's ``grade`` column,
    else the road is flat. ``stage_model`` is the step dynamics (module docstring, "Stage
    model"). Raises InputError when the limits cannot drive the route.
    """
    veh = vehicle if vehicle is not None else VehicleParams()
    if stage_model not in ("eq11", "mean"):
        raise InputError(f"stage_model must be 'eq11' or 'mean', got {stage_model!r}")
    for name, val in (("ds", ds_m), ("dv", dv_mps)):
        if not (math.isfinite(val) and val > 0.0):
            raise InputError(f"{name} must be a positive number, got {val!r}")
    for name, arr in (("v_max_mps", route.v_max_mps), ("v_min_mps", route.v_min_mps)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"route: {name} has non-finite values")
    length = route.length_m
    if ds_m > length:
        raise InputError(f"ds = {ds_m} m is longer than the route ({length:.1f} m)")
    n = max(1, math.ceil(length / ds_m - 1e-9))
    ds = length / n
    s = route.s_m[0] + ds * np.arange(n + 1, dtype=np.float64)
    s[-1] = route.s_m[-1]
    v_max, v_min = _stage_values(route, s, ds)
    grade = stage_grade(route, grade_map, s)
    top = _floor_node(float(np.max(v_max)), dv_mps)
    if top < 1:
        raise InputError("route: v_max is below one speed step everywhere")
    if (n + 1) * (top + 1) > _MAX_GRID:
        raise InputError(
            f"grid too fine: {n + 1} stages x {top + 1} speeds (at most {_MAX_GRID:.0e} nodes)"
        )
    cap = np.array([min(_floor_node(float(v), dv_mps), top) for v in v_max], dtype=np.int64)
    cap[0] = cap[-1] = 0
    both = np.flatnonzero((cap[:-1] == 0) & (cap[1:] == 0))
    if both.size:
        raise InputError(
            f"route: v_max is 0 at two consecutive stages (s = {s[both[0]]:.1f} m and "
            f"{s[both[0] + 1]:.1f} m): the car cannot cover that step"
        )
    a, f = step_model(veh, ds, stage_model)
    if not a > 0.0:
        raise InputError(f"ds = {ds_m} m is too long for the drag model (a <= 0)")
    if stage_model == "mean":
        grade[:-1] = mean_grade(route, grade_map, s)
    m = veh.mass_kg
    resist = rolling_resistance(veh, grade[:-1]) + gravity_force(veh, grade[:-1])
    c = -2.0 * f * ds * resist / (m * dv_mps**2)
    b = 2.0 * f * ds / (m * dv_mps**2)
    lo, hi = _bounds(s, cap, v_min, a, b, c, veh, dv_mps)
    return StageGrid(s, ds, dv_mps, v_max, v_min, grade, lo, hi, a, c, top + 1, veh, b, stage_model)


def step_model(veh: VehicleParams, ds: float, stage_model: StageModel) -> tuple[float, float]:
    """(a, f) of the step dynamics w_next = a w + f 2 ds (u - R) / m, w = v^2, q = ds k / m.

    ``"eq11"``: the drag at v_k, ``a = 1 - 2 q``, ``f = 1``. ``"mean"``: the drag at the
    mean of v^2 over the step, k (w + w_next) / 2 (trapezoid: exact when v^2 is linear in
    s, as constant force makes it), ``a = (1 - q) / (1 + q)``, ``f = 1 / (1 + q)``.
    R is the rolling and gravity force of the grid's grade of the step.
    """
    q = ds * veh.drag_factor / veh.mass_kg
    if stage_model == "eq11":
        return 1.0 - 2.0 * q, 1.0
    return (1.0 - q) / (1.0 + q), 1.0 / (1.0 + q)


def mean_grade(route: Route, grade_map: GradeMap | None, s: Array) -> Array:
    """Mean of the grade over each step [s_k, s_k+1] (N values): the integral of the
    piecewise linear grade (``stage_grade`` at the stages and the knots between them)."""
    knots = grade_map.s_m if grade_map is not None else route.s_m
    pts = np.union1d(s, knots[(knots > s[0]) & (knots < s[-1])])
    g = stage_grade(route, grade_map, pts)
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(pts))))
    at = np.interp(s, pts, cum)
    return np.asarray(np.diff(at) / np.diff(s), dtype=np.float64)


def _reach(i: float, a: float, bmin: float, bmax: float, ck: float) -> tuple[float, float]:
    """(lowest, highest) next position in node units from node position i; -1 = stops short."""
    p2min = a * i * i + bmin + ck
    p2max = a * i * i + bmax + ck
    pmin = math.sqrt(p2min) if p2min >= 0.0 else -1.0
    pmax = math.sqrt(p2max) if p2max >= 0.0 else -1.0
    return pmin, pmax


def _can_reach(i: int, lo: int, hi: int, a: float, bmin: float, bmax: float, ck: float) -> bool:
    """Node i reaches some speed of [lo, hi] at the next stage (the rule the DP follows)."""
    pmin, pmax = _reach(float(i), a, bmin, bmax, ck)
    if pmax < 0.0 or pmax + EPS_NODE < lo or pmin - EPS_NODE > hi:
        return False
    if i == 0:  # from standstill the car must move: the next speed must be > 0
        return hi > 0 and pmax > EPS_NODE
    return True


def _bounds(
    s: Array,
    cap: IntArray,
    v_min: Array,
    a: float,
    b: float,
    c: Array,
    veh: VehicleParams,
    dv: float,
) -> tuple[IntArray, IntArray]:
    n = s.size - 1
    bmin, bmax = b * veh.u_min_n, b * veh.u_max_n
    cl = c.tolist()
    capl = cap.tolist()
    # fastest forward at u_max, capped by v_max
    fwd = [0] * (n + 1)
    for k in range(n):
        p2 = a * fwd[k] * fwd[k] + bmax + cl[k]
        if p2 <= 0.0:
            raise InputError(
                f"route: u_max cannot keep the car moving from s = {s[k]:.1f} m (too steep)"
            )
        fwd[k + 1] = min(capl[k + 1], math.floor(math.sqrt(p2) + EPS_NODE))
    # fastest from which u_min still meets every lower cap ahead (stops, drops, the end)
    bwd = [0] * (n + 1)
    for k in range(n - 1, -1, -1):
        reach = bwd[k + 1] + EPS_NODE
        p2 = (reach * reach - bmin - cl[k]) / a
        if p2 < 0.0:
            raise InputError(f"route: u_min cannot hold the car on the descent at s = {s[k]:.1f} m")
        i = min(capl[k], math.floor(math.sqrt(p2)))
        while i > 0 and _reach(float(i), a, bmin, bmax, cl[k])[0] - EPS_NODE > bwd[k + 1]:
            i -= 1
        bwd[k] = i
    env = [min(x, y) for x, y in zip(fwd, bwd, strict=True)]
    vmin_nodes = [_ceil_node(float(v), dv) for v in v_min.tolist()]
    lo = [min(x, e) for x, e in zip(vmin_nodes, env, strict=True)]
    hi = env
    lo[0] = hi[0] = 0
    lo[n] = hi[n] = 0
    # drop the nodes with no feasible continuation, backward
    for k in range(n - 1, -1, -1):
        nlo, nhi, ck = lo[k + 1], hi[k + 1], cl[k]
        i = lo[k]
        while i <= hi[k] and not _can_reach(i, nlo, nhi, a, bmin, bmax, ck):
            i += 1
        j = hi[k]
        while j >= i and not _can_reach(j, nlo, nhi, a, bmin, bmax, ck):
            j -= 1
        if i > j:
            raise InputError(
                f"route: no speed within the bounds at s = {s[k]:.1f} m can be driven on "
                f"with u in [{veh.u_min_n:g}, {veh.u_max_n:g}] N"
            )
        lo[k], hi[k] = i, j
    if lo[0] != 0:
        raise InputError("route: the car cannot start from standstill within the bounds")
    return np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)


# ------------------------------------------------------------------------------- the DP
def _inputs(veh: VehicleParams, n_inputs: int) -> Array:
    if n_inputs < 2:
        raise InputError(f"need at least 2 inputs, got {n_inputs}")
    return np.linspace(veh.u_min_n, veh.u_max_n, n_inputs)


def _check_gamma(gamma: float) -> None:
    if not (math.isfinite(gamma) and gamma >= 0.0):
        raise InputError(f"gamma must be a number >= 0, got {gamma!r}")


def _power_coef(grid: StageGrid, u: Array, power_speed: PowerSpeed) -> Array:
    """Cost of u_p per unit of (i + i_next) (mean) or of i (start): km/h * N * m."""
    up = np.maximum(u, 0.0)
    if power_speed == "mean":
        return 0.5 * KMH_PER_MPS * grid.dv_mps * grid.ds_m * up
    return KMH_PER_MPS * grid.dv_mps * grid.ds_m * up


def _track_cost(grid: StageGrid, gamma: float, k: int | IntArray, i: Array) -> Array:
    dev = KMH_PER_MPS * (i * grid.dv_mps - grid.v_max_mps[k])
    out: Array = gamma * grid.ds_m * dev * dev
    return out


def _time_cost(grid: StageGrid, time_weight: float, node_sum: Array) -> Array:
    """time_weight * dt of steps whose two speeds sum to node_sum (node units); a step
    from standstill to standstill (sum 0) is infinite, and infeasible anyway."""
    with np.errstate(divide="ignore"):
        out: Array = (2.0 * grid.ds_m * time_weight / grid.dv_mps) / np.asarray(node_sum)
    return out


def _landing_u(grid: StageGrid, i: Array, target: Array, ck: Array) -> Array:
    """Input that takes node position i exactly to node target (unclipped)."""
    out: Array = (target * target - grid.a * i * i - ck) / grid.b
    return out


def solve(
    grid: StageGrid,
    gamma: float,
    n_inputs: int = 61,
    power_speed: PowerSpeed = "mean",
    dtype: type[np.floating] = np.float32,
    time_weight: float = 0.0,
) -> DPResult:
    """Solve the DP on a stage grid (backward sweep, then forward sweep re-optimizing).

    ``time_weight`` (cost per second of trip time, in the cost's units) adds
    time_weight * dt to every step, dt = 2 ds / (v + v_next): with gamma = 0 the plans
    trace the energy-against-trip-time front itself (planning/optimum.py). It is not the
    paper's cost, and 0 (the default) leaves the paper's problem as it was.
    """
    _check_gamma(gamma)
    if not (math.isfinite(time_weight) and time_weight >= 0.0):
        raise InputError(f"time_weight must be a number >= 0, got {time_weight!r}")
    if power_speed not in ("mean", "start"):
        raise InputError(f"power_speed must be 'mean' or 'start', got {power_speed!r}")
    veh = grid.vehicle
    u = _inputs(veh, n_inputs)
    j_tab = _backward(grid, gamma, u, power_speed, dtype, time_weight)
    v, u_step = _forward(grid, gamma, u, power_speed, j_tab, time_weight)
    profile = _profile(grid, v, gamma, power_speed, u_step, time_weight)
    return DPResult(profile, grid, gamma, n_inputs, power_speed)


def _backward(
    grid: StageGrid,
    gamma: float,
    u: Array,
    power_speed: PowerSpeed,
    dtype: type[np.floating],
    time_weight: float = 0.0,
) -> npt.NDArray[np.floating]:
    """Cost-to-go J[k, i] of every stage (offset per stage; _BIG where infeasible).

    The tables that do not depend on J (next position, interpolation weight, stage cost of
    every state x input) are built for blocks of stages at once, cache sized; the sweep
    itself is then two gathers of J[k+1] and a minimum per stage. Columns 0..nu-1 are the
    grid inputs, the last two the inputs landing exactly on the next stage's lowest and
    highest feasible node. A transition that stops short (v_next^2 < 0) is sent to the
    padding node ``width - 2``, whose cost-to-go is _BIG like every infeasible node.
    """
    n = grid.n_steps
    lo, hi = grid.lo, grid.hi
    nu = u.size
    a, b = grid.a, grid.b
    beta = b * u
    bmin, bmax = float(beta[0]), float(beta[-1])
    kappa = _power_coef(grid, u, power_speed).astype(dtype)
    mean = power_speed == "mean"
    top = float(np.max(hi))
    reach_max = math.sqrt(max(a * top * top + bmax + float(np.max(grid.c)), 0.0))
    width = max(grid.n_nodes, math.ceil(reach_max)) + 3
    sink = float(width - 2) ** 2  # p2 of a transition that stops short
    j_tab = np.full((n + 1, width), _BIG, dtype=dtype)
    j_tab[n, 0] = 0.0
    beta_t = beta.astype(dtype)
    kappa_t = np.append(kappa, [0.0, 0.0]).astype(dtype)
    counts = (hi - lo + 1)[:n]
    ncol = nu + 2
    # tables reused by every block (fresh large arrays would page-fault on every block)
    rows_max = max(_BLOCK_ELEMENTS // ncol, int(np.max(counts)))
    buf_pos = np.empty((rows_max, ncol), dtype=dtype)
    buf_frac = np.empty((rows_max, ncol), dtype=dtype)
    buf_idx = np.empty((rows_max, ncol), dtype=np.intp)
    k = n - 1
    while k >= 0:
        # a block of stages k0..k whose tables fill about _BLOCK_ELEMENTS entries
        k0 = k
        size = int(counts[k])
        while k0 > 0 and size + int(counts[k0 - 1]) <= rows_max:
            k0 -= 1
            size += int(counts[k0])
        cnt = counts[k0 : k + 1]
        stage = np.repeat(np.arange(k0, k + 1), cnt)
        starts = np.cumsum(cnt) - cnt
        node = np.arange(size, dtype=np.float64) - np.repeat(starts, cnt) + lo[stage]
        ck = grid.c[stage]
        base_row = a * node * node + ck
        pos = buf_pos[:size]
        np.add(base_row.astype(dtype)[:, None], beta_t[None, :], out=pos[:, :nu])
        if np.any(base_row + bmin < 0.0):  # the strongest braking stops short somewhere
            grid_cols = pos[:, :nu]
            np.copyto(grid_cols, dtype(sink), where=grid_cols < 0)
        # the landing inputs, in float64
        pmin = np.sqrt(np.maximum(base_row + bmin, 0.0))
        pmin[base_row + bmin < 0.0] = -1.0
        p2max = base_row + bmax
        pmax = np.where(p2max >= 0.0, np.sqrt(np.maximum(p2max, 0.0)), -1.0)
        land_cost = np.empty((size, 2), dtype=np.float64)
        for col, nxt in enumerate((lo, hi)):
            target = nxt[stage + 1].astype(np.float64)
            ok = (pmax >= 0.0) & (pmin - EPS_NODE <= target) & (target <= pmax + EPS_NODE)
            ok &= (node > 0.0) | (target > 0.0)
            ul = np.clip(_landing_u(grid, node, target, ck), u[0], u[-1])
            coef = _power_coef(grid, ul, power_speed)
            pc = coef * (node + target) if mean else coef * node
            land_cost[:, col] = np.where(ok, pc, _BIG)
            pos[:, nu + col] = target * target
        np.sqrt(pos, out=pos)
        # next position = idx + frac (float32 suffices: the landing columns are exact
        # integers, and the grid inputs are not needed within 1e-4 of a band edge)
        frac = np.floor(pos, out=buf_frac[:size])
        idx = buf_idx[:size]
        np.copyto(idx, frac, casting="unsafe")
        np.subtract(pos, frac, out=frac)
        node_t = node.astype(dtype)[:, None]
        # time cost of each transition: time_weight * 2 ds / (dv (i + i_next))
        timed = _time_cost(grid, time_weight, pos + node_t) if time_weight > 0.0 else None
        if mean:
            cost = np.add(pos, node_t, out=pos)
            cost *= kappa_t
        else:
            cost = np.multiply(node_t, kappa_t, out=pos)
        cost[:, nu:] = land_cost
        if timed is not None:
            cost += timed.astype(dtype)
        track = _track_cost(grid, gamma, stage, node).astype(dtype)
        zero = np.flatnonzero(node == 0.0)
        if zero.size:  # standstill cannot stay at standstill
            sub = cost[zero]
            sub[(idx[zero] == 0) & (frac[zero] == 0)] = _BIG
            cost[zero] = sub
        # the sweep: only the gathers of J[k+1] and the minimum
        for kk in range(k, k0 - 1, -1):
            r0 = int(starts[kk - k0])
            r1 = r0 + int(cnt[kk - k0])
            jn = j_tab[kk + 1]
            dj = jn[1:] - jn[:-1]
            ix = idx[r0:r1]
            q = jn.take(ix)
            t = dj.take(ix)
            t *= frac[r0:r1]
            q += t
            q += cost[r0:r1]
            best = q.min(axis=1)
            best += track[r0:r1]
            best -= best.min()
            j_tab[kk, lo[kk] : hi[kk] + 1] = best
        k = k0 - 1
    # every node of the feasible sets must have a finite cost-to-go (stage_grid's promise)
    cols = np.arange(width)
    inside = (cols[None, :] >= lo[:, None]) & (cols[None, :] <= hi[:, None])
    if np.any(j_tab[inside] >= _INFEASIBLE):
        k_bad = int(np.flatnonzero(np.any(inside & (j_tab >= _INFEASIBLE), axis=1))[0])
        raise RuntimeError(f"dp: infeasible node inside the feasible set at stage {k_bad}")
    return j_tab


def _forward(
    grid: StageGrid,
    gamma: float,
    u: Array,
    power_speed: PowerSpeed,
    j_tab: npt.NDArray[np.floating],
    time_weight: float = 0.0,
) -> tuple[Array, Array]:
    """Forward sweep from standstill, re-optimizing at the actual state (float64).

    The candidates are those of _backward (grid inputs, then the two landing inputs), with
    the cost-to-go of the next stage interpolated at the exact next speed.
    """
    n = grid.n_steps
    nu = u.size
    a, b = grid.a, grid.b
    beta = np.append(b * u, [0.0, 0.0])
    kappa = np.append(_power_coef(grid, u, power_speed), [0.0, 0.0])
    unit = float(_power_coef(grid, np.ones(1), power_speed)[0])
    mean = power_speed == "mean"
    lo, hi = grid.lo.tolist(), grid.hi.tolist()
    cl = grid.c.tolist()
    umin, umax = float(u[0]), float(u[-1])
    bmin, bmax = float(beta[0]), float(beta[nu - 1])
    sink = float(j_tab.shape[1] - 2) ** 2
    pos_v = np.zeros(n + 1)  # speed in node units
    u_step = np.zeros(n + 1)
    i = 0.0
    for k in range(n):
        base_row = a * i * i + cl[k]
        p2 = beta + base_row
        if base_row + bmin < 0.0:
            p2[p2 < 0.0] = sink
        pmin = math.sqrt(base_row + bmin) if base_row + bmin >= 0.0 else -1.0
        pmax = math.sqrt(base_row + bmax) if base_row + bmax >= 0.0 else -1.0
        t_lo, t_hi = lo[k + 1], hi[k + 1]
        p2[nu] = t_lo * t_lo
        p2[nu + 1] = t_hi * t_hi
        pos = np.sqrt(p2)
        ix = (pos + EPS_NODE).astype(np.intp)
        frac = pos - ix
        np.maximum(frac, 0.0, out=frac)
        jn = j_tab[k + 1].astype(np.float64)
        j0 = jn.take(ix)
        q = jn[1:].take(ix) - j0
        q *= frac
        q += j0
        q += kappa * (pos + i) if mean else kappa * i
        if time_weight > 0.0:
            q += _time_cost(grid, time_weight, pos + i)
        for col, target in ((nu, t_lo), (nu + 1, t_hi)):
            ok = pmax >= 0.0 and pmin - EPS_NODE <= target <= pmax + EPS_NODE
            if ok and (i > 0.0 or target > 0):
                ul = min(max((target * target - base_row) / b, umin), umax)
                q[col] += unit * max(ul, 0.0) * ((i + target) if mean else i)
            else:
                q[col] = np.inf
        if i == 0.0:
            q[(ix == 0) & (frac == 0.0)] = np.inf
        j = int(np.argmin(q))
        if not q[j] < _INFEASIBLE:
            raise RuntimeError(f"dp: forward sweep found no feasible input at stage {k}")
        f = float(frac[j])
        nxt = float(ix[j]) + f
        # on a node: the input that lands there exactly (else the grid input itself)
        uk = float(u[j]) if f > 0.0 else min(max((nxt * nxt - base_row) / b, umin), umax)
        pos_v[k + 1] = nxt
        u_step[k] = uk
        i = nxt
    return pos_v * grid.dv_mps, u_step


# ---------------------------------------------------------------------- accounting
def step_inputs(grid: StageGrid, v: Array) -> Array:
    """The input of each step that takes v[k] to v[k+1] in the grid's stage model (N values)."""
    i = v / grid.dv_mps
    return _landing_u(grid, i[:-1], i[1:], grid.c)


def inputs_along(veh: VehicleParams, ds: float, grade: Array, v: Array) -> Array:
    """Eq. 11 as written (drag at v_k, grade p_k) solved for u on stages every ds with
    these speeds and grades (N values): optimum.evaluate's model on its fine stages."""
    resist = veh.drag_factor * v[:-1] ** 2
    resist = resist + rolling_resistance(veh, grade[:-1]) + gravity_force(veh, grade[:-1])
    out: Array = veh.mass_kg * (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * ds) + resist
    return out


def profile_cost(
    grid: StageGrid,
    v: Array,
    u: Array,
    gamma: float,
    power_speed: PowerSpeed = "mean",
    time_weight: float = 0.0,
) -> float:
    """The planner's objective sum((v_bill u_p + gamma (v - v_max)^2) ds) in km/h, N, m,
    plus time_weight times the trip time when it is given."""
    up = np.maximum(u[:-1], 0.0)
    v_bill = 0.5 * (v[:-1] + v[1:]) if power_speed == "mean" else v[:-1]
    dev = KMH_PER_MPS * (v[:-1] - grid.v_max_mps[:-1])
    per_m = KMH_PER_MPS * v_bill * up + gamma * dev * dev
    cost = float(np.sum(per_m) * grid.ds_m)
    if time_weight > 0.0:
        cost += time_weight * float(np.sum(2.0 * grid.ds_m / (v[:-1] + v[1:])))
    return cost


def _profile(
    grid: StageGrid,
    v: Array,
    gamma: float,
    power_speed: PowerSpeed,
    u: Array | None = None,
    time_weight: float = 0.0,
) -> Profile:
    """Inputs (from the dynamics unless given), time and energy of a speed profile."""
    if u is None:
        u = np.append(step_inputs(grid, v), 0.0)
    v_mean = 0.5 * (v[:-1] + v[1:])
    dt = grid.ds_m / v_mean
    t = np.concatenate(([0.0], np.cumsum(dt)))
    energy = traction_energy_kwh(u[:-1], v_mean, dt)
    cost = profile_cost(grid, v, u, gamma, power_speed, time_weight)
    return Profile(Plan(grid.s_m.copy(), v, u, t), energy, float(t[-1]), cost)


def traffic_flow_profile(
    grid: StageGrid, gamma: float = 0.0, power_speed: PowerSpeed = "mean"
) -> Profile:
    """The paper's baseline: follow v_max(s) within the input limits.

    Accelerate at u_max as soon as v_max allows, brake at u_min as late as possible
    (for every stop, every drop of v_max and the destination), hold v_max otherwise: the
    continuous envelope U of the module docstring without the grid. Energy and time with
    the same model and accounting as the plan (``cost`` is its objective for ``gamma``).
    """
    veh = grid.vehicle
    n = grid.n_steps
    cap = grid.v_max_mps.copy()
    cap[0] = cap[-1] = 0.0
    # the stage model in m/s: v_next^2 = a v^2 + dv^2 (b u + c_k)
    scale = grid.dv_mps**2
    a = grid.a
    wmax, wmin = scale * grid.b * veh.u_max_n, scale * grid.b * veh.u_min_n
    cw = (scale * grid.c).tolist()
    capl = cap.tolist()
    fwd = [0.0] * (n + 1)
    for k in range(n):
        w = a * fwd[k] ** 2 + wmax + cw[k]
        if w <= 0.0:
            raise InputError(f"route: u_max cannot keep the car moving at s = {grid.s_m[k]:.1f} m")
        fwd[k + 1] = min(capl[k + 1], math.sqrt(w))
    bwd = [0.0] * (n + 1)
    for k in range(n - 1, -1, -1):
        w = (bwd[k + 1] ** 2 - wmin - cw[k]) / a
        bwd[k] = min(capl[k], math.sqrt(w) if w > 0.0 else 0.0)
    v = np.minimum(np.asarray(fwd), np.asarray(bwd))
    v[0] = v[-1] = 0.0
    u = np.append(np.clip(step_inputs(grid, v), veh.u_min_n, veh.u_max_n), 0.0)
    return _profile(grid, v, gamma, power_speed, u)


def bounds_hold(grid: StageGrid, v: Array) -> bool:
    """v(0) = v(end) = 0, v_lo <= v <= v_hi <= v_max on every stage, and v >= v_min on
    every stage where v_min has not given way (exact comparisons, no tolerance)."""
    ok = v[0] == 0.0 and v[-1] == 0.0
    ok = ok and bool(np.all(v >= grid.v_lo_mps) and np.all(v <= grid.v_hi_mps))
    ok = ok and bool(np.all(v <= grid.v_max_mps))
    held = ~grid.given_way
    return ok and bool(np.all(v[held] >= grid.v_min_mps[held]))


def plan_route(
    route: Route,
    gamma: float,
    vehicle: VehicleParams | None = None,
    grade_map: GradeMap | None = None,
    ds_m: float = 10.0,
    dv_mps: float = 0.1,
    n_inputs: int = 61,
    power_speed: PowerSpeed = "mean",
    stage_model: StageModel = "eq11",
) -> DPResult:
    """stage_grid + solve."""
    _check_gamma(gamma)
    _inputs(vehicle or VehicleParams(), n_inputs)
    grid = stage_grid(route, vehicle, grade_map, ds_m, dv_mps, stage_model)
    return solve(grid, gamma, n_inputs, power_speed)
