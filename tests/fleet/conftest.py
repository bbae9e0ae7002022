"""Short real drives for the fleet tests: one simulated paper-sim log (seed 3), cut to its
first 2000 and 3000 frames (``a``, ``b``: each a real log with its manifest), the whole
log as ``long`` (about 37,000 frames), and the single ``replay`` of each."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import replay_json, simulate_json

SHORT = {"a": 2000, "b": 3000}


@dataclass(frozen=True)
class FleetDrives:
    folder: Path  # a.log, b.log (+ manifests, the map and route they name)
    long: Path  # the whole seed-3 log, in its own folder
    single: dict[str, dict[str, Any]]  # name -> the `replay --json` of that log


def cut_log(src: Path, dst: Path, frames: int) -> None:
    """The first ``frames`` records of a candump log, with a manifest naming it (and the
    same map and route, copied beside it)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    with src.open() as f:
        lines = [next(f) for _ in range(frames)]
    dst.write_text("".join(lines))
    manifest = json.loads(src.with_name(src.stem + ".manifest.json").read_text())
    for key in ("map", "route", "truth_map"):
        shutil.copy(src.parent / manifest[key], dst.parent / manifest[key])
    manifest.update(log=dst.name, frames=frames)
    dst.with_name(dst.stem + ".manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="session")
def fleet_drives(tmp_path_factory: pytest.TempPathFactory) -> FleetDrives:
    root = tmp_path_factory.mktemp("fleet-drives")
    long = root / "long" / "long.log"
    simulate_json(long, seed=3)
    folder = root / "short"
    for name, frames in SHORT.items():
        cut_log(long, folder / f"{name}.log", frames)
    single = {name: replay_json(folder / f"{name}.log") for name in SHORT}
    single["long"] = replay_json(long)
    return FleetDrives(folder, long, single)


@dataclass(frozen=True)
class FleetRunResult:
    listing: Path  # drives.csv: a, b, long and a corrupt log
    out: Path
    rc: int
    result: dict[str, Any]  # the --json summary
    stderr: str


BAD_LOG_TEXT = "(1780000000.011000) vcan0 110#0B04\nthis is not a frame\n"


def drive_listing(fleet_drives: FleetDrives, folder: Path) -> Path:
    """A CSV list of the three good drives and a corrupt one (``bad``)."""
    folder.mkdir(parents=True, exist_ok=True)
    bad = folder / "bad.log"
    bad.write_text(BAD_LOG_TEXT)
    listing = folder / "drives.csv"
    logs = [fleet_drives.folder / "a.log", fleet_drives.folder / "b.log", fleet_drives.long, bad]
    listing.write_text("log\n" + "".join(f"{p}\n" for p in logs))
    return listing


@pytest.fixture(scope="session")
def local_fleet(
    fleet_drives: FleetDrives, tmp_path_factory: pytest.TempPathFactory
) -> FleetRunResult:
    """``fleet replay drives.csv --out DIR --workers 2 --json`` on a LocalCluster."""
    from tests.conftest import run_cli

    root = tmp_path_factory.mktemp("fleet-local")
    listing = drive_listing(fleet_drives, root)
    out = root / "out"
    run = run_cli(["fleet", "replay", str(listing), "--out", str(out), "--workers", "2", "--json"])
    return FleetRunResult(listing, out, run.rc, run.json(), run.err)
