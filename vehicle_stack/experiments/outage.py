"""``experiment outage``: GPS lost at a known position, the ``outage`` family (sim/outage.py).

Per seed the scenario's car runs up to the start s0 and drives a 3 km outage. Its
sensors (the car's own rates and resolution) are fed, decoded, to the stack's Estimator
from the moment the GPS is lost, at the known s0 and with nothing else known (the stack's
defaults, among them the matcher's window growing from s0: ``matching.grow``); velocity
integration runs beside the map-aided estimate on the same wheel speeds. Per seed and
length (1, 2, 3 km of the one drive: both estimators are causal): the map-aided RMSE
over the first 1 km, the final error at 1, 2 and 3 km and the 2-sigma coverage over the
3 km, the same for velocity integration (its coverage: none, it has no sigma).

Acceptance (issue 13 point 4), per seed set: the mean map-aided RMSE over the first km at
most half of velocity integration's; the mean |final error| at 1, 2 and 3 km at most half
of velocity integration's; the map-aided 2-sigma band covers the error at >= 90 % of all
samples. Seeds 1-10 are for tuning, 11-20 held out: run them apart (``--seeds``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.estimation.map_matching import MatchConfig
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.sim import outage
from vehicle_stack.sim.run import Truth, drive, steps_per_sample
from vehicle_stack.sim.scenarios import Scenario, build_scenario
from vehicle_stack.sim.sensors import accelerometer, wheel_speeds

Array = npt.NDArray[np.float64]
NAME = "outage"
MAX_RATIO = 0.5
MIN_COVERAGE = 0.9
# the stack's defaults, with the matcher's window growing from the known start (off by
# default: estimation/map_matching.py)
CONFIG = EstimatorConfig(matching=MatchConfig(grow=True))


@dataclasses.dataclass(frozen=True)
class Track:
    """The estimates at each wheel-speed sample of the outage."""

    t: Array  # the sample's time (the truth's clock)
    d_true: Array  # true distance from s0
    err: Array  # map-aided position error
    sd: Array  # its reported std
    err_vi: Array  # velocity integration's error


def sensor_streams(scenario: Scenario, truth: Truth) -> tuple[Array, Array, Array, Array]:
    """(t_imu, a_sensor, t_wheel, v_m) as decoded: the IMU at its rate from the plant, the
    four wheels at the car's own rate (interpolated from the plant), their mean v_m."""
    rng = np.random.default_rng([scenario.seed, 0x5E45])
    m = scenario.sensors
    idx = np.arange(0, truth.t.size, steps_per_sample(m.imu_rate_hz))
    t_imu = truth.t[idx]
    a = accelerometer(m, t_imu, truth.a[idx], truth.grade[idx], rng)
    t_wheel = np.arange(truth.t[0], truth.t[-1], 1.0 / m.wheel_rate_hz)
    w = wheel_speeds(m, np.interp(t_wheel, truth.t, truth.v), rng)
    return t_imu, a, t_wheel, w.mean(axis=1)


def run_seed(
    seed: int, config: EstimatorConfig, length_m: float = outage.OUTAGE_M
) -> tuple[Scenario, Track, Estimator]:
    """One outage: drive, sense, estimate from s0 on until length_m are driven."""
    sc = build_scenario(NAME, seed)
    assert sc.outage_start_m is not None
    s0 = sc.outage_start_m
    truth = drive(sc)
    t0 = float(np.interp(s0, truth.s, truth.t))
    t_end = float(np.interp(s0 + length_m, truth.s, truth.t))
    track, est = estimate_on(sc, truth, config, s0, t0, t_end)
    return sc, track, est


def estimate_on(
    sc: Scenario, truth: Truth, config: EstimatorConfig, s0: float, t0: float, t_end: float
) -> tuple[Track, Estimator]:
    """The scenario's sensors fed, decoded, to the stack's Estimator started at the known
    s0 at t0, until t_end; the estimates at each wheel-speed sample."""
    t_imu, a, t_wheel, v_m = sensor_streams(sc, truth)
    est = Estimator(
        dataclasses.replace(config, s0_m=s0),
        sc.prior_map,
        sc.sensors.imu_rate_hz,
        sc.sensors.wheel_rate_hz,
    )
    i_imu = np.flatnonzero((t_imu >= t0) & (t_imu <= t_end))
    i_wh = np.flatnonzero((t_wheel >= t0) & (t_wheel <= t_end))
    events = sorted(
        [(float(t_imu[i]), 0, float(a[i])) for i in i_imu]
        + [(float(t_wheel[i]), 1, float(v_m[i])) for i in i_wh]
    )
    t_out, s_out, var_out, vi_out = [], [], [], []
    for t, kind, x in events:
        if kind == 0:
            est.on_accel(t, x)
            continue
        est.on_wheel_speed(t, x)
        e = est.estimate(t)
        t_out.append(t)
        s_out.append(e.s_m)
        var_out.append(e.p_ss)
        vi_out.append(est.dead_reckoning.s_m)
    t_arr = np.asarray(t_out)
    s_true = np.interp(t_arr, truth.t, truth.s)
    track = Track(
        t_arr,
        s_true - s0,
        np.asarray(s_out) - s_true,
        np.sqrt(np.maximum(np.asarray(var_out), 0.0)),
        np.asarray(vi_out) - s_true,
    )
    return track, est


