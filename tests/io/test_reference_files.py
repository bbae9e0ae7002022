"""Position reference files (``io/reference_files.py``): GPX with times, CSV with t_s and
s_m or lat_deg,lon_deg; every bad file one line naming it and the problem."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import pytest

from vehicle_stack.errors import InputError
from vehicle_stack.io.reference_files import load_reference_track

GPX = """<?xml version="1.0" encoding="UTF-8"?>
<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">
<trk><trkseg>
{points}
</trkseg></trk></gpx>
"""


def gpx(tmp_path: Path, *points: tuple[float, float, str | None]) -> Path:
    rows = []
    for lat, lon, time in points:
        t = f"<time>{time}</time>" if time else ""
        rows.append(f'<trkpt lat="{lat}" lon="{lon}"><ele>10</ele>{t}</trkpt>')
    path = tmp_path / "ref.gpx"
    path.write_text(GPX.format(points="\n".join(rows)))
    return path


def csv(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ref.csv"
    path.write_text(text)
    return path


def test_csv_with_lat_lon_and_altitude_the_judge_s_format(tmp_path: Path) -> None:
    track = load_reference_track(
        csv(
            tmp_path,
            "t_s,lat_deg,lon_deg,alt_m\n1627274594.5,56.1,10.2,151.8\n"
            "1627274595.5,,,\n1627274596.5,56.1001,10.2002,150\n",
        )
    )
    assert track.positions and track.s_m is None
    assert track.t_s.tolist() == [1627274594.5, 1627274595.5, 1627274596.5]
    assert track.lat_deg is not None and track.lon_deg is not None
    assert track.lat_deg[0] == 56.1 and math.isnan(track.lat_deg[1])  # a fix without position
    assert track.lon_deg[2] == 10.2002


def test_csv_with_s(tmp_path: Path) -> None:
    track = load_reference_track(csv(tmp_path, "# a comment\nT_S,S_M\n0.5,1.0\n0.5,1.5\n2,\n"))
    assert not track.positions
    assert track.s_m is not None and track.s_m[:2].tolist() == [1.0, 1.5]
    assert math.isnan(track.s_m[2])  # equal times pass: monotonic, not strictly


def test_gpx_times_with_zones_are_epoch_seconds_and_untimed_points_are_counted(
    tmp_path: Path,
) -> None:
    track = load_reference_track(
        gpx(
            tmp_path,
            (56.1, 10.2, "2021-07-26T04:45:00Z"),
            (56.2, 10.3, None),
            (56.3, 10.4, "2021-07-26T06:45:01+02:00"),
        )
    )
    epoch = dt.datetime(2021, 7, 26, 4, 45, tzinfo=dt.UTC).timestamp()
    assert track.t_s.tolist() == [epoch, epoch + 1.0]
    assert track.lat_deg is not None and track.lat_deg.tolist() == [56.1, 56.3]
    assert track.untimed == 1


@pytest.mark.parametrize(
    ("kind", "text", "problem"),
    [
        ("csv", "lat_deg,lon_deg\n56,10\n", "no times (no t_s column"),
        ("csv", "t_s,s_m\n", "no data rows"),
        ("csv", "t_s,s_m\n1,0\n3,1\n2,2\n", "ref.csv:4: non-monotonic times (t_s 2.0 after 3.0)"),
        ("csv", "t_s,alt_m\n1,0\n", "no position: a reference needs s_m or lat_deg,lon_deg"),
        ("csv", "t_s,s_m\n1,0\n,1\n", "empty value in column 't_s'"),
        ("gpx", "", "no times (no point has a <time>)"),
        ("gpx-empty", "", "no track points"),
    ],
)
def test_bad_files_are_one_line_naming_the_file(
    tmp_path: Path, kind: str, text: str, problem: str
) -> None:
    if kind == "csv":
        path = csv(tmp_path, text)
    elif kind == "gpx":
        path = gpx(tmp_path, (56.1, 10.2, None), (56.2, 10.3, None))
    else:
        path = gpx(tmp_path)
    with pytest.raises(InputError) as exc:
        load_reference_track(path)
    message = str(exc.value)
    assert message.startswith(str(path)) and problem in message, message
    assert "\n" not in message


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"ref\.csv: file not found"):
        load_reference_track(tmp_path / "ref.csv")


def test_gpx_times_going_back_are_an_error(tmp_path: Path) -> None:
    path = gpx(tmp_path, (56.1, 10.2, "2021-07-26T04:45:01Z"), (56.2, 10.3, "2021-07-26T04:45:00Z"))
    with pytest.raises(InputError, match=r"ref.gpx: non-monotonic times \(timed point 2 at"):
        load_reference_track(path)
