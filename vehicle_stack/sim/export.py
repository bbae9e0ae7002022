"""``vehicle-stack simulate``: a scenario to a CAN log with its manifest, map and route."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vehicle_stack import __version__
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.io.logs import log_stem, write_log
from vehicle_stack.io.map_files import save_grade_map
from vehicle_stack.io.route_files import save_route
from vehicle_stack.sim.run import Truth, drive, sensor_frames
from vehicle_stack.sim.scenarios import Scenario, build_scenario


def sidecar(out: Path, kind: str) -> Path:
    """``drive.blf`` -> ``drive.KIND`` beside it."""
    stem = log_stem(out)
    return stem.with_name(f"{stem.name}.{kind}")


def simulate_to_log(scenario_name: str, seed: int, out: Path) -> dict[str, Any]:
    """Drive the scenario, write the log (format from the extension) and its side files."""
    from vehicle_stack.io.progress import Progress

    scenario = build_scenario(scenario_name, seed)
    with Progress("simulate", unit="m" if scenario.route is not None else "s") as bar:
        truth = drive(scenario, bar.update_to)
        bar.phase("sensor frames and the log")
    frames = sensor_frames(scenario, truth, Codec(load_profile("vehicle_stack")))
    out.parent.mkdir(parents=True, exist_ok=True)
    n = write_log(out, frames)
    files = write_side_files(scenario, out)
    return write_manifest(
        scenario,
        seed,
        out,
        files,
        n,
        float(frames[-1].timestamp - frames[0].timestamp),
        float(truth.s[-1] - truth.s[0]),
        sensors=_jsonable(scenario.sensors.__dict__),
        **_starts(scenario),
    )


def _starts(scenario: Scenario) -> dict[str, float]:
    """Where the drive starts and (outage family) where the GPS is lost, for a replay's
    ``[estimator] s0_m`` when the drive does not start at the map's start."""
    keys = {"start_m": scenario.start_m, "outage_start_m": scenario.outage_start_m}
    return {k: v for k, v in keys.items() if v is not None}


def write_manifest(
    scenario: Scenario,
    seed: int,
    out: Path,
    files: dict[str, str],
    frames: int,
    duration_s: float,
    distance_m: float,
    **extra: Any,
) -> dict[str, Any]:
    """``NAME.manifest.json`` beside the log (what a replay takes its map, route and
    profile from); returns the ``simulate`` JSON keys."""
    manifest = {
        "scenario": scenario.name,
        "seed": seed,
        "profile": "vehicle_stack",
        "log": out.name,
        **files,
        "frames": frames,
        "duration_s": duration_s,
        "distance_m": distance_m,
        "start_time": scenario.start_time,
        "notes": scenario.notes,
        **extra,
        "vehicle_stack_version": __version__,
    }
    manifest_file = sidecar(out, "manifest.json")
    manifest_file.write_text(json.dumps(manifest, indent=2) + "\n")
    return {
        "frames": frames,
        "duration_s": duration_s,
        "distance_m": distance_m,
        "out": str(out),
        "manifest": str(manifest_file),
        "scenario": scenario.name,
        "seed": seed,
    }


def write_side_files(scenario: Scenario, out: Path) -> dict[str, str]:
    """The prior map (what the stack gets), the true road, and the route beside the log."""
    files: dict[str, str] = {}
    prior = sidecar(out, "map.csv")
    save_grade_map(prior, scenario.prior_map)
    files["map"] = prior.name
    truth_map = sidecar(out, "truth_map.csv")
    save_grade_map(truth_map, scenario.road)
    files["truth_map"] = truth_map.name
    if scenario.route is not None:
        route = sidecar(out, "route.csv")
        save_route(route, scenario.route)
        files["route"] = route.name
    return files


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


__all__ = ["Truth", "simulate_to_log"]
