"""``vehicle-stack map build TRACK``: a grade map from a GPX or CSV elevation track;
``vehicle-stack map track LOG``: the GNSS track on a log's bus as such a CSV;
``vehicle-stack map assess MAP``: what the map is worth for localization along the route
(the maths: ``estimation/assess.py``; the figure: ``commands/_assess_plot.py``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, nonneg_float, positive_float

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers
    from vehicle_stack.estimation.bound import BoundModel
    from vehicle_stack.maps.grade_map import FloatArray


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("map", help="grade maps")
    msub = p.add_subparsers(dest="map_command", required=True)
    pb = msub.add_parser("build", help="grade map from a GPX or CSV elevation track")
    pb.add_argument("track", metavar="TRACK", help="GPX, or CSV with latitude, longitude, altitude")
    pb.add_argument("--out", required=True, metavar="MAP.csv", help="grade map CSV to write")
    pb.add_argument("--spacing", type=positive_float, default=5.0, help="grid spacing, m")
    pb.add_argument(
        "--smoothing", type=nonneg_float, default=50.0, help="altitude smoothing window, m"
    )
    pb.add_argument(
        "--standstill",
        type=nonneg_float,
        default=5.0,
        help="radius of a standing car's position cloud whose drifting altitudes merge, m",
    )
    pb.add_argument(
        "--held-altitude",
        choices=("auto", "yes", "no"),
        default="auto",
        help="altitude read only where it changes (a receiver holding it); auto: detected",
    )
    add_json(pb)
    pb.set_defaults(func=run)
    pt = msub.add_parser(
        "track",
        help="the GNSS track on a log's bus (the profile's [reference] and "
        "[reference_altitude]) as a CSV t_s,lat_deg,lon_deg,alt_m for map build",
    )
    pt.add_argument("log", metavar="LOG", help="CAN log, or a folder of one drive's log files")
    pt.add_argument("--profile", required=True, help="vehicle profile name or .toml path")
    pt.add_argument("--out", required=True, metavar="TRACK.csv", help="track CSV to write")
    pt.add_argument(
        "--max-accuracy",
        type=positive_float,
        default=10.0,
        help="drop fixes whose horizontal accuracy is over this, m",
    )
    pt.add_argument(
        "--max-altitude-accuracy",
        type=positive_float,
        default=10.0,
        help="drop fixes whose vertical accuracy is over this, m",
    )
    add_json(pt)
    pt.set_defaults(func=run_track)
    pa = msub.add_parser(
        "assess",
        help="the bound on the position's sigma after 0.5-5 km of GPS loss from each 100 m "
        "of the route, the stretches where the map cannot help, the map accuracy it needs",
    )
    pa.add_argument(
        "map",
        metavar="MAP",
        help="grade map CSV, or a route with a grade column (CSV or bundled name: urban-12km)",
    )
    pa.add_argument(
        "--sensors",
        metavar="PROFILE|CONFIG",
        help="vehicle profile name or .toml (rates and resolutions from its DBC), or a "
        "stack config .toml (its profile, and its [estimator] noise and priors); "
        "default: the stack's own bus (profile vehicle_stack) and the default config",
    )
    pa.add_argument(
        "--outage-km",
        type=positive_float,
        default=1.0,
        metavar="K",
        help="the outage the plot shows and the stretches to avoid are judged at, km "
        "(> 0, at most the map's length; default 1)",
    )
    pa.add_argument(
        "--speed-kmh",
        type=positive_float,
        default=50.0,
        help="nominal speed, km/h (a map has none; default 50)",
    )
    pa.add_argument("--out", required=True, metavar="PNG", help="figure to write")
    add_json(pa)
    pa.set_defaults(func=run_assess)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``map build``."""
    import numpy as np

    from vehicle_stack.io.map_files import save_grade_map
    from vehicle_stack.maps.builder import build_map_report

    held = {"auto": None, "yes": True, "no": False}[args.held_altitude]
    gm, report = build_map_report(
        Path(args.track),
        spacing_m=args.spacing,
        smoothing_m=args.smoothing,
        standstill_m=args.standstill,
        held_altitude=held,
    )
    save_grade_map(Path(args.out), gm)
    return {
        "length_m": gm.length_m,
        "points": int(gm.s_m.size),
        "grade_min": float(np.min(gm.grade)),
        "grade_max": float(np.max(gm.grade)),
        "track_points": report.points,
        "invalid_points": report.invalid_points,
        "position_outliers": report.position_outliers,
        "kept_points": report.kept_points,
        "standstills": report.standstills,
        "held_altitude": report.held_altitude,
        "altitude_readings": report.altitude_readings,
        "altitude_outliers": report.altitude_outliers,
        "out": args.out,
    }


