"""Errors of the one CSV reader name the real line of the file, blank lines and comments
counted, for every kind of file (vehicle_stack.io.csvio)."""

from __future__ import annotations

from pathlib import Path

import pytest

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, TABLE_WORDING, read_table
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_plan, load_route

# the bad s_m (5 after 10) is on line 6 of each file
DECREASING = [
    (
        load_route,
        "# a route\ns_m,v_max_mps\n0,10\n\n10,5\n5,5\n",
        r": line 6: s_m does not increase$",
    ),
    (
        load_plan,
        "s_m,v_ref_mps\n\n0,1\n# a comment\n10,2\n5,2\n",
        r": line 6: s_m does not increase$",
    ),
    (
        load_grade_map,
        "# a map\ns_m,altitude_m,grade\n0,1,0\n\n10,1,0\n5,1,0\n",
        ":6: s_m must be strictly",
    ),
]


@pytest.mark.parametrize(("load", "text", "where"), DECREASING, ids=["route", "plan", "map"])
def test_a_decreasing_s_names_its_real_line(tmp_path: Path, load, text: str, where: str) -> None:
    path = tmp_path / "table.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=r"table\.csv" + where):
        load(path)


def test_missing_column_names_the_header_line(tmp_path: Path) -> None:
    path = tmp_path / "route.csv"
    path.write_text("\n# no v_max\ns_m\n0\n1\n")
    with pytest.raises(InputError, match=r"route\.csv: line 3: missing column 'v_max_mps'"):
        load_route(path)


@pytest.mark.parametrize(("wording", "where"), [(MAP_WORDING, ":5:"), (TABLE_WORDING, ": line 5:")])
def test_bad_cell_names_its_line_in_either_wording(tmp_path: Path, wording, where) -> None:
    path = tmp_path / "t.csv"
    path.write_text("a,b\n1,2\n\n# x\n3,abc\n")
    table = read_table(path, wording)
    assert table.lines == [2, 5]
    with pytest.raises(InputError, match=f"t\\.csv{where}"):
        table.columns(("a", "b"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "s_m,v_max_mps,v_min_mps\n0,10,5\n# a comment\n100,8,9\n",
            r"route\.csv: line 4: need 0 <= v_min_mps <= v_max_mps, got v_min_mps=9, "
            r"v_max_mps=8$",
        ),
        (
            "s_m,v_max_mps\n0,10\n100,-8\n",
            r"route\.csv: line 3: .* got v_min_mps=-4, v_max_mps=-8 \(v_min_mps defaults",
        ),
    ],
)
def test_a_route_speed_error_names_the_line_and_the_values(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "route.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_route(path)
