"""A real logger end to end: the CANedge drives of ../shared/data/canedge-css (MF4, MIT; read
in place, copied only into tmp): a drive's files replay as one log with every frame
counted, ``map track`` gives the bus GNSS as a CSV that ``map build`` takes, and the
replay evaluates against the logger's GNSS (``--reference bus``)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import can
import pytest

from vehicle_stack.cli import main

ROOT = Path(__file__).resolve().parents[2]
DRIVE = ROOT / ".." / "shared" / "data" / "canedge-css" / "LOG_datastore" / "3BA199E2" / "00000164"
pytestmark = pytest.mark.skipif(
    not DRIVE.is_dir(), reason=f"CANedge drives not found at {DRIVE} (MIT data, read in place)"
)
LAST_TWO = ("00000004-60FEB585.MF4", "00000005-60FEB5A8.MF4")  # 10 min + 45 s of drive 1


def cli_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The last two files of drive 1, as a folder of their own (its 10-minute boundary)."""
    out = tmp_path_factory.mktemp("canedge") / "00000164-end"
    out.mkdir()
    for name in LAST_TWO:
        shutil.copy(DRIVE / name, out / name)
    return out


@pytest.fixture(scope="module")
def reader_counts() -> dict[str, tuple[int, float, float]]:
    """python-can's MF4Reader on each file alone: frames, first and last timestamps."""
    out = {}
    for name in LAST_TWO:
        stamps = [m.timestamp for m in can.MF4Reader(str(DRIVE / name))]
        out[name] = (len(stamps), stamps[0], stamps[-1])
    return out


@pytest.fixture(scope="module")
def grade_map(folder: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``map track`` then ``map build`` of the folder's own GNSS."""
    tmp = tmp_path_factory.mktemp("canedge-map")
    track, gmap = tmp / "track.csv", tmp / "map.csv"
    args = ["map", "track", str(folder), "--profile", "canedge_obd", "--out", str(track)]
    assert main([*args, "--json"]) == 0
    assert main(["map", "build", str(track), "--out", str(gmap)]) == 0
    return gmap, {"track": track}


def test_map_track_writes_the_valid_fixes_on_the_logs_clock(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], reader_counts: dict
) -> None:
    out = tmp_path / "track.csv"
    r = cli_json(capsys, "map", "track", str(folder), "--profile", "canedge_obd", "--out", str(out))
    assert r["frames"] == sum(n for n, _, _ in reader_counts.values())
    assert r["fixes"] == r["kept"] + sum(r["dropped"].values())
    assert r["kept"] > 500  # about 1 Hz over 10.7 min
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["t_s", "lat_deg", "lon_deg", "alt_m"]
    assert len(rows) == r["kept"]
    first_t = min(t0 for _, t0, _ in reader_counts.values())
    t = [float(row["t_s"]) for row in rows]
    assert first_t <= t[0] and t == sorted(t)
    alt = [float(row["alt_m"]) for row in rows]
    assert min(alt) > 0 and max(alt) < 300  # no -5400 m marker left (roads at 43-212 m)
    lat = [float(row["lat_deg"]) for row in rows]
    assert all(55.8 < x < 56.2 for x in lat)  # south-west of Aarhus


def test_the_drive_replays_with_every_frame_counted(
    folder: Path,
    grade_map: tuple[Path, dict],
    reader_counts: dict,
    capsys: pytest.CaptureFixture[str],
) -> None:
    gmap, _ = grade_map
    r = cli_json(
        capsys, "replay", str(folder), "--profile", "canedge_obd", "--map", str(gmap),
        "--reference", "bus",
    )  # fmt: skip
    n = sum(c for c, _, _ in reader_counts.values())
    assert r["frames"] == n
    assert r["frames_used"] + sum(r["frames_rejected"].values()) == n
    # the logger's other traffic (an extended-id OBD frame, the GNSS messages no role
    # reads) is unknown to the profile, never an error; a negative OBD response is invalid
    assert set(r["frames_rejected"]) <= {"unknown_id", "signal_invalid"}
    assert r["timestamp_gaps"] == 0  # continuous across the 10-minute boundary
    (_, a_first, a_last), (_, b_first, b_last) = (reader_counts[name] for name in LAST_TWO)
    assert 0 < b_first - a_last < 0.05
    assert r["duration_s"] == pytest.approx(b_last - a_first)
    ref = r["reference"]
    assert ref["source"] == "bus" and ref["used"] > 500
    for block in ("ekf", "dead_reckoning"):
        assert r[block]["n"] > 500 and r[block]["rmse_m"] > 0


def test_a_speed_that_cannot_resolve_the_grade_gives_velocity_integration_with_its_sigma(
    folder: Path, grade_map: tuple[Path, dict], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """OBD-II speed at 2 Hz in 1 km/h steps: by default the map's grade is not used (the
    line says why), the estimate is velocity integration and its 2-sigma band holds; with
    ``grade_fixes = "on"`` the grade-profile fixes run, as they did before."""
    gmap, _ = grade_map
    args = ["replay", str(folder), "--profile", "canedge_obd", "--map", str(gmap)]
    r = cli_json(capsys, *args, "--reference", "bus")
    assert any(
        line.startswith("grade map not used: wheel speed OBD2_ECU_RESPONSE at 2 Hz")
        for line in r["ran"]["lines"]
    )
    assert r["estimation"]["updates"].get("position_fix", 0) == 0
    assert r["ekf"]["rmse_m"] == pytest.approx(r["dead_reckoning"]["rmse_m"], rel=1e-6)
    assert r["ekf"]["within_2sigma"] >= 0.9
    on = tmp_path / "on.toml"
    on.write_text('[estimator]\ngrade_fixes = "on"\n')
    r_on = cli_json(capsys, *args, "--reference", "bus", "--config", str(on))
    assert not any(line.startswith("grade map not used") for line in r_on["ran"]["lines"])
    assert r_on["estimation"]["updates"].get("position_fix", 0) > 0
