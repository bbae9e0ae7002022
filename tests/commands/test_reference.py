"""``replay --reference TRACK|bus`` end to end on a simulated drive: a reference file, or
the bus, or a latitude/longitude reference projected onto a map with positions, gives the
same ``ekf`` and ``dead_reckoning`` blocks as the reference unit taken as it comes; the
start at the first valid fix; bad references are exit 2 with one line."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from tests.conftest import SimulatedLog, run_cli
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.io.map_files import load_grade_map, save_grade_map
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.stack.build import StackInputs, load_reference
from vehicle_stack.stack.evaluation import BUS, ReferenceOptions

FRAMES = 5000  # the first 31 s of the seed-7 paper-sim drive


@dataclass(frozen=True)
class Drive:
    log: Path
    map: Path
    route: Path
    t0: float  # the log's first frame (epoch s)
    t: np.ndarray  # the reference unit's frames: log times (epoch s), s, valid
    s: np.ndarray
    base: dict[str, Any]  # the plain replay (the reference unit as it comes)

    def replay(self, *extra: str, map_path: Path | None = None) -> dict[str, Any]:
        run = self.run(*extra, map_path=map_path)
        assert run.rc == 0, run.err
        return run.json()

    def run(self, *extra: str, map_path: Path | None = None):  # type: ignore[no-untyped-def]
        inputs = ["--map", str(map_path or self.map), "--route", str(self.route)]
        return run_cli(["replay", str(self.log), *inputs, "--json", *extra])


@pytest.fixture(scope="module")
def drive(paper_log: SimulatedLog, tmp_path_factory: pytest.TempPathFactory) -> Drive:
    out = tmp_path_factory.mktemp("reference")
    frames = list(read_log(paper_log.log))[:FRAMES]
    log = out / "short.log"
    write_log(log, frames)
    manifest = json.loads(paper_log.log.with_name("x.manifest.json").read_text())
    base = paper_log.log.parent
    codec = Codec(load_profile("vehicle_stack"))
    ref_id = codec.messages["VS_REF_POSITION"].frame_id
    t, s = [], []
    for f in frames:
        if f.arbitration_id == ref_id:
            values = codec.messages["VS_REF_POSITION"].decode(bytes(f.data))
            assert values["REF_VALID"] == 1
            t.append(f.timestamp)
            s.append(values["REF_DISTANCE"])
    partial = Drive(
        log,
        base / manifest["map"],
        base / manifest["route"],
        frames[0].timestamp,
        np.array(t),
        np.array(s),
        {},
    )
    return Drive(**{**partial.__dict__, "base": partial.replay()})


def write_csv(path: Path, header: str, *columns: np.ndarray, blank: int = 0) -> Path:
    lines = [header]
    for k, row in enumerate(zip(*columns, strict=True)):
        cells = [f"{row[0]:.6f}", *(repr(float(x)) for x in row[1:])]
        lines.append(",".join(cells[:1] + [""] * (len(cells) - 1) if k < blank else cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def same_errors(a: dict[str, Any], b: dict[str, Any], rel: float = 0.0) -> None:
    for key in ("ekf", "dead_reckoning"):
        assert a[key].keys() == b[key].keys()
        for k, v in a[key].items():
            assert v == pytest.approx(b[key][k], rel=rel, abs=rel), (key, k)


def test_the_plain_replay_keeps_its_keys_and_adds_n(drive: Drive) -> None:
    assert drive.base["ekf"]["n"] == drive.base["dead_reckoning"]["n"] > 250
    assert set(drive.base["ekf"]) == {
        "rmse_m",
        "final_error_m",
        "max_error_m",
        "within_2sigma",
        "n",
    }
    assert "reference" not in drive.base


def test_bus_and_file_references_give_the_reference_unit_s_errors(
    drive: Drive, tmp_path: Path
) -> None:
    bus = drive.replay("--reference", "bus", "--start-s", "0")
    same_errors(bus, drive.base)
    assert bus["commands_sha256"] == drive.base["commands_sha256"]
    assert bus["reference"]["source"] == "bus" and bus["reference"]["dropped"] == {}
    # the file's times on another clock, 100 s ahead: --reference-offset brings them back
    ref = write_csv(tmp_path / "ref.csv", "t_s,s_m", drive.t + 100.0, drive.s)
    shifted = drive.replay("--reference", str(ref), "--reference-offset", "-100", "--start-s", "0")
    same_errors(shifted, drive.base)
    assert shifted["reference"]["used"] == len(drive.t) and shifted["reference"]["offset_s"] == -100


def test_the_estimator_starts_at_the_first_valid_fix(drive: Drive, tmp_path: Path) -> None:
    ref = write_csv(tmp_path / "ref.csv", "t_s,s_m", drive.t, drive.s, blank=40)
    r = drive.replay("--reference", str(ref))
    info = r["reference"]
    assert info["start"] == "first_fix" and info["dropped"] == {"invalid": 40}
    assert info["start_t_s"] == pytest.approx(drive.t[40] - drive.t0, abs=1e-6)
    assert info["start_s"] == pytest.approx(drive.s[40])
    assert r["ekf"]["n"] == len(drive.t) - 41  # the start fix itself is not evaluated
    assert r["dead_reckoning"]["rmse_m"] < 1.0
    # the GPS lost at that fix: the matcher's window grows from it (grow = "auto"), which a
    # run started at --start-s does not do
    grows = f"window grows from the reference's first fix (s = {drive.s[40]:.1f} m"
    assert any(line.startswith(grows) for line in r["ran"]["lines"]), r["ran"]["lines"]
    at_start_s = drive.replay("--reference", str(ref), "--start-s", "0")
    assert not any("window grows" in line for line in at_start_s["ran"]["lines"])


def test_a_lat_lon_reference_is_projected_onto_the_map_s_s(drive: Drive, tmp_path: Path) -> None:
    gm = load_grade_map(drive.map)
    lat, lon = curving_road(gm.s_m)
    geo_map = tmp_path / "map.csv"
    save_grade_map(geo_map, GradeMap(gm.s_m, gm.altitude_m, gm.grade, lat, lon))
    ref_lat, ref_lon = np.interp(drive.s, gm.s_m, lat), np.interp(drive.s, gm.s_m, lon)
    ref = write_csv(
        tmp_path / "ref.csv",
        "t_s,lat_deg,lon_deg,alt_m",
        drive.t,
        ref_lat,
        ref_lon,
        np.zeros(len(drive.t)),
    )
    r = drive.replay("--reference", str(ref), "--start-s", "0", map_path=geo_map)
    same_errors(r, drive.base, rel=1e-3)
    assert r["reference"]["cross_track_m"]["max"] < 0.01
    assert r["commands_sha256"] == drive.base["commands_sha256"]
    # the bundled map has no positions: one line naming it
    bad = drive.run("--reference", str(ref))
    assert bad.rc == 2 and bad.err.count("\n") == 1
    assert bad.err.startswith(f"vehicle-stack: {drive.map}: no lat_deg,lon_deg columns")


def curving_road(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions along a road near Aarhus whose heading turns 2 degrees every 10 m."""
    lat, lon = [56.1], [10.2]
    for k in range(1, len(s)):
        g = Geodesic.WGS84.Direct(lat[-1], lon[-1], 30.0 + 0.2 * s[k], float(s[k] - s[k - 1]))
        lat.append(g["lat2"])
        lon.append(g["lon2"])
    return np.array(lat), np.array(lon)


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--reference", "bus", "--profile", "hyundai_genesis"], "has no [reference] section"),
        (["--start-s", "5"], "--start-s and --reference-offset go with --reference"),
        (["--reference", "missing.csv"], "missing.csv: file not found"),
    ],
)
def test_bad_reference_options_are_exit_2_before_the_run(
    drive: Drive, args: list[str], problem: str
) -> None:
    run = drive.run(*args)
    assert run.rc == 2 and run.out == ""
    assert run.err.count("\n") == 1 and problem in run.err, run.err


