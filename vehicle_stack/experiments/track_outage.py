"""``experiment track-outage``: the held-out check's path, on simulated drives.

Issue 13's held-out drive is a production car's log, a map built by ``map build`` from the
car's own GNSS track, and ``replay --reference TRACK.csv --record`` with no route. This
experiment walks that path as a user would, through the CLI (subprocesses, nothing
in-process), on the ``outage`` family's 1 km from s0 (sim/outage.py):

- the drive's sensors as the car's CAN frames (``sim/car_log.py``): a Toyota RAV4's
  (``toyota_rav4``: 80 Hz ``WHEEL_SPEEDS``, ``KINEMATICS`` with its sign) or a Hyundai
  Kona's (``hyundai_kona``: 50 Hz ``WHL_SPD11`` with its counter and checksum,
  ``ESP12``), as the seed's car draw says, in a candump log on an epoch clock;
- its GNSS track ``t_s,lat_deg,lon_deg,alt_m`` at 10 Hz with one of three altitude
  sources (``car_log.ALTITUDE_ERRORS``: ``exact``, ``ins``, ``gnss``);
- ``map build TRACK --out MAP`` (the defaults), then ``replay LOG --profile P --map MAP
  --reference TRACK --record R.mcap --json`` (the defaults: the window grows from the
  reference's first fix);
- from the replay JSON the ``ekf`` and ``dead_reckoning`` blocks, and from the MCAP, read
  back with the official reader, the number of estimates.

Acceptance per altitude source, the held-out drive's targets on the means over seeds:
map-aided RMSE at most half of velocity integration's, |final error| at most 4 m, and at
least 100 estimates in every MCAP.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.experiments import output_and_runs
from vehicle_stack.io.csvio import write_columns
from vehicle_stack.io.logs import write_log
from vehicle_stack.io.progress import runs_progress
from vehicle_stack.sim import outage
from vehicle_stack.sim.car_log import ALTITUDE_ERRORS, car_frames, gnss_track
from vehicle_stack.sim.run import drive
from vehicle_stack.sim.scenarios import build_scenario

NAME = "track-outage"
LENGTH_M = 1000.0  # the held-out drive's
PROFILES = {"hyundai": "hyundai_kona", "toyota": "toyota_rav4"}  # outage.CARS -> profile
MAX_RATIO = 0.5
MAX_FINAL_M = 4.0
MIN_ESTIMATES = 100


def profile_for(wheel_rate_hz: float) -> str:
    """The profile of the seed's car (outage.CARS, told apart by their wheel rate)."""
    car = next(c for c in outage.CARS if c.wheel_rate_hz == wheel_rate_hz)
    return PROFILES[car.name]


def write_drive(seed: int, source: str, out: Path) -> dict[str, Any]:
    """The seed's 1 km from s0 as a car's log and its GNSS track CSV in ``out``."""
    sc = build_scenario("outage", seed)
    assert sc.outage_start_m is not None
    s0 = sc.outage_start_m
    profile = profile_for(sc.sensors.wheel_rate_hz)
    truth = drive(sc)
    t0 = float(np.interp(s0, truth.s, truth.t))
    t1 = float(np.interp(s0 + LENGTH_M, truth.s, truth.t))
    codec = Codec(load_profile(profile))
    rng = np.random.default_rng([seed, 0x7AC])
    write_log(out / "drive.log", car_frames(codec, sc.sensors, truth, t0, t1, rng))
    t, lat, lon, alt = gnss_track(sc.road, truth, t0, t1, ALTITUDE_ERRORS[source], rng)
    write_columns(
        out / "track.csv",
        {"t_s": t, "lat_deg": lat, "lon_deg": lon, "alt_m": alt},
        {"t_s": ".3f", "lat_deg": ".8f", "lon_deg": ".8f", "alt_m": ".3f"},
    )
    return {
        "seed": seed,
        "altitude": source,
        "profile": profile,
        "s0_m": s0,
        "tire_error": float(np.mean(sc.sensors.tire_radius_error)),
    }


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    run = subprocess.run(
        [sys.executable, "-m", "vehicle_stack", *args], capture_output=True, text=True
    )
    if run.returncode != 0:
        raise RuntimeError(f"vehicle-stack {' '.join(args)}: exit {run.returncode}: {run.stderr}")
    return run


def estimates_in(mcap: Path) -> int:
    """Messages on the estimate topic of a recording (the official mcap reader)."""
    from vehicle_stack.telemetry.recorder import read_mcap

    return sum(1 for m in read_mcap(mcap) if m.topic.endswith("/estimate"))