def metrics(track: Track) -> dict[str, float]:
    """RMSE over the first km, final error at 1, 2, 3 km, 2-sigma coverage (3 km)."""
    first = track.d_true <= 1000.0
    row = {
        "rmse_1km_m": _rms(track.err[first]),
        "rmse_1km_vi_m": _rms(track.err_vi[first]),
    }
    for length in outage.OUTAGE_LENGTHS_M:
        k = min(int(np.searchsorted(track.d_true, length)), track.d_true.size - 1)
        km = round(length / 1000.0)
        row[f"final_{km}km_m"] = float(track.err[k])
        row[f"final_{km}km_vi_m"] = float(track.err_vi[k])
    row["coverage_2sigma"] = float(np.mean(np.abs(track.err) <= 2.0 * track.sd))
    return row


def _rms(x: Array) -> float:
    return math.sqrt(float(np.mean(x * x)))


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over seeds, the map-aided / velocity-integration ratios and the checks."""

    def mean(key: str, absolute: bool = False) -> float:
        values = [abs(r[key]) if absolute else r[key] for r in rows]
        return sum(values) / len(values)

    out: dict[str, Any] = {
        "mean_rmse_1km_m": mean("rmse_1km_m"),
        "mean_rmse_1km_vi_m": mean("rmse_1km_vi_m"),
        "coverage_2sigma": mean("coverage_2sigma"),
    }
    out["ratio_rmse_1km"] = out["mean_rmse_1km_m"] / out["mean_rmse_1km_vi_m"]
    for length in outage.OUTAGE_LENGTHS_M:
        km = round(length / 1000.0)
        out[f"mean_abs_final_{km}km_m"] = mean(f"final_{km}km_m", True)
        out[f"mean_abs_final_{km}km_vi_m"] = mean(f"final_{km}km_vi_m", True)
        out[f"ratio_final_{km}km"] = out[f"mean_abs_final_{km}km_m"] / max(
            out[f"mean_abs_final_{km}km_vi_m"], 1e-9
        )
    checks = {"rmse_1km": out["ratio_rmse_1km"] <= MAX_RATIO}
    for length in outage.OUTAGE_LENGTHS_M:
        km = round(length / 1000.0)
        checks[f"final_{km}km"] = out[f"ratio_final_{km}km"] <= MAX_RATIO
    checks["coverage"] = out["coverage_2sigma"] >= MIN_COVERAGE
    out["acceptance"] = checks
    return out


def run(out_dir: Path, runs: int | None, seeds: list[int] | None = None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 10)
    chosen = seeds if seeds is not None else list(range(1, n + 1))
    config = CONFIG
    rows = []
    bar, _ = runs_progress(f"experiment {NAME}", len(chosen))
    with bar:
        for k, seed in enumerate(chosen):
            sc, track, _ = run_seed(seed, config)
            assert sc.outage_start_m is not None
            row: dict[str, Any] = {
                "seed": seed,
                "s0_m": sc.outage_start_m,
                "grade_change_500m": outage.grade_change(sc.road, sc.outage_start_m),
                "tire_error": float(np.mean(sc.sensors.tire_radius_error)),
                "wheel_rate_hz": sc.sensors.wheel_rate_hz,
            }
            row.update(metrics(track))
            rows.append(row)
            bar.update_to(k + 1)
    result: dict[str, Any] = {
        "experiment": NAME,
        "scenario": NAME,
        "estimator": config.kind,
        "seeds": chosen,
        "rows": rows,
    }
    result.update(summary(rows))
    return result


def render(result: dict[str, Any]) -> str:
    lines = [
        f"GPS outage from a known position ({result['estimator']} vs velocity integration), "
        f"seeds {_seed_label(result['seeds'])}",
        f"{'seed':>4} {'tire %':>7} {'Hz':>3} {'RMSE 1 km':>14} "
        f"{'final 1 km':>15} {'final 2 km':>15} {'final 3 km':>15} {'2sig':>5}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['seed']:>4} {100 * r['tire_error']:>7.2f} {r['wheel_rate_hz']:>3.0f} "
            f"{r['rmse_1km_m']:>6.2f} / {r['rmse_1km_vi_m']:>5.2f} "
            + " ".join(
                f"{r[f'final_{km}km_m']:>+6.2f} / {r[f'final_{km}km_vi_m']:>+6.2f}"
                for km in (1, 2, 3)
            )
            + f" {100 * r['coverage_2sigma']:>4.0f}%"
        )
    lines.append(
        f"mean {'':>11} {result['mean_rmse_1km_m']:>6.2f} / {result['mean_rmse_1km_vi_m']:>5.2f} "
        + " ".join(
            f"{result[f'mean_abs_final_{km}km_m']:>6.2f} / "
            f"{result[f'mean_abs_final_{km}km_vi_m']:>6.2f}"
            for km in (1, 2, 3)
        )
        + f" {100 * result['coverage_2sigma']:>4.0f}%"
    )
    finals = " / ".join(f"{result[f'ratio_final_{km}km']:.2f}" for km in (1, 2, 3))
    lines.append(
        f"ratio map-aided / VI: RMSE 1 km {result['ratio_rmse_1km']:.2f}, "
        f"|final| 1/2/3 km {finals} (target <= {MAX_RATIO})"
    )
    return "\n".join(lines)


def _seed_label(seeds: list[int]) -> str:
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(str(s) for s in seeds)
