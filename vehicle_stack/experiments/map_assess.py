"""``experiment map-assess``: does ``map assess``'s predicted sigma hold on simulated drives?

``map assess`` predicts, from the road's grade, the car's sensors and priors and the map's
stated error, the best sigma any estimator can have after 1 km of GPS loss from each
start, driving through at a nominal speed. Here the road is the Omaha road and the car
the ``outage`` family's (sim/outage.py): per seed, the GPS is lost at the seed's s0 and
the stack's map-aided estimator (``experiment outage``'s settings) and velocity
integration run 1 km. Compared, over the seeds:

- ``predicted_m``: map assess's bound after 1 km from each seed's s0 (RMS over the
  seeds), at its default 50 km/h, for the family described as a user would describe it
  in a config (``FAMILY``: the RMS of each quantity the family draws, the elevation
  maps' measured error statistics), the profile ``hyundai_genesis`` (50 Hz, 0.03125 km/h:
  the coarser of the family's two cars);
- ``predicted_defaults_m``: the same with the stack's default config (what map assess
  says when told nothing about the car);
- ``predicted_at_drive_speed_m``: the same at each drive's own mean speed over the km
  (about 30 km/h: the family's traffic, with stops) in place of 50 km/h;
- ``trajectory_bound_m``: the bound along each seed's true trajectory with its sensors as
  drawn (experiments/bound.py ``bound_along``): the prediction's own gap, nominal against
  actual (the speed profile and stops, this seed's noise and car);
- ``trajectory_bound_family_m``: the same drives with map assess's model of the family:
  between the two, the drive against the nominal one, then the seed's own sensors;
- ``rmse_m``: the map-aided estimator's RMS error at 1 km, ``rmse_vi_m`` velocity
  integration's, ``predicted_vi_m`` map assess's velocity-integration sigma.

Acceptance: ``predicted_m`` within 25 % of ``rmse_m``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.sensor_spec import sensor_spec
from vehicle_stack.estimation.assess import model_from_config, step_for
from vehicle_stack.estimation.bound import BoundModel, MapError, route_bound
from vehicle_stack.estimation.ekf import EkfNoise
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.experiments.bound import PRIORS, bound_along, bound_model, survey_map_error
from vehicle_stack.experiments.outage import CONFIG as OUTAGE_CONFIG
from vehicle_stack.experiments.outage import estimate_on
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.sim.run import drive
from vehicle_stack.sim.scenarios import build_scenario

NAME = "map-assess"
LENGTH_M = 1000.0
SPEED_KMH = 50.0  # map assess's default nominal speed
TOLERANCE = 0.25
PROFILE = "hyundai_genesis"


def _rms_uniform(a: float, b: float) -> float:
    """RMS of U(a, b): sqrt((a^2 + a b + b^2) / 3)."""
    return math.sqrt((a * a + a * b + b * b) / 3.0)


def family_config() -> EstimatorConfig:
    """The outage family's car as a config states it (sim/outage.py ``real_car``): the
    accelerometer's white noise U(0.05, 0.3) m/s^2, each wheel's U(0.01, 0.05) m/s (their
    mean of four: half), the start known exactly, the priors the family draws from
    (experiments/bound.py ``PRIORS``), the elevation maps' grade error as measured
    (``survey_map_error``)."""
    pr = PRIORS["outage"]
    me = survey_map_error("outage")
    return EstimatorConfig(
        initial_accel_std_mps2=_rms_uniform(0.05, 0.3),
        initial_wheel_std_mps=_rms_uniform(0.01, 0.05) / 2.0,
        noise=EkfNoise(
            grade_std=me.grade_std,
            grade_corr_m=me.corr_m,
            initial_s_std_m=0.0,
            initial_eps_std=pr.eps_std,
            initial_bias_std_mps2=pr.bias_std_mps2,
            initial_bias_rate_std_mps3=pr.bias_rate_std_mps3,
        ),
    )


def predicted(
    road: GradeMap, model: BoundModel, s0: float, flat: bool = False, speed_kmh: float = SPEED_KMH
) -> float:
    """map assess's sigma after LENGTH_M from s0 (``flat``: velocity integration's)."""
    v = speed_kmh / 3.6
    grade = np.zeros_like(road.grade) if flat else road.grade
    if flat:
        model = BoundModel(model.sensors, model.priors, MapError())
    out = route_bound(
        road.s_m, grade, np.full(road.s_m.size, v), model, s0, np.array([LENGTH_M]), step_for(v)
    )
    return float(out[0])


def run_one(seed: int, family: BoundModel, defaults: BoundModel) -> dict[str, Any]:
    """One seed: the errors at 1 km, the predictions at its s0, the trajectory bound."""
    sc = build_scenario("outage", seed)
    assert sc.outage_start_m is not None
    s0 = sc.outage_start_m
    truth = drive(sc)
    t0, t1, t_end = np.interp([s0, s0 + LENGTH_M, s0 + LENGTH_M + 50.0], truth.s, truth.t)
    track, _ = estimate_on(sc, truth, OUTAGE_CONFIG, s0, float(t0), float(t_end))
    k = min(int(np.searchsorted(track.d_true, LENGTH_M)), track.d_true.size - 1)
    t_b, sigma = bound_along(sc, truth, bound_model(sc), float(t0))
    t_f, sigma_f = bound_along(sc, truth, family, float(t0))
    speed_kmh = 3.6 * LENGTH_M / float(t1 - t0)
    return {
        "seed": seed,
        "s0_m": s0,
        "error_m": float(track.err[k]),
        "error_vi_m": float(track.err_vi[k]),
        "predicted_m": predicted(sc.road, family, s0),
        "predicted_defaults_m": predicted(sc.road, defaults, s0),
        "predicted_at_drive_speed_m": predicted(sc.road, family, s0, speed_kmh=speed_kmh),
        "predicted_vi_m": predicted(sc.road, family, s0, flat=True),
        "trajectory_bound_m": float(np.interp(t1, t_b, sigma)),
        "trajectory_bound_family_m": float(np.interp(t1, t_f, sigma_f)),
        "mean_speed_kmh": speed_kmh,
    }


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def run(out_dir: Path, runs: int | None, seeds: list[int] | None = None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 20)
    chosen = seeds if seeds is not None else list(range(1, n + 1))
    spec = sensor_spec(load_profile(PROFILE))
    family = model_from_config(family_config(), spec)
    defaults = model_from_config(EstimatorConfig(), spec)
    rows = []
    bar, _ = runs_progress(f"experiment {NAME}", len(chosen))
    with bar:
        for i, seed in enumerate(chosen):
            rows.append(run_one(seed, family, defaults))
            bar.update_to(i + 1)
    out: dict[str, Any] = {"experiment": NAME, "seeds": chosen, "length_m": LENGTH_M}
    for key, col in (
        ("rmse_m", "error_m"),
        ("rmse_vi_m", "error_vi_m"),
        ("predicted_m", "predicted_m"),
        ("predicted_defaults_m", "predicted_defaults_m"),
        ("predicted_at_drive_speed_m", "predicted_at_drive_speed_m"),
        ("predicted_vi_m", "predicted_vi_m"),
        ("trajectory_bound_m", "trajectory_bound_m"),
        ("trajectory_bound_family_m", "trajectory_bound_family_m"),
    ):
        out[key] = _rms([r[col] for r in rows])
    out["ratio_predicted_to_rmse"] = out["predicted_m"] / out["rmse_m"]
    out["ratio_predicted_vi_to_rmse_vi"] = out["predicted_vi_m"] / out["rmse_vi_m"]
    out["ratio_trajectory_bound_to_rmse"] = out["trajectory_bound_m"] / out["rmse_m"]
    # an RMS over n seeds is itself uncertain: about 1 / sqrt(2 n) of it (Gaussian errors)
    out["rmse_relative_std"] = 1.0 / math.sqrt(2.0 * len(rows))
    out["tolerance"] = TOLERANCE
    out["acceptance"] = {"within_25pct": abs(out["ratio_predicted_to_rmse"] - 1.0) <= TOLERANCE}
    out["rows"] = rows
    return out


def render(result: dict[str, Any]) -> str:
    lines = [
        f"map assess's sigma after {result['length_m'] / 1000:g} km against simulated "
        f"outages on the Omaha road (seeds {result['seeds'][0]}-{result['seeds'][-1]})",
        f"{'seed':>4} {'s0 m':>6} {'km/h':>5} {'error':>7} {'VI err':>7} {'pred':>6} "
        f"{'pred def':>8} {'traj bnd':>8} {'pred VI':>7}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['seed']:>4} {r['s0_m']:>6.0f} {r['mean_speed_kmh']:>5.1f} "
            f"{r['error_m']:>+7.2f} {r['error_vi_m']:>+7.2f} {r['predicted_m']:>6.2f} "
            f"{r['predicted_defaults_m']:>8.2f} {r['trajectory_bound_m']:>8.2f} "
            f"{r['predicted_vi_m']:>7.2f}"
        )
    lines.append(
        f"RMS: map-aided error {result['rmse_m']:.2f} m, predicted {result['predicted_m']:.2f} m "
        f"({result['ratio_predicted_to_rmse']:.2f}x; defaults "
        f"{result['predicted_defaults_m']:.2f} m, at the drives' speeds "
        f"{result['predicted_at_drive_speed_m']:.2f} m), bound along the true drives "
        f"{result['trajectory_bound_family_m']:.2f} m (the seeds' own sensors "
        f"{result['trajectory_bound_m']:.2f} m); velocity integration {result['rmse_vi_m']:.2f} m, "
        f"predicted {result['predicted_vi_m']:.2f} m"
    )
    return "\n".join(lines)
