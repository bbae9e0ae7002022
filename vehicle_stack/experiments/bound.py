"""``experiment bound``: each estimator's RMSE against the PCRLB of position.

Per scenario (``paper-sim``, ``hilly-drive``, ``flat``, ``outage``) and seed, the drive is
simulated, its sensors fed, decoded, to the stack's Estimator (as ``experiment outage``
does: from the start, or from the outage's known s0), once with the default map odometry
and once with the paper's EKF, velocity integration beside them. The bound
(``estimation/bound.py``) is computed along the same true trajectory for the scenario's
true model (``bound_model``: its sensors as drawn, the priors it draws from, the map's
error statistics), and per estimator

- ``bound_rmse_m``: sqrt of the mean bound variance over the estimate's samples;
- ``efficiency``: RMSE / bound_rmse (1 is the best any estimator can do);
- ``sigma_ratio``: the estimator's reported sigma (RMS) / the bound's; below 1 the
  estimator claims more than the signals hold (a bug: ``sigma_below_bound``).

The bound is a bound on the mean squared error over the scenario's draws (scale error,
bias, noise, map error), so one seed's RMSE may be below it; per scenario the figure to
judge is ``efficiency_<estimator>``: the RMS of the seeds' RMSE over the RMS of their
bounds (``pooled_*``). The gap's parts: the bound with the exact map, the bias known, a
1 % scale prior (an estimator that does not know the scenario's nominal tire error), and
map odometry given the true road as its map (``map_odometry_true_map``, against the
exact map's bound).

``monte_carlo``: the bound's own check, 200 seeds of a short paper-sim drive through the
model-consistent filter (the stack's EKF with the bound's states and noise).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.bound import (
    STANDSTILL_STD,
    BoundModel,
    MapError,
    Priors,
    Sensors,
    grade_error_statistics,
    trajectory_bound,
)
from vehicle_stack.estimation.ekf import EkfNoise, GradeMapEKF
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.experiments.estimators import EXACT_MAP, PAPER_EKF
from vehicle_stack.experiments.outage import CONFIG as OUTAGE_CONFIG
from vehicle_stack.experiments.outage import Track, estimate_on
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.sim import outage
from vehicle_stack.sim.run import Truth, drive, steps_per_sample
from vehicle_stack.sim.scenarios import PAPER_SIM_SCALE_STD, Scenario, build_scenario, survey_map
from vehicle_stack.sim.sensors import accelerometer, wheel_speeds

Array = npt.NDArray[np.float64]
NAME = "bound"
SCENARIOS = ("paper-sim", "hilly-drive", "flat", "outage")
SIGMA_BAND = (0.8, 1.25)  # reported sigma / bound where the estimator is efficient
EFFICIENT = 1.2  # RMSE / bound at or below which an estimator counts as efficient
WHEEL_SPREAD_STD = 0.0005  # each wheel's own radius error about the car's (scenarios.py)
# the scenarios' draws (sim/scenarios.py, sim/outage.py) as start distributions: the
# variance of each (E x^2 of a +-U(a, b) draw: (a^2 + a b + b^2) / 3)
HILLY_PRIORS = Priors(
    eps_std=WHEEL_SPREAD_STD / 2.0,  # 0.005 + N(0, 0.0005) per wheel: their mean
    bias_std_mps2=0.05,
    bias_rate_std_mps3=math.sqrt((1.0 + 3.0 + 9.0) / 3.0) * 1e-5,  # +-U(1e-5, 3e-5)
)
PRIORS = {
    "paper-sim": Priors(eps_std=PAPER_SIM_SCALE_STD),
    "hilly-drive": HILLY_PRIORS,
    "flat": HILLY_PRIORS,
    "outage": Priors(
        v_std_mps=30.0,  # moving at s0, speed unknown: the first wheel speed fixes it
        eps_std=math.sqrt((25.0 + 75.0 + 225.0) / 3.0 * 1e-6 + WHEEL_SPREAD_STD**2 / 4.0),
        bias_std_mps2=math.sqrt((0.01 + 0.04 + 0.16) / 3.0),  # +-U(0.1, 0.4)
    ),
}
# map odometry as the other experiments run it: told the map is exact on paper-sim
# (experiment paper-localization), the window growing from s0 in the outage
CONFIGS = {"paper-sim": EXACT_MAP, "outage": OUTAGE_CONFIG}
WIDE_SCALE_STD = 0.01  # a scale prior that does not know the scenario's nominal tire error
DBC_WHEEL_QUANTUM = 0.01  # m/s, VS_WHEEL_SPEEDS (dbc/vehicle_stack.dbc)
DBC_ACCEL_QUANTUM = 0.001  # m/s^2, VS_IMU ACCEL_LONG
MC_SEEDS = 200
MC_DURATION_S = 60.0


@functools.cache
def survey_map_error(road_key: str, seeds: int = 8) -> MapError:
    """The grade error statistics of ``survey_map`` on the named scenario's road (the
    elevation-source maps of hilly-drive and outage), from ``seeds`` draws."""
    road = build_scenario(road_key, 1).road
    s = np.arange(road.s_min, road.s_max, 5.0)
    errors = [
        np.asarray(survey_map(road, np.random.default_rng([k, 0xE22])).grade_at(s))
        - np.asarray(road.grade_at(s))
        for k in range(seeds)
    ]
    return grade_error_statistics(5.0, np.asarray(errors))


def bound_model(
    sc: Scenario,
    exact_map: bool = False,
    bias_known: bool = False,
    scale_std: float | None = None,
    bus: bool = False,
) -> BoundModel:
    """The scenario's true model: its sensors as drawn, the start distributions it draws
    from, its map's error (none where the map is the road, or with ``exact_map``). The
    parts of the gap: ``bias_known``, a scale prior of ``scale_std``. ``bus``: the
    signals as decoded from the stack's bus, quantized by its DBC as well (replay)."""
    m = sc.sensors
    q_a, q_w = (DBC_ACCEL_QUANTUM, DBC_WHEEL_QUANTUM) if bus else (0.0, 0.0)
    sensors = Sensors(
        m.accel_noise_std_mps2,
        m.wheel_noise_std_mps,
        m.imu_rate_hz,
        m.wheel_rate_hz,
        math.hypot(m.accel_quantum_mps2, q_a),  # two roundings: their variances add
        math.hypot(m.wheel_quantum_mps, q_w),
    )
    priors = PRIORS[sc.name]
    if bias_known:
        priors = dataclasses.replace(priors, bias_std_mps2=0.0, bias_rate_std_mps3=0.0)
    if scale_std is not None:
        priors = dataclasses.replace(priors, eps_std=scale_std)
    exact = exact_map or sc.prior_map is sc.road
    map_error = MapError() if exact else survey_map_error(sc.name)
    return BoundModel(sensors, priors, map_error)


