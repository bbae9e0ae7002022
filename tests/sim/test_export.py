"""``vehicle-stack simulate``: byte-identical for a seed, another log for another seed, every frame
of the log decoding strictly with a valid checksum and counter at the documented rates."""

from __future__ import annotations

import json
from pathlib import Path

import can
import cantools.database
import pytest

from tests.conftest import SimulatedLog, simulate_json
from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.cli import main


def test_simulate_is_byte_identical_for_a_seed(
    paper_log: SimulatedLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.log"
    argv = ["simulate", "--scenario", "paper-sim", "--seed", "7", "--out", str(out), "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == paper_log.result["frames"]
    assert out.read_bytes() == paper_log.log.read_bytes()
    for side in ("manifest.json", "map.csv", "truth_map.csv", "route.csv"):
        a = (tmp_path / f"x.{side}").read_bytes()
        b = (paper_log.log.parent / f"x.{side}").read_bytes()
        assert a == b, side
    manifest = json.loads((tmp_path / "x.manifest.json").read_text())
    assert manifest["scenario"] == "paper-sim"
    assert manifest["seed"] == 7
    assert manifest["frames"] == result["frames"]


def test_simulate_other_seed_gives_another_log(paper_log: SimulatedLog, tmp_path: Path) -> None:
    out = tmp_path / "x.log"
    result = simulate_json(out, seed=8)
    assert result["seed"] == 8
    assert out.read_bytes() != paper_log.log.read_bytes()


# ------------------------------------------------------------------------------ validity
def test_every_frame_decodes_strictly_with_a_valid_checksum_and_counter(
    paper_log: SimulatedLog, db: cantools.database.can.Database
) -> None:
    last_counter: dict[int, int] = {}
    n_by_id: dict[int, int] = {}
    for frame in can.LogReader(str(paper_log.log)):
        data = bytes(frame.data)
        values = db.decode_message(
            frame.arbitration_id, data, decode_choices=False, allow_truncated=False
        )
        assert len(data) == 8
        assert values["CHECKSUM"] == data[7] == vs_crc8(frame.arbitration_id, data)
        counter = int(values["COUNTER"])
        prev = last_counter.get(frame.arbitration_id)
        if prev is not None:
            assert counter == (prev + 1) % 16
        last_counter[frame.arbitration_id] = counter
        n_by_id[frame.arbitration_id] = n_by_id.get(frame.arbitration_id, 0) + 1
    # 100 Hz IMU, 50 Hz wheels, 10 Hz reference
    assert set(n_by_id) == {0x100, 0x110, 0x120}
    assert n_by_id[0x110] == pytest.approx(2 * n_by_id[0x100], abs=2)
    assert n_by_id[0x100] == pytest.approx(5 * n_by_id[0x120], abs=5)
    assert sum(n_by_id.values()) == paper_log.result["frames"]
