"""Bad files the stack may be given, beyond those of tests/bad_input/ (empty log,
binary junk named .asc, garbage .log, a bad line inside a log with --skip-bad reading on,
map CSV with NaN or decreasing s, config and profile with unknown keys or wrong types: the
README's "Faults tried" table names those tests).

Each gives exit code 2 and one stderr line naming the file and the place, no traceback;
``--skip-bad`` reads past a bad record where the format allows it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.bad_input.helpers import (  # the helpers, not the tests
    _info_logs,  # noqa: F401  (autouse fixture: the CLI's INFO logs are part of stderr)
    assert_one_line_naming,
    stderr_lines,
    with_sidecars,
)
from tests.conftest import REPLAY_DIR, REPO
from vehicle_stack.cli import main
from vehicle_stack.io.map_files import load_grade_map

HILLY_BLF = REPLAY_DIR / "hilly-drive.blf"


def replay(capsys, *args: str) -> dict:
    assert main(["replay", *args, "--json"]) == 0
    out: dict = json.loads(capsys.readouterr().out)
    return out


def test_truncated_blf(tmp_path: Path, capsys, caplog) -> None:
    """The bundled BLF cut at 300 kB (inside a compressed container): the record where it
    ends is named; --skip-bad keeps every frame before it."""
    log = with_sidecars(tmp_path, "cut.blf", "hilly-drive")
    log.write_bytes(HILLY_BLF.read_bytes()[:300_000])
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log), "record", "truncated")
    record = int(lines[0].split("record ")[1].split(":")[0].split()[0])
    r = replay(capsys, str(log), "--skip-bad")
    assert r["frames"] == r["frames_used"] == record - 1 > 20_000
    assert r["records_skipped"] == 1


SAVVYCAN_CSV = (
    "Time Stamp,ID,Extended,Dir,Bus,LEN,D1,D2,D3,D4,D5,D6,D7,D8\n"
    "166064000,00000100,false,Rx,0,8,01,02,03,04,05,06,07,08\n"
)


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("savvy.csv", SAVVYCAN_CSV, ("record 1", "line 2")),  # SavvyCAN's GVRET CSV
        ("header.csv", "timestamp,arbitration_id,extended,remote,error,dlc,data\n", ("no frames",)),
    ],
    ids=["savvycan-csv", "csv-header-only"],
)
def test_another_tools_csv(tmp_path: Path, capsys, caplog, name, text, words) -> None:
    log = with_sidecars(tmp_path, name)
    log.write_text(text)
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log), *words)


GPX = """<?xml version="1.0"?>
<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>
{points}
</trkseg></trk></gpx>
"""


def gpx(tmp_path: Path, name: str, times: list[str] | None, ele: bool = True) -> Path:
    rows = []
    for i in range(40):
        e = f"<ele>{300 + 0.5 * i}</ele>" if ele else ""
        t = f"<time>{times[i % len(times)]}</time>" if times else ""
        rows.append(f'<trkpt lat="{41.25 + i * 1e-4:.6f}" lon="-96.0">{e}{t}</trkpt>')
    path = tmp_path / name
    path.write_text(GPX.format(points="\n".join(rows)))
    return path


def test_gpx_with_broken_timestamps_builds_the_same_map(tmp_path: Path, capsys) -> None:
    """A grade map needs positions and elevations, not times: broken or backwards <time>
    values are not read, and the map equals the one of the same track without them."""
    broken = gpx(tmp_path, "broken.gpx", ["2020-01-01T00:00:00Z", "not-a-time", "1999-13-45"])
    plain = gpx(tmp_path, "plain.gpx", None)
    maps = []
    for track in (broken, plain):
        out = tmp_path / f"{track.stem}.csv"
        assert main(["map", "build", str(track), "--out", str(out), "--json"]) == 0
        capsys.readouterr()
        maps.append(load_grade_map(out))
    assert maps[0].s_m.tolist() == maps[1].s_m.tolist()
    assert maps[0].grade.tolist() == maps[1].grade.tolist()


@pytest.mark.parametrize(
    ("build", "words"),
    [
        (lambda p: gpx(p, "noele.gpx", None, ele=False), ("no track point has an elevation",)),
        (lambda p: _write(p / "cut.gpx", GPX.format(points="<trkpt lat=")[:-30]), (":3:",)),
        (lambda p: _write(p / "lat.gpx", GPX.format(points='<trkpt lon="1"/>')), ("trkpt #1",)),
    ],
    ids=["no-elevation", "cut-xml", "no-lat"],
)
def test_bad_gpx(tmp_path: Path, capsys, caplog, build, words) -> None:
    track = build(tmp_path)
    assert main(["map", "build", str(track), "--out", str(tmp_path / "m.csv"), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(track), *words)
    assert not (tmp_path / "m.csv").exists()


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def profile_on(tmp_path: Path, dbc: Path, old: str = "", new: str = "") -> Path:
    text = (REPO / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    text = text.replace('"../vehicle_stack.dbc"', json.dumps(str(dbc)))
    assert old in text
    path = tmp_path / "car.toml"
    path.write_text(text.replace(old, new) if old else text)
    return path


def test_dbc_with_a_syntax_error(tmp_path: Path, capsys, caplog) -> None:
    """The profile's DBC has a signal line cut short: the DBC file and its line are named
    (the loader's repairs of known opendbc quirks do not hide it)."""
    src = (REPO / "dbc" / "vehicle_stack.dbc").read_text().splitlines()
    k = next(i for i, line in enumerate(src) if "SG_ WHEEL_SPEED_FR" in line)
    src[k] = src[k].replace("[0|81.91]", "[0|81.91")
    dbc = _write(tmp_path / "broken.dbc", "\n".join(src) + "\n")
    profile = profile_on(tmp_path, dbc)
    paper = REPLAY_DIR / "paper-sim.log"
    assert main(["replay", str(paper), "--profile", str(profile), "--json"]) == 2
    lines = [ln for ln in stderr_lines(capsys, caplog) if not ln.startswith("INFO")]
    assert_one_line_naming(lines, str(dbc), f"line {k + 1}")


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("scale = 1.0  # decoded value -> m/s\n", 'scale = "fast"\n', ("wheel_speeds.scale",)),
        ('checksum_scheme = "vs_crc8"', "checksum_scheme = 8", ("checksum_scheme",)),
        ('dbc = ["../vehicle_stack.dbc"]', 'dbc = "x.dbc"', ("dbc",)),
    ],
    ids=["scale-string", "scheme-int", "dbc-not-a-list"],
)
def test_profile_with_wrong_types(tmp_path: Path, capsys, caplog, old, new, words) -> None:
    text = (REPO / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    assert old in text
    path = _write(tmp_path / "car.toml", text.replace(old, new, 1))
    paper = REPLAY_DIR / "paper-sim.log"
    assert main(["replay", str(paper), "--profile", str(path), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(path), *words)
