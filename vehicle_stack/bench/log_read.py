"""Benchmark: reading CAN logs, the stack's fast readers (io/readers/) against python-can's.

For each format a fast reader takes (candump ``-L`` text, ASC, BLF): frames per second of
``read_log`` (what replay consumes: the fast reader behind the stack's error handling)
against python-can's own reader (``can.LogReader``) on the same files, best of the
repeats each (the machine is shared), the two interleaved. Files: the bundled drives and
the real Genesis candump log (../shared/data, when it is there), each written by
python-can's writers in the formats it is not in. The frames are checked identical once.

Usage: ``python -m vehicle_stack.bench.log_read [--quick]``.
"""

from __future__ import annotations

import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import can

from vehicle_stack.bench import benchlib
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.io.readers import frame_fields

GENESIS = benchlib.SHARED_DATA / "canlogs-eldominio" / "genesis" / "autologgenesis.log"
FORMATS = {".log": "candump -L", ".asc": "ASC", ".blf": "BLF"}


def best_s(fn: Callable[[], Iterable[can.Message]], repeats: int) -> float:
    """The shortest of ``repeats`` full reads (frames consumed, none kept)."""
    out = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        deque(fn(), maxlen=0)
        out = min(out, time.perf_counter() - t0)
    return out


def measure(path: Path, repeats: int) -> dict[str, Any]:
    keys = [frame_fields(f) for f in read_log(path)]
    identical = keys == [frame_fields(f) for f in can.LogReader(str(path))]
    frames = len(keys)
    del keys  # not kept through the timing (the collector would walk them)
    fast = slow = float("inf")
    for _ in range(repeats):  # interleaved: the same machine load for both
        fast = min(fast, best_s(lambda: read_log(path), 1))
        slow = min(slow, best_s(lambda: can.LogReader(str(path)), 1))
    return {
        "file": path.name,
        "frames": frames,
        "identical": identical,
        "fast_s": fast,
        "python_can_s": slow,
        "fast_frames_per_s": frames / fast,
        "python_can_frames_per_s": frames / slow,
    }


def logs(tmp: Path, quick: bool) -> dict[str, list[Path]]:
    """The files of each format: each source log as it is and written in the others."""
    sources = [benchlib.PAPER_SIM, benchlib.HILLY]
    if not quick and GENESIS.is_file():
        sources.append(GENESIS)
    out: dict[str, list[Path]] = {suffix: [] for suffix in FORMATS}
    for src in sources:
        frames = list(read_log(src))
        for suffix in FORMATS:
            if src.suffix == suffix:
                out[suffix].append(src)
            else:
                path = tmp / f"{src.stem}{suffix}"
                write_log(path, frames)
                out[suffix].append(path)
    return out


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    repeats = 2 if args.quick else 5
    result: dict[str, Any] = {"figure": "log_read", "repeats": repeats, "formats": {}}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for suffix, paths in logs(Path(tmp), args.quick).items():
            runs = [measure(p, repeats) for p in paths]
            frames = sum(r["frames"] for r in runs)
            fast = frames / sum(r["fast_s"] for r in runs)
            slow = frames / sum(r["python_can_s"] for r in runs)
            identical = all(r["identical"] for r in runs)
            result["formats"][suffix] = {"files": runs, "frames_per_s": fast, "baseline": slow}
            per_file = ", ".join(
                f"{r['file']} {r['fast_frames_per_s'] / 1e3:.0f} k vs "
                f"{r['python_can_frames_per_s'] / 1e3:.0f} k"
                for r in runs
            )
            rows.append(
                benchlib.row(
                    f"log read ({FORMATS[suffix]}), frames/s",
                    fast,
                    "frames/s",
                    "python-can's reader",
                    slow,
                    ">= 1 M frames/s, identical frames",
                    fast >= 1e6 and identical,
                    True,
                    f"read_log, best of {repeats}; {frames} frames"
                    f"{'' if identical else ', NOT identical'}: {per_file}",
                )
            )
    result["rows"] = rows
    benchlib.emit(result)


if __name__ == "__main__":
    main()
