"""Regenerate rabat_ring_14km.csv and omaha_15km.csv: two more real routes for the planner.

Usage (from the repository root)::

    python vehicle_stack/data/routes/make_real_routes.py [SHARED_DATA_DIR]

SHARED_DATA_DIR (default: ../shared/data next to the repository) holds
roads/rsk-twizy/T3_04_22_2021_1.csv (RSK Twizy EV dataset, CC-BY-4.0) and
roads/driveplotr/nds_drive15.csv (DrivePlotR, MIT). Each route is one real drive's traffic
speeds and stops (the processing of ``make_urban_12km.build``) on that same drive's road
grade; see README.md in this folder.
"""

from __future__ import annotations

import csv
import math
import sys
from datetime import datetime
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RING_DRIVE = "T3_04_22_2021_1.csv"
OMAHA_DRIVE = "nds_drive15.csv"
SMOOTHING_M = 200.0  # the grade smoothing of the bundled Omaha road
ROUND_M = 100.0  # route lengths are whole traffic-flow segments


def _omaha_speed(path: Path) -> np.ndarray:
    """DrivePlotR drive 15's speed (m/s) on a 1 s grid, linear across its GPS dropout (74 s
    without rows near km 7); the drive has no posted limit."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([datetime.fromisoformat(r["time_utc"]).timestamp() for r in rows])
    v = np.array([float(r["speed_kmh"]) for r in rows]) / 3.6
    return np.interp(np.arange(t[0], t[-1] + 0.5, 1.0), t, v)


def main(argv: list[str]) -> int:
    repo = HERE.parents[2]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    from vehicle_stack.data.routes.make_urban_12km import build, read_drive
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import save_route
    from vehicle_stack.maps.builder import map_from_track
    from vehicle_stack.maps.tracks import load_track
    from vehicle_stack.planning.route import Route

    shared = Path(argv[1]) if len(argv) > 1 else repo.parent / "shared" / "data"
    ring = shared / "roads" / "rsk-twizy" / RING_DRIVE
    road_ring, _ = map_from_track(*load_track(ring), spacing_m=5.0, smoothing_m=SMOOTHING_M)
    v_ring, limit_ring = read_drive(ring)
    v_omaha = _omaha_speed(shared / "roads" / "driveplotr" / OMAHA_DRIVE)
    road_omaha = load_grade_map(HERE.parent / "roads" / "omaha_nds15.csv")
    for name, v, limit, road in (
        ("rabat_ring_14km.csv", v_ring, limit_ring, road_ring),
        ("omaha_15km.csv", v_omaha, np.full_like(v_omaha, np.inf), road_omaha),
    ):
        driven = float(np.sum(0.5 * (v[1:] + v[:-1])))
        length = math.floor(road.length_m / ROUND_M) * ROUND_M
        cols = build(v, limit, length, road.length_m / driven)
        grade = np.asarray(road.grade_at(cols["s_m"]), dtype=float)
        route = Route(cols["s_m"], cols["v_max_mps"], cols["v_min_mps"], grade)
        out = HERE / name
        save_route(out, route)
        moving = route.v_max_mps[route.v_max_mps > 0] * 3.6
        print(
            f"{out}: {route.s_m.size} samples, {route.length_m:.0f} m, "
            f"{cols['stops'].size} stops, v_max {moving.min():.1f}-{moving.max():.1f} km/h, "
            f"distance scale {road.length_m / driven:.4f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