def bound_along(sc: Scenario, truth: Truth, model: BoundModel, t0: float) -> tuple[Array, Array]:
    """(t, sigma): the bound at the IMU steps from t0 on, the wheel speeds applied at the
    first step at or after each sample (the car's own rate, as ``estimate_on`` feeds
    them)."""
    m = sc.sensors
    idx = np.arange(0, truth.t.size, steps_per_sample(m.imu_rate_hz))
    t, s, v = truth.t[idx], truth.s[idx], truth.v[idx]
    keep = t >= t0 - 1e-9
    t, s, v = t[keep], s[keep], v[keep]
    t_wheel = np.arange(truth.t[0], truth.t[-1], 1.0 / m.wheel_rate_hz)
    wheel = np.zeros(t.size, dtype=bool)
    hits = np.searchsorted(t, t_wheel - 1e-9)
    wheel[hits[hits < t.size]] = True
    slope = np.asarray(sc.road.dgrade_ds_at(s), dtype=float)
    eps = float(np.mean(m.tire_radius_error))
    return t, trajectory_bound(t, s, v, slope, eps, wheel, model)


def replay_bound_rmse(sc: Scenario, truth: Truth) -> float:
    """The bound's RMS over a replay's evaluation: at the reference unit's samples, the
    signals as decoded from the stack's bus (``bound_model(bus=True)``)."""
    t_b, sigma = bound_along(sc, truth, bound_model(sc, bus=True), float(truth.t[0]))
    idx = np.arange(0, truth.t.size, steps_per_sample(sc.sensors.ref_rate_hz))
    return math.sqrt(float(np.mean(np.interp(truth.t[idx], t_b, sigma) ** 2)))


def _rms(x: Array) -> float:
    return math.sqrt(float(np.mean(x * x)))


