"""Regenerate urban_12km.csv: a real urban traffic-speed profile on the real Omaha road grade.

Usage (from the repository root)::

    python vehicle_stack/data/routes/make_urban_12km.py [SHARED_DATA_DIR]

SHARED_DATA_DIR holds roads/rsk-twizy/T2_03_30_2021.csv (RSK Twizy EV dataset, CC-BY-4.0;
default: ../shared/data next to the repository). The grade comes from the bundled
``roads/omaha_nds15.csv``. See README.md in this folder for the source, license and
processing.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DRIVE = "T2_03_30_2021.csv"
LENGTH_M = 12000.0
SPACING_M = 10.0  # route samples
SEGMENT_M = 100.0  # traffic-flow segments
STANDING_KMH = 1.0  # below this the car stands
MERGE_M = 30.0  # standstills closer than this to the previous one are one stop (queue creep)
END_MARGIN_M = 50.0  # no stop this close to the origin or the destination


def read_drive(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Speed (m/s) and posted limit (m/s) of every 1 Hz row."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    v = np.array([float(r["Speed"]) for r in rows]) / 3.6
    limit = np.array([float(r["SpeedLimit"]) for r in rows]) / 3.6
    return v, limit


def build(
    v: np.ndarray, limit: np.ndarray, length_m: float = LENGTH_M, scale: float = 1.0
) -> dict[str, np.ndarray]:
    """Route columns s_m, v_max_mps, v_min_mps (grade added by the caller) of the first
    ``length_m`` of a drive of 1 Hz speeds (m/s); ``scale`` multiplies the integrated
    distance (an odometer correction onto a map's length)."""
    s = scale * np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))))  # 1 s rows
    standing = v < STANDING_KMH / 3.6
    # stops: each standstill that follows motion, queue creeping merged into one stop
    first = np.flatnonzero(standing[1:] & ~standing[:-1]) + 1
    stops: list[float] = []
    for x in s[first]:
        if stops and x - stops[-1] < MERGE_M:
            stops[-1] = float(x)
        else:
            stops.append(float(x))
    inside = [x for x in stops if END_MARGIN_M < x < length_m - END_MARGIN_M]
    # traffic-flow speed of each 100 m segment: its length over the time spent moving in it
    moving_time = np.concatenate(([0.0], np.cumsum(~standing[1:])))
    edges = np.arange(0.0, length_m + SEGMENT_M / 2, SEGMENT_M)
    t_edges = np.interp(edges, s, moving_time)
    flow = np.diff(edges) / np.diff(t_edges)
    grid = np.arange(0.0, length_m + SPACING_M / 2, SPACING_M)
    seg = np.minimum((grid // SEGMENT_M).astype(int), flow.size - 1)
    v_max = np.minimum(flow[seg], np.interp(grid, s, limit))
    for x in inside:
        v_max[round(x / SPACING_M)] = 0.0
    v_max[-1] = 0.0
    return {"s_m": grid, "v_max_mps": v_max, "v_min_mps": 0.5 * v_max, "stops": np.array(inside)}


def main(argv: list[str]) -> int:
    repo = HERE.parents[2]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import save_route
    from vehicle_stack.planning.route import Route

    shared = Path(argv[1]) if len(argv) > 1 else repo.parent / "shared" / "data"
    v, limit = read_drive(shared / "roads" / "rsk-twizy" / DRIVE)
    cols = build(v, limit)
    road = load_grade_map(HERE.parent / "roads" / "omaha_nds15.csv")
    grade = np.asarray(road.grade_at(cols["s_m"]), dtype=float)
    route = Route(cols["s_m"], cols["v_max_mps"], cols["v_min_mps"], grade)
    out = HERE / "urban_12km.csv"
    save_route(out, route)
    moving = route.v_max_mps[route.v_max_mps > 0] * 3.6
    print(
        f"{out}: {route.s_m.size} samples, {route.length_m:.0f} m, "
        f"{cols['stops'].size} stops, v_max {moving.min():.1f}-{moving.max():.1f} km/h"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
