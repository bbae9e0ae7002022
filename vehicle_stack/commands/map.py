"""``vehicle-stack map build TRACK``: a grade map from a GPX or CSV elevation track;
``vehicle-stack map track LOG``: the GNSS track on a log's bus as such a CSV."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, nonneg_float, positive_float

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers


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