def test_bad_reference_files_are_exit_2_naming_the_file(drive: Drive, tmp_path: Path) -> None:
    back = tmp_path / "back.csv"
    back.write_text("t_s,s_m\n10,0\n9,1\n")
    run = drive.run("--reference", str(back))
    assert run.rc == 2 and f"{back}:3: non-monotonic times" in run.err
    apart = write_csv(tmp_path / "apart.csv", "t_s,s_m", drive.t + 1e5, drive.s)
    run = drive.run("--reference", str(apart))
    assert run.rc == 2 and run.err.count("\n") == 1
    assert f"{apart}: no overlap with the log" in run.err


def test_run_takes_the_reference_options_and_refuses_a_profile_without_one() -> None:
    run = run_cli(
        [
            "run",
            "-i",
            "virtual",
            "-c",
            "vs-ref",
            "--profile",
            "hyundai_genesis",
            "--reference",
            "bus",
        ]
    )
    assert run.rc == 2 and run.err.count("\n") == 1
    assert "--reference bus: profile 'hyundai_genesis'" in run.err


def test_a_gnss_bus_reference_needs_a_map_with_positions(tmp_path: Path) -> None:
    text = (PROFILE_DIR / "vehicle_stack.toml").read_text()
    text = text.replace('"../vehicle_stack.dbc"', f'"{PROFILE_DIR.parent / "vehicle_stack.dbc"}"')
    gnss = 'latitude = "REF_DISTANCE"\nlongitude = "REF_SPEED"\n'
    text = text.replace('distance = "REF_DISTANCE"\nspeed = "REF_SPEED"\n', gnss)
    (tmp_path / "gnss.toml").write_text(text)
    codec = Codec(load_profile(str(tmp_path / "gnss.toml")))
    bus = ReferenceOptions(BUS)
    with pytest.raises(InputError, match=r"^bus: a latitude/longitude reference .* give --map"):
        load_reference(bus, Config(), StackInputs(codec), None)
    plain = GradeMap(np.array([0.0, 5.0]), np.zeros(2), np.zeros(2))
    with pytest.raises(InputError, match=r"^m\.csv: no lat_deg,lon_deg columns"):
        load_reference(bus, Config(), StackInputs(codec, plain), "m.csv")
    placed = GradeMap(
        np.array([0.0, 5.0]), np.zeros(2), np.zeros(2), np.full(2, 56.1), [10.2, 10.2001]
    )
    ref = load_reference(bus, Config(), StackInputs(codec, placed), "m.csv")
    assert ref is not None and ref.projection is not None
    assert load_reference(None, Config(), StackInputs(codec, placed), "m.csv") is None