def run_one(seed: int, source: str, out: Path) -> dict[str, Any]:
    """One seed and altitude source down the user's path; its row."""
    out.mkdir(parents=True, exist_ok=True)
    row = write_drive(seed, source, out)
    _cli("map", "build", str(out / "track.csv"), "--out", str(out / "map.csv"))
    replay = _cli(
        "replay",
        str(out / "drive.log"),
        "--profile",
        row["profile"],
        "--map",
        str(out / "map.csv"),
        "--reference",
        str(out / "track.csv"),
        "--record",
        str(out / "r.mcap"),
        "--json",
    )
    result = json.loads(replay.stdout)
    ekf, vi = result["ekf"], result["dead_reckoning"]
    row.update(
        rmse_m=ekf["rmse_m"],
        rmse_vi_m=vi["rmse_m"],
        final_m=ekf["final_error_m"],
        final_vi_m=vi["final_error_m"],
        coverage_2sigma=ekf["within_2sigma"],
        estimates=estimates_in(out / "r.mcap"),
        growing_fixes=result["estimation"]["updates"].get("start_fix", 0),
        no_fix=result["estimation"]["no_fix"],
    )
    return row


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per altitude source: means over seeds, the ratios and the checks."""
    out: dict[str, Any] = {}
    for source in dict.fromkeys(r["altitude"] for r in rows):
        part = [r for r in rows if r["altitude"] == source]

        def mean(key: str, part: list[dict[str, Any]] = part) -> float:
            return sum(abs(r[key]) for r in part) / len(part)

        block = {
            "mean_rmse_m": mean("rmse_m"),
            "mean_rmse_vi_m": mean("rmse_vi_m"),
            "mean_abs_final_m": mean("final_m"),
            "mean_abs_final_vi_m": mean("final_vi_m"),
            "coverage_2sigma": mean("coverage_2sigma"),
            "min_estimates": min(r["estimates"] for r in part),
            "seeds_within_targets": sum(
                r["rmse_m"] <= MAX_RATIO * r["rmse_vi_m"] and abs(r["final_m"]) <= MAX_FINAL_M
                for r in part
            ),
        }
        block["ratio_rmse"] = block["mean_rmse_m"] / block["mean_rmse_vi_m"]
        out[source] = block
    acceptance = {}
    for source, b in out.items():
        acceptance[f"{source}_rmse"] = b["ratio_rmse"] <= MAX_RATIO
        acceptance[f"{source}_final"] = b["mean_abs_final_m"] <= MAX_FINAL_M
        acceptance[f"{source}_estimates"] = b["min_estimates"] >= MIN_ESTIMATES
    return {"by_altitude": out, "acceptance": acceptance}


def run(out_dir: Path, runs: int | None, seeds: list[int] | None = None) -> dict[str, Any]:
    out_dir, n = output_and_runs(out_dir, NAME, runs, 10)
    chosen = seeds if seeds is not None else list(range(1, n + 1))
    rows = []
    jobs = [(seed, source) for source in ALTITUDE_ERRORS for seed in chosen]
    bar, _ = runs_progress(f"experiment {NAME}", len(jobs))
    with bar:
        for k, (seed, source) in enumerate(jobs):
            rows.append(run_one(seed, source, out_dir / f"{source}-{seed}"))
            bar.update_to(k + 1)
    result: dict[str, Any] = {
        "experiment": NAME,
        "length_m": LENGTH_M,
        "seeds": chosen,
        "altitude_errors": {k: dataclasses.asdict(v) for k, v in ALTITUDE_ERRORS.items()},
        "rows": rows,
    }
    result.update(summary(rows))
    return result


def render(result: dict[str, Any]) -> str:
    lines = [
        f"GPS lost at a reference's first fix, {result['length_m']:.0f} m, as a user runs it "
        "(map build from the track; replay --reference --record)",
        f"{'alt':>5} {'seed':>4} {'profile':>12} {'RMSE / VI':>15} {'final / VI':>17} "
        f"{'2sig':>5} {'est':>5} {'fixes':>5}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['altitude']:>5} {r['seed']:>4} {r['profile']:>12} "
            f"{r['rmse_m']:>6.2f} / {r['rmse_vi_m']:>6.2f} "
            f"{r['final_m']:>+7.2f} / {r['final_vi_m']:>+7.2f} "
            f"{100 * r['coverage_2sigma']:>4.0f}% {r['estimates']:>5} {r['growing_fixes']:>5}"
        )
    for source, b in result["by_altitude"].items():
        lines.append(
            f"{source}: mean RMSE {b['mean_rmse_m']:.2f} / {b['mean_rmse_vi_m']:.2f} m "
            f"({b['ratio_rmse']:.2f}x, target <= {MAX_RATIO}), |final| "
            f"{b['mean_abs_final_m']:.2f} / {b['mean_abs_final_vi_m']:.2f} m "
            f"(target <= {MAX_FINAL_M:g}), 2sig {100 * b['coverage_2sigma']:.0f} %, "
            f"seeds within both targets {b['seeds_within_targets']} of "
            f"{len(result['seeds'])}, fewest estimates {b['min_estimates']}"
        )
    return "\n".join(lines)