def _span(sc: Scenario, truth: Truth) -> tuple[float, float, float]:
    """(s0, t0, t_end): the known start and the estimated span (the outage's 3 km, else
    the whole drive)."""
    if sc.outage_start_m is None:
        return float(truth.s[0]), float(truth.t[0]), float(truth.t[-1])
    s0 = sc.outage_start_m
    t0 = float(np.interp(s0, truth.s, truth.t))
    return s0, t0, float(np.interp(s0 + outage.OUTAGE_M, truth.s, truth.t))


def _scores(track: Track, t_b: Array, sigma: Array, err: Array, sd: Array | None) -> dict[str, Any]:
    bound_rmse = math.sqrt(float(np.mean(np.interp(track.t, t_b, sigma) ** 2)))
    rmse = _rms(err)
    row: dict[str, Any] = {
        "rmse_m": rmse,
        "bound_rmse_m": bound_rmse,
        "efficiency": rmse / bound_rmse if bound_rmse > 0.0 else math.inf,
    }
    if sd is not None:
        ratio = _rms(sd) / bound_rmse if bound_rmse > 0.0 else math.inf
        row["sigma_ratio"] = ratio
        row["sigma_below_bound"] = bool(ratio < 1.0)
    return row


def run_seed(name: str, seed: int) -> dict[str, Any]:
    """One scenario and seed: the three estimators against the bound, and the bound
    without the map's error, with the bias known."""
    sc = build_scenario(name, seed)
    truth = drive(sc)
    s0, t0, t_end = _span(sc, truth)
    default = CONFIGS.get(name, EstimatorConfig())
    ours, _ = estimate_on(sc, truth, default, s0, t0, t_end)
    paper, _ = estimate_on(sc, truth, PAPER_EKF, s0, t0, t_end)
    t_b, sigma = bound_along(sc, truth, bound_model(sc), t0)
    row: dict[str, Any] = {
        "scenario": name,
        "seed": seed,
        "map_odometry": _scores(ours, t_b, sigma, ours.err, ours.sd),
        "paper_ekf": _scores(paper, t_b, sigma, paper.err, paper.sd),
        "velocity_integration": _scores(ours, t_b, sigma, ours.err_vi, None),
    }
    if sc.prior_map is not sc.road:  # map odometry given the true road as its map,
        # against the exact map's bound
        told = dataclasses.replace(default, matching=EXACT_MAP.matching)
        on_road = dataclasses.replace(sc, prior_map=sc.road)
        exact, _ = estimate_on(on_road, truth, told, s0, t0, t_end)
        t_x, sig_x = bound_along(sc, truth, bound_model(sc, exact_map=True), t0)
        row["map_odometry_true_map"] = _scores(exact, t_x, sig_x, exact.err, exact.sd)
    for key, model in (
        ("bound_exact_map_m", bound_model(sc, exact_map=True)),
        ("bound_bias_known_m", bound_model(sc, bias_known=True)),
        ("bound_wide_scale_prior_m", bound_model(sc, scale_std=WIDE_SCALE_STD)),
        (
            "bound_exact_map_wide_scale_prior_m",
            bound_model(sc, exact_map=True, scale_std=WIDE_SCALE_STD),
        ),
    ):
        t_x, sig_x = bound_along(sc, truth, model, t0)
        row[key] = math.sqrt(float(np.mean(np.interp(ours.t, t_x, sig_x) ** 2)))
    return row


ESTIMATORS = ("map_odometry", "paper_ekf", "velocity_integration")
BOUND_PARTS = ("exact_map", "bias_known", "wide_scale_prior", "exact_map_wide_scale_prior")


