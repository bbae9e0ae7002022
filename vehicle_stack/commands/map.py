"""``vehicle-stack map build TRACK``: a grade map from a GPX or CSV elevation track (``map``
has this one subcommand)."""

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
