"""Regenerate rfs_path{1,2,3}.csv (real 10 Hz speed/acceleration cycles of a Hyundai Genesis).

Usage (from the repository root)::

    python vehicle_stack/data/cycles/make_rfs_cycles.py [SHARED_DATA_DIR]

SHARED_DATA_DIR holds genesis-rfs/rfs_path*.csv (default: ../shared/data next to the
repository).  See README.md in this folder for the source, license and processing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.signal import resample_poly

HERE = Path(__file__).resolve().parent
FS_IN_HZ = 100.0
FACTOR = 10  # 100 Hz -> 10 Hz


def convert(src: Path, dst: Path) -> int:
    data = np.genfromtxt(src, delimiter=",", names=True)
    t = data["unix_time_s"] - data["unix_time_s"][0]
    # The log's time stamps jitter around 10 ms: resample on an exact 100 Hz grid first.
    n = int(np.floor(t[-1] * FS_IN_HZ + 1e-6)) + 1
    t_u = np.arange(n) / FS_IN_HZ
    v_u = np.interp(t_u, t, data["v_mps"])
    a_u = np.interp(t_u, t, data["a_long_mps2"])
    # Zero-phase FIR anti-aliasing (Kaiser window, unit DC gain) and keep every 10th sample;
    # the ends are extended linearly.  (scipy.signal.decimate's default Chebyshev filter has
    # a DC gain of 0.989 after filtfilt, which would shorten the distance driven by 1.1 %.)
    v = np.maximum(resample_poly(v_u, 1, FACTOR, padtype="line"), 0.0)
    a = resample_poly(a_u, 1, FACTOR, padtype="line")
    t_out = t_u[::FACTOR][: len(v)]
    np.savetxt(
        dst,
        np.column_stack((t_out, v, a)),
        fmt="%.4f",
        delimiter=",",
        header="t_s,v_mps,a_mps2",
        comments="",
    )
    return len(t_out)


def main(argv: list[str]) -> int:
    shared = Path(argv[1]) if len(argv) > 1 else HERE.parents[3] / "shared" / "data"
    for k in (1, 2, 3):
        dst = HERE / f"rfs_path{k}.csv"
        rows = convert(shared / "genesis-rfs" / f"rfs_path{k}.csv", dst)
        print(f"{dst}: {rows} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
