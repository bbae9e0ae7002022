"""Finding a fleet's drives: folders (side files are not drives), globs, CSV lists."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import REPLAY_DIR
from tests.fleet.conftest import FleetDrives
from vehicle_stack.errors import InputError
from vehicle_stack.fleet.drives import find_drives


def test_the_bundled_folder_is_two_drives_not_its_side_files() -> None:
    drives = find_drives(str(REPLAY_DIR))
    assert [(d.name, d.log.name) for d in drives] == [
        ("hilly-drive", "hilly-drive.blf"),
        ("paper-sim", "paper-sim.log"),
    ]


def test_a_glob_and_a_csv_list(fleet_drives: FleetDrives, tmp_path: Path) -> None:
    globbed = find_drives(str(fleet_drives.folder / "*.*"))
    assert [d.name for d in globbed] == ["a", "b"]
    listing = tmp_path / "drives.csv"
    short = fleet_drives.folder
    listing.write_text(
        f"log,profile,map,route,plan,reference,config\n"
        f"{short / 'b.log'},vehicle_stack,{short / 'long.map.csv'},,,,\n"
        f"{short / 'b.log'},,,,,,\n"
    )
    listed = find_drives(str(listing))
    assert [d.name for d in listed] == ["b", "b-2"]
    assert listed[0].profile == "vehicle_stack"
    assert listed[0].map == short / "long.map.csv"
    assert listed[0].route is None and listed[1].map is None


def test_bad_lists_and_no_drives(tmp_path: Path) -> None:
    listing = tmp_path / "drives.csv"
    listing.write_text("log,speed\nx.log,3\n")
    with pytest.raises(InputError, match="unknown columns speed"):
        find_drives(str(listing))
    with pytest.raises(InputError, match="no drives"):
        find_drives(str(tmp_path / "nothing-*.log"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no drives"):
        find_drives(str(tmp_path / "empty"))
