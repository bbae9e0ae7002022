"""CAN log formats: ``simulate`` to every format python-can writes, read back by python-can,
the same commands from every format; write_log and log_stem (can-utils interoperability:
tests/system/test_format_coverage.py; the frames of a simulated log: tests/sim/test_export.py)."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from tests.bad_input.helpers import PAPER, with_sidecars
from tests.conftest import PaperTruth, ReplayRun, SimulatedLog, replay_json, run_cli, simulate_json
from vehicle_stack.can.codec import Codec
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import log_stem, read_log, write_log
from vehicle_stack.sim.run import sensor_frames

CSV_BUG = (
    "BUG: simulate --out x.csv writes unreadable CSV: sim.run.sensor_frames stamps frames "
    "with numpy.float64 timestamps and python-can's CSVWriter writes repr(timestamp), i.e. "
    "'np.float64(1780000000.001)', which CSVReader (and so replay) cannot parse"
)
ABSOLUTE = (".log", ".blf", ".csv", ".log.gz")  # formats that store absolute timestamps
RELATIVE = (".asc", ".trc")  # formats whose timestamps python-can gives relative to a start


def fmt_param(ext: str) -> Any:
    return pytest.param(ext, id=ext)


FORMATS = [fmt_param(ext) for ext in (".log", ".asc", ".blf", ".csv", ".trc", ".log.gz")]


@pytest.fixture(scope="module")
def reference_frames(paper_truth: PaperTruth, codec: Codec) -> list[can.Message]:
    """The frames the simulator hands to the log writer (paper-sim, seed 7)."""
    return sensor_frames(paper_truth.scenario, paper_truth.truth, codec)


@pytest.fixture(scope="module")
def simulated(
    tmp_path_factory: pytest.TempPathFactory, paper_log: SimulatedLog
) -> Callable[[str], SimulatedLog]:
    """``simulate --scenario paper-sim --seed 7 --out x.EXT``, once per extension."""
    cache: dict[str, SimulatedLog] = {".log": paper_log}

    def get(ext: str) -> SimulatedLog:
        if ext not in cache:
            out = tmp_path_factory.mktemp("fmt") / f"x{ext}"
            cache[ext] = SimulatedLog(out, simulate_json(out))
        return cache[ext]

    return get


@pytest.fixture(scope="module")
def replayed(
    simulated: Callable[[str], SimulatedLog], paper_replay: ReplayRun
) -> Callable[[str], dict[str, Any]]:
    """``replay x.EXT --json``, once per extension (exit code checked by the tests)."""
    cache: dict[str, dict[str, Any]] = {".log": {"rc": 0, **paper_replay.result}}

    def get(ext: str) -> dict[str, Any]:
        if ext not in cache:
            run = run_cli(["replay", str(simulated(ext).log), "--json"])
            cache[ext] = {"rc": run.rc, "err": run.err, **(run.json() if run.rc == 0 else {})}
        return cache[ext]

    return get


@pytest.mark.parametrize("ext", FORMATS)
def test_simulated_log_reads_back_identically(
    ext: str, simulated: Callable[[str], SimulatedLog], reference_frames: list[can.Message]
) -> None:
    sim = simulated(ext)
    assert sim.log.is_file()
    assert sim.result["frames"] == len(reference_frames)
    assert sim.result["out"] == str(sim.log)
    stem = log_stem(sim.log)
    for side in ("manifest.json", "map.csv", "truth_map.csv", "route.csv"):
        assert stem.with_name(f"{stem.name}.{side}").is_file(), side

    frames = list(can.LogReader(str(sim.log)))
    assert len(frames) == len(reference_frames)
    got_ids = [f.arbitration_id for f in frames]
    assert got_ids == [f.arbitration_id for f in reference_frames]
    assert [bytes(f.data) for f in frames] == [bytes(f.data) for f in reference_frames]
    assert not any(f.is_extended_id or f.is_error_frame or f.is_remote_frame for f in frames)
    got = np.array([f.timestamp for f in frames], dtype=float)
    want = np.array([f.timestamp for f in reference_frames], dtype=float)
    if ext in RELATIVE:
        got, want = got - got[0], want - want[0]
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("ext", FORMATS)
def test_commands_hash_is_the_same_from_every_format(
    ext: str, replayed: Callable[[str], dict[str, Any]]
) -> None:
    ref = replayed(".log")
    result = replayed(ext)
    assert result["rc"] == 0, result.get("err")
    assert result["frames"] == ref["frames"]
    assert result["frames_rejected"] == {}
    assert result["control"]["commands"] == ref["control"]["commands"] > 0
    assert result["commands_sha256"] == ref["commands_sha256"]


def test_write_log_csv_round_trip_with_python_float_timestamps(tmp_path: Path) -> None:
    """Frames with python-float timestamps (what the pipeline sends) survive CSV."""
    frames = [
        can.Message(timestamp=1780000000.0 + 0.01 * i, arbitration_id=0x200, data=bytes(8))
        for i in range(5)
    ]
    out = tmp_path / "out.csv"
    assert write_log(out, frames) == 5
    back = list(read_log(out))
    assert [f.timestamp for f in back] == pytest.approx([f.timestamp for f in frames], abs=1e-6)


def test_write_log_csv_accepts_numpy_float_timestamps(tmp_path: Path) -> None:
    frames = [
        can.Message(timestamp=np.float64(1780000000.0 + 0.01 * i), arbitration_id=0x100)
        for i in range(3)
    ]
    out = tmp_path / "np.csv"
    write_log(out, frames)
    assert len(list(read_log(out))) == 3


def test_write_log_rejects_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"x\.foo: unknown log format"):
        write_log(tmp_path / "x.foo", [])


def test_log_stem() -> None:
    assert log_stem(Path("/a/drive.log.gz")) == Path("/a/drive")
    assert log_stem(Path("/a/drive.blf")) == Path("/a/drive")
    assert log_stem(Path("/a/drive.v2.asc")) == Path("/a/drive.v2")
    assert log_stem(Path("/a/00000001-60FE3F04.MF4")) == Path("/a/00000001-60FE3F04")
    assert log_stem(Path("/a/drive.LOG.GZ")) == Path("/a/drive")
    assert log_stem(Path("/a/00000164")) == Path("/a/00000164")  # a folder: its own stem


# ------------------------------------------------------ MF4, and a drive split into files
def paper_frames(n: int) -> list[can.Message]:
    return list(itertools.islice(read_log(PAPER), n))


def test_mf4_round_trip_upper_case_suffix(tmp_path: Path) -> None:
    """asammdf is a dependency: MF4 is written and read back (``.MF4`` as a CANedge names
    it), the same frames, timestamps to the microsecond."""
    frames = paper_frames(500)
    out = tmp_path / "00000001-60FE3F04.MF4"
    assert write_log(out, frames) == 500
    back = list(read_log(out))
    assert [(f.arbitration_id, bytes(f.data)) for f in back] == [
        (f.arbitration_id, bytes(f.data)) for f in frames
    ]
    dt = [a.timestamp - b.timestamp for a, b in zip(back, frames, strict=True)]
    assert np.max(np.abs(dt)) < 1e-6


def split_drive(tmp_path: Path, n: int, cuts: tuple[int, ...], names: tuple[str, ...]) -> Path:
    """The first n frames of paper-sim as a folder of files cut at ``cuts`` (the folder
    has the drive's manifest, map and route beside it, as a log file would)."""
    folder = with_sidecars(tmp_path, "drive")
    folder.mkdir()
    lines = PAPER.read_text().splitlines(keepends=True)[:n]
    bounds = (0, *cuts, n)
    for name, a, b in zip(names, bounds[:-1], bounds[1:], strict=True):
        (folder / name).write_text("".join(lines[a:b]))
    return folder


def test_a_folder_reads_as_one_log_in_name_order(tmp_path: Path) -> None:
    names = ("00000001-A.log", "00000002-B.LOG", "00000003-C.log")
    folder = split_drive(tmp_path, 3000, (1000, 2000), names)
    (folder / "notes.txt").write_text("not a log\n")
    one = paper_frames(3000)
    frames = read_log(folder)
    got = list(frames)
    assert [(f.timestamp, f.arbitration_id, bytes(f.data)) for f in got] == [
        (f.timestamp, f.arbitration_id, bytes(f.data)) for f in one
    ]
    assert [(p.path.name, p.frames) for p in frames.parts] == [(n, 1000) for n in names]
    for before, after in itertools.pairwise(frames.parts):
        assert before.last_t is not None and after.first_t is not None
        assert 0 <= after.first_t - before.last_t < 0.05  # continuous across the boundary


def test_a_folder_replays_as_the_one_file_it_was_cut_from(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    folder = split_drive(tmp_path / "a", 4000, (1500,), ("00000001.LOG", "00000002.log"))
    whole = with_sidecars(tmp_path / "b", "drive.log")
    whole.write_text("".join(PAPER.read_text().splitlines(keepends=True)[:4000]))
    split, one = replay_json(folder), replay_json(whole)
    assert split["frames"] == one["frames"] == 4000
    for key in ("frames_used", "frames_rejected", "commands_sha256", "timestamp_gaps"):
        assert split[key] == one[key], key
    assert split["control"]["commands"] > 0


def test_a_bad_file_in_a_folder_is_named(tmp_path: Path) -> None:
    folder = split_drive(tmp_path, 2000, (1000,), ("00000001.log", "00000002.log"))
    (folder / "00000002.log").write_text("(1.0) can0 12#zz\n")
    with pytest.raises(InputError, match=r"00000002\.log: record 1001"):
        list(read_log(folder))
    frames = read_log(folder, skip_bad=True)
    assert len(list(frames)) == 1000 and [r.record for r in frames.skipped] == [1001]
    (folder / "00000003.log").write_text("")
    with pytest.raises(InputError, match=r"00000003\.log: empty log"):
        read_log(folder)


def test_a_folder_without_logs_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("x")
    with pytest.raises(InputError, match="a folder without log files"):
        read_log(tmp_path)
