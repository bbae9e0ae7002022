"""Regenerate omaha_nds15.csv (grade map of a real 15.9 km drive in Omaha, NE).

Usage (from the repository root)::

    python vehicle_stack/data/roads/make_omaha_nds15.py [SHARED_DATA_DIR]

SHARED_DATA_DIR holds roads/driveplotr/nds_drive15.csv (default: ../shared/data next to the
repository).  See README.md in this folder for the source, license and processing.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPACING_M = 5.0
SMOOTHING_M = 200.0


def main(argv: list[str]) -> int:
    repo = HERE.parents[2]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    from vehicle_stack.io.map_files import save_grade_map
    from vehicle_stack.maps.builder import map_from_track
    from vehicle_stack.maps.grade_map import GradeMap
    from vehicle_stack.maps.tracks import load_track

    shared = Path(argv[1]) if len(argv) > 1 else repo.parent / "shared" / "data"
    lat, lon, alt = load_track(shared / "roads" / "driveplotr" / "nds_drive15.csv")
    # the mean sphere, as the bundled file was built (the WGS84 default makes it 21 m, 0.13 %,
    # longer; regenerating it would change the hilly drive's map: README.md in this folder)
    road, _ = map_from_track(
        lat, lon, alt, spacing_m=SPACING_M, smoothing_m=SMOOTHING_M, distance="sphere"
    )
    out = HERE / "omaha_nds15.csv"
    # the bundled file has no lat_deg/lon_deg columns (map build writes them): kept so
    save_grade_map(out, GradeMap(road.s_m, road.altitude_m, road.grade))
    print(f"{out}: {len(road.s_m)} samples, {road.length_m:.0f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