def run_track(args: argparse.Namespace) -> dict[str, Any]:
    """``map track``: the fixes kept on the log's clock; the dropped ones counted on stderr."""
    import sys

    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.gnss_track import gnss_track
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.errors import InputError
    from vehicle_stack.io.csvio import write_columns
    from vehicle_stack.io.logs import read_log

    frames = read_log(Path(args.log))
    codec = Codec(load_profile(args.profile))
    track = gnss_track(frames, codec, args.max_accuracy, args.max_altitude_accuracy)
    if track.t_s.size == 0:
        raise InputError(f"{args.log}: no valid GNSS fix ({track.fixes} position frames)")
    write_columns(
        Path(args.out),
        {
            "t_s": track.t_s,
            "lat_deg": track.lat_deg,
            "lon_deg": track.lon_deg,
            "alt_m": track.alt_m,
        },
        {"t_s": ".4f", "lat_deg": ".7f", "lon_deg": ".7f", "alt_m": ".1f"},
    )
    dropped = dict(track.dropped)
    print(
        f"vehicle-stack: map track: {track.t_s.size} of {track.fixes} fixes kept; dropped: "
        + ", ".join(f"{k} {v}" for k, v in dropped.items()),
        file=sys.stderr,
    )
    return {
        "fixes": track.fixes,
        "altitude_frames": track.altitudes,
        "kept": int(track.t_s.size),
        "dropped": dropped,
        "undecodable_frames": track.undecodable,
        "frames": sum(p.frames for p in frames.parts),
        "max_accuracy_m": args.max_accuracy,
        "max_altitude_accuracy_m": args.max_altitude_accuracy,
        "t_first_s": float(track.t_s[0]),
        "t_last_s": float(track.t_s[-1]),
        "out": args.out,
    }


def run_assess(args: argparse.Namespace) -> dict[str, Any] | None:
    """``map assess``: the JSON with ``--json``, else a summary on stdout; the PNG always."""
    import dataclasses
    import time

    from vehicle_stack.commands._assess_plot import plot_assessment
    from vehicle_stack.errors import InputError
    from vehicle_stack.estimation.assess import NO_HELP_RATIO, STRETCH_M, assess_route

    s_m, grade = _grade_profile(args.map)
    length_m = float(s_m[-1] - s_m[0])
    if args.outage_km * 1000.0 > length_m:
        raise InputError(
            f"--outage-km must be at most the map's length ({length_m / 1000.0:.2f} km), "
            f"got {args.outage_km:g}"
        )
    sensors, model = _bound_model(args.sensors)
    t0 = time.perf_counter()
    a = assess_route(s_m, grade, model, args.speed_kmh / 3.6, args.outage_km * 1000.0)
    elapsed = time.perf_counter() - t0
    title = f"{Path(args.map).name}: sensors {sensors['profile']}, {args.speed_kmh:g} km/h"
    plot_assessment(Path(args.out), a, s_m, grade, title)
    avoid = [st for st in a.stretches if st.avoid]
    judged = [st for st in a.stretches if st.ratio_to_vi == st.ratio_to_vi]
    result: dict[str, Any] = {
        "map": args.map,
        "length_m": length_m,
        "speed_kmh": args.speed_kmh,
        "sensors": sensors,
        "priors": dataclasses.asdict(model.priors),
        "map_error": dataclasses.asdict(model.map_error),
        "outage_km": [float(x) / 1000.0 for x in a.lengths_m],
        "chosen_outage_km": a.outage_m / 1000.0,
        "stretch_m": STRETCH_M,
        "no_help_ratio": NO_HELP_RATIO,
        "step_s": a.step_s,
        "sigma_velocity_integration_m": _floats(a.sigma_vi_m),
        "stretches_judged": len(judged),
        "stretches_to_avoid": len(avoid),
        "avoid_ranges_m": _ranges([st.s_m for st in avoid], STRETCH_M),
        "median_sigma_m": _floats(_median([st.sigma_m for st in a.stretches])),
        "median_sigma_exact_map_m": _floats(_median([st.sigma_exact_map_m for st in a.stretches])),
        "stretches": [
            {
                "s_m": st.s_m,
                "grade_mean": st.grade_mean,
                "grade_range": st.grade_range,
                "sigma_m": _floats(st.sigma_m),
                "sigma_exact_map_m": _floats(st.sigma_exact_map_m),
                "ratio_to_vi": _floats([st.ratio_to_vi])[0],
                "avoid": st.avoid,
            }
            for st in a.stretches
        ],
        "compute_s": elapsed,
        "out": args.out,
    }
    if args.json:
        return result
    print(_assessment_text(result))
    return None


