"""Format coverage: python-can's own fixtures, and logs converted by can-utils (log2asc,
asc2log)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import can
import numpy as np
import pytest

from tests.conftest import SimulatedLog
from vehicle_stack.cli import main

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT.parent / "shared" / "data" / "python-can-fixtures"
REPLAY = ROOT / "replay"


def replay_json(capsys, log: Path, *extra: str) -> dict:
    assert main(["replay", str(log), "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.skipif(not FIXTURES.is_dir(), reason=f"python-can fixtures not at {FIXTURES}")
@pytest.mark.parametrize(
    "name",
    sorted(p.name for p in FIXTURES.iterdir() if p.suffix in {".asc", ".blf", ".trc"})
    if FIXTURES.is_dir()
    else [],
)
def test_every_python_can_fixture_replays_and_counts_add_up(capsys, name: str) -> None:
    out = replay_json(capsys, FIXTURES / name)
    assert out["frames"] > 0
    assert out["frames"] == out["frames_used"] + sum(out["frames_rejected"].values())


@pytest.mark.skipif(
    shutil.which("log2asc") is None or shutil.which("asc2log") is None,
    reason="can-utils (log2asc, asc2log) not installed: apt-get install can-utils",
)
@pytest.mark.slow
def test_logs_converted_by_can_utils_give_the_same_commands(tmp_path: Path, capsys) -> None:
    original = REPLAY / "paper-sim.log"
    side = [
        "--map",
        str(REPLAY / "paper-sim.map.csv"),
        "--route",
        str(REPLAY / "paper-sim.route.csv"),
    ]
    asc = tmp_path / "conv.asc"
    back = tmp_path / "back.log"
    subprocess.run(
        ["log2asc", "-I", str(original), "-O", str(asc), "vcan0"],
        check=True,
        capture_output=True,
        timeout=120,
    )
    subprocess.run(
        ["asc2log", "-I", str(asc), "-O", str(back)], check=True, capture_output=True, timeout=120
    )
    hashes = {replay_json(capsys, p, *side)["commands_sha256"] for p in (original, asc, back)}
    assert len(hashes) == 1


def test_candump_log_converts_with_can_utils_log2asc(
    paper_log: SimulatedLog, tmp_path: Path
) -> None:
    log2asc = shutil.which("log2asc")
    if log2asc is None:
        pytest.skip("log2asc (can-utils) is not on PATH: apt-get install can-utils")
    out = tmp_path / "from_log2asc.asc"
    proc = subprocess.run(
        [log2asc, "-I", str(paper_log.log), "-O", str(out), "vcan0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    ours = list(can.LogReader(str(paper_log.log)))
    theirs = list(can.ASCReader(str(out)))
    assert len(theirs) == len(ours) == paper_log.result["frames"]
    assert [f.arbitration_id for f in theirs] == [f.arbitration_id for f in ours]
    assert [bytes(f.data) for f in theirs] == [bytes(f.data) for f in ours]
    rel_theirs = np.array([f.timestamp - theirs[0].timestamp for f in theirs])
    rel_ours = np.array([f.timestamp - ours[0].timestamp for f in ours])
    np.testing.assert_allclose(rel_theirs, rel_ours, atol=1e-6, rtol=0.0)