def _pooled(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per scenario: mean efficiency of each estimator, the mean bounds, the runs where
    map odometry is above 1.2x, the sigma ratios and the runs whose sigma is below the
    bound."""
    out: dict[str, Any] = {}
    for name in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == name]
        block: dict[str, Any] = {"seeds": [r["seed"] for r in rs]}
        block["mean_bound_rmse_m"] = float(np.mean([r["map_odometry"]["bound_rmse_m"] for r in rs]))
        for part in BOUND_PARTS:
            block[f"mean_bound_{part}_m"] = float(np.mean([r[f"bound_{part}_m"] for r in rs]))
        block["pooled_bound_rmse_m"] = _pooled([r["map_odometry"]["bound_rmse_m"] for r in rs])
        for part in BOUND_PARTS:
            block[f"pooled_bound_{part}_m"] = _pooled([r[f"bound_{part}_m"] for r in rs])
        for est in (*ESTIMATORS, "map_odometry_true_map"):
            if est not in rs[0]:
                continue
            block[f"mean_rmse_{est}_m"] = float(np.mean([r[est]["rmse_m"] for r in rs]))
            block[f"mean_efficiency_{est}"] = float(np.mean([r[est]["efficiency"] for r in rs]))
            block[f"pooled_rmse_{est}_m"] = _pooled([r[est]["rmse_m"] for r in rs])
            block[f"efficiency_{est}"] = block[f"pooled_rmse_{est}_m"] / _pooled(
                [r[est]["bound_rmse_m"] for r in rs]
            )
        block["map_odometry_above_target"] = [
            r["seed"] for r in rs if r["map_odometry"]["efficiency"] > EFFICIENT
        ]
        for est in ("map_odometry", "paper_ekf"):
            block[f"sigma_ratio_{est}"] = [r[est]["sigma_ratio"] for r in rs]
            block[f"sigma_below_bound_{est}"] = [
                r["seed"] for r in rs if r[est]["sigma_below_bound"]
            ]
        out[name] = block
    return out


def monte_carlo(seeds: int = MC_SEEDS, duration_s: float = MC_DURATION_S) -> dict[str, Any]:
    """The bound's Monte Carlo check: one true trajectory (the first ``duration_s`` of
    paper-sim seed 1: the driver does not depend on the sensors), ``seeds`` draws of the
    scale error (the scenario's prior) and of the sensors' noise, each through the
    model-consistent filter: the stack's EKF with the states [s, v, eps], the true noise,
    the exact map and the true priors (start known), no gate. Returns the MSE of the
    position over the seeds (each step, then averaged over the drive), the bound's mean
    variance, their ratio and an upper estimate of its standard error."""
    sc = build_scenario("paper-sim", 1)
    truth = drive(sc)
    keep = truth.t <= duration_s + 1e-9
    t, s_true, v_true = truth.t[keep], truth.s[keep], truth.v[keep]
    a_true, grade = truth.a[keep], truth.grade[keep]
    base = sc.sensors
    per = steps_per_sample(base.wheel_rate_hz)
    wheel = np.zeros(t.size, dtype=bool)
    wheel[::per] = True
    model = BoundModel(
        Sensors(base.accel_noise_std_mps2, base.wheel_noise_std_mps, wheel_rate_hz=100.0 / per),
        PRIORS["paper-sim"],
    )
    slope = np.asarray(sc.road.dgrade_ds_at(s_true), dtype=float)
    sq = np.zeros(t.size)
    per_seed = np.zeros(seeds)
    bound_var = np.zeros(t.size)
    # the scale error stratified over its prior (the k-th of ``seeds`` quantiles, in a
    # random order): it is most of the error, so the MSE's sampling error drops
    order = np.random.default_rng(0xB0D).permutation(seeds)
    strata = NormalDist(0.0, PAPER_SIM_SCALE_STD)
    for k in range(seeds):
        rng = np.random.default_rng([k, 0xB0D])
        eps = strata.inv_cdf((float(order[k]) + 0.5) / seeds)
        m = dataclasses.replace(base, tire_radius_error=(eps, eps, eps, eps))
        a = accelerometer(m, t, a_true, grade, rng)
        v_m = wheel_speeds(m, v_true[wheel], rng).mean(axis=1)
        err = _consistent_filter(sc.road, t, s_true, a, wheel, v_m, model)
        sq += err**2
        per_seed[k] = float(np.mean(err**2))
        if k == 0:  # the bound depends on eps through H only, at 5e-4: the mean's suffices
            bound_var = trajectory_bound(t, s_true, v_true, slope, 0.0, wheel, model) ** 2
    mse = float(np.mean(sq / seeds))
    bound = float(np.mean(bound_var))
    return {
        "seeds": seeds,
        "duration_s": duration_s,
        "mse_m2": mse,
        "bound_var_m2": bound,
        "ratio": mse / bound,
        # plain sampling's standard error: the stratified estimate's is lower
        "ratio_std_error_max": float(np.std(per_seed, ddof=1) / math.sqrt(seeds)) / bound,
    }


def _consistent_filter(
    road: GradeMap,
    t: Array,
    s_true: Array,
    a: Array,
    wheel: Array,
    v_m: Array,
    model: BoundModel,
) -> Array:
    """The position error at each step of the stack's EKF [s, v, eps] run on the bound's
    model (the accelerometer sample of a step is its mean acceleration: ``a[k]`` moves
    the state from t[k - 1] to t[k]). The EKF steps s by v dt where the plant steps it by
    the mean speed: its estimate is compared at the mid-step position it holds,
    s + v dt / 2."""
    sn = model.sensors
    noise = EkfNoise(
        grade_std=0.0,
        initial_s_std_m=0.0,
        initial_v_std_mps=0.0,
        initial_eps_std=model.priors.eps_std,
    )
    ekf = GradeMapEKF(
        road,
        noise,
        float(s_true[0]),
        0.0,
        estimate_bias=False,
        estimate_scale=True,
        estimate_grade_error=False,
        gate=math.inf,
    )
    accel_std = math.sqrt(sn.accel_var)
    wheel_std = math.sqrt(sn.wheel_var)
    err = np.zeros(t.size)
    j = 0
    for k in range(t.size):
        if k > 0:
            ekf.predict(float(t[k] - t[k - 1]), float(a[k]), accel_std)
        if wheel[k]:
            reading = float(v_m[j])
            ekf.update_speed(reading, wheel_std if reading > 0.0 else STANDSTILL_STD)
            j += 1
        dt = float(t[1] - t[0])
        err[k] = float(ekf.x[0]) + 0.5 * dt * float(ekf.x[1]) - float(s_true[k])
    return err


def run(out_dir: Path, runs: int | None, seeds: list[int] | None = None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 10)
    chosen = seeds if seeds is not None else list(range(1, n + 1))
    rows = []
    bar, _ = runs_progress(f"experiment {NAME}", len(chosen) * len(SCENARIOS))
    with bar:
        for i, name in enumerate(SCENARIOS):
            for j, seed in enumerate(chosen):
                rows.append(run_seed(name, seed))
                bar.update_to(i * len(chosen) + j + 1)
    return {
        "experiment": NAME,
        "seeds": chosen,
        "target_efficiency": EFFICIENT,
        "sigma_band": list(SIGMA_BAND),
        "rows": rows,
        "scenarios": summarize(rows),
        "monte_carlo": monte_carlo(),
    }


def render(result: dict[str, Any]) -> str:
    lines = [
        "Position RMSE / the PCRLB (efficiency; 1 is the best possible), per scenario",
        f"{'scenario':>12} {'seed':>4} {'bound m':>8} {'map odo':>8} {'paper EKF':>9} "
        f"{'VI':>8} {'sig/bnd':>8} {'exact map':>9} {'bias known':>10} {'eps 1 %':>8}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['scenario']:>12} {r['seed']:>4} {r['map_odometry']['bound_rmse_m']:>8.2f} "
            f"{r['map_odometry']['efficiency']:>8.2f} {r['paper_ekf']['efficiency']:>9.2f} "
            f"{r['velocity_integration']['efficiency']:>8.2f} "
            f"{r['map_odometry']['sigma_ratio']:>8.2f} {r['bound_exact_map_m']:>9.2f} "
            f"{r['bound_bias_known_m']:>10.2f} {r['bound_wide_scale_prior_m']:>8.2f}"
        )
    for name, b in result["scenarios"].items():
        lines.append(
            f"{name}: bound {b['pooled_bound_rmse_m']:.2f} m (RMS), efficiency map odometry "
            f"{b['efficiency_map_odometry']:.2f}, paper EKF "
            f"{b['efficiency_paper_ekf']:.2f}, VI "
            f"{b['efficiency_velocity_integration']:.2f}; above "
            f"{result['target_efficiency']}x: {b['map_odometry_above_target'] or 'none'}; "
            f"sigma below the bound: {b['sigma_below_bound_map_odometry'] or 'none'}"
        )
    mc = result["monte_carlo"]
    lines.append(
        f"Monte Carlo ({mc['seeds']} seeds, {mc['duration_s']:.0f} s of paper-sim): MSE of "
        f"the model-consistent filter / bound = {mc['ratio']:.3f}"
    )
    return "\n".join(lines)