def _grade_profile(name: str) -> tuple[FloatArray, FloatArray]:
    """(s_m, grade) of a grade map CSV, or of a route's grade column (a route CSV, or the
    name of a bundled route)."""
    from vehicle_stack.errors import InputError
    from vehicle_stack.io.csvio import MAP_WORDING, read_table
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.plan_inputs import bundled_routes, resolve_route
    from vehicle_stack.io.route_files import load_route

    path = Path(name)
    if not path.exists() and name.replace("_", "-") in bundled_routes():
        path = resolve_route(name)
    table = read_table(path, MAP_WORDING)
    if table.has("v_max_mps") and not table.has("altitude_m"):
        route = load_route(path)
        if route.grade is None:
            raise InputError(f"{path}: a route without a grade column: give its map")
        return route.s_m, route.grade
    gm = load_grade_map(path)
    return gm.s_m, gm.grade


def _bound_model(sensors: str | None) -> tuple[dict[str, Any], BoundModel]:
    """The car as the bound sees it: a profile (name or .toml) with the default config,
    or a config .toml with its profile (``auto``: the stack's own bus). Returns what was
    used (for the JSON) and the BoundModel (estimation/assess.py model_from_config)."""
    import dataclasses

    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.can.sensor_spec import sensor_spec
    from vehicle_stack.config import AUTO_PROFILE, LIVE_PROFILE, Config, load_config
    from vehicle_stack.estimation.assess import model_from_config
    from vehicle_stack.io.tomlconf import read_toml

    config, config_path = Config(), None
    name = sensors or LIVE_PROFILE
    if name.endswith(".toml") and "dbc" not in read_toml(Path(name)):
        config_path = name
        config = load_config(Path(name))
        name = LIVE_PROFILE if config.profile == AUTO_PROFILE else config.profile
    spec = sensor_spec(load_profile(name))
    est = config.estimator
    used = dataclasses.asdict(spec) | {
        "config": config_path,
        "accel_std_mps2": est.initial_accel_std_mps2,
        "wheel_std_mps": est.initial_wheel_std_mps,
    }
    return used, model_from_config(est, spec)


def _floats(values: Any) -> list[float | None]:
    """Floats for the JSON, NaN (past the route's end) as null."""
    return [float(x) if x == x else None for x in values]


def _median(rows: list[Any]) -> Any:
    """The median over stretches of each outage length, NaN-aware (NaN where none)."""
    import warnings

    import numpy as np

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: NaN
        return np.nanmedian(np.asarray(rows, dtype=float), axis=0)


def _ranges(starts: list[float], width: float) -> list[list[float]]:
    """Adjacent stretches joined: [[from, to], ...] in m."""
    out: list[list[float]] = []
    for s in starts:
        if out and abs(out[-1][1] - s) < 1e-6:
            out[-1][1] = s + width
        else:
            out.append([s, s + width])
    return out


def _assessment_text(r: dict[str, Any]) -> str:
    """A few lines for a terminal: what the route shows, where it is to avoid."""

    def fmt(values: list[float | None]) -> str:
        return " / ".join("-" if v is None else f"{v:.1f}" for v in values)

    kms = " / ".join(f"{k:g}" for k in r["outage_km"])
    ranges = ", ".join(f"{a / 1000:.1f}-{b / 1000:.1f} km" for a, b in r["avoid_ranges_m"])
    return "\n".join(
        [
            f"{r['map']}: {r['length_m'] / 1000:.2f} km, sensors {r['sensors']['profile']}, "
            f"{r['speed_kmh']:g} km/h; sigma after {kms} km of GPS loss [m]:",
            f"  median over the route, map error {r['map_error']['grade_std']:g}: "
            f"{fmt(r['median_sigma_m'])}",
            f"  median, exact map: {fmt(r['median_sigma_exact_map_m'])}",
            f"  velocity integration: {fmt(r['sigma_velocity_integration_m'])}",
            f"  to avoid at {r['chosen_outage_km']:g} km (sigma >= {r['no_help_ratio']:g}x "
            f"velocity integration's): {r['stretches_to_avoid']} of {r['stretches_judged']} "
            f"stretches{': ' + ranges if ranges else ''}",
            f"figure: {r['out']}",
        ]
    )
