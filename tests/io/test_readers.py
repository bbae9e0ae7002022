"""The fast log readers (io/readers/): exactly python-can's frames on every fixture, bundled
drive and real log there is (../shared/data: read in place; the real logs are there only
with the shared data), and exactly the stack's python-can path's errors, skipped records
and line numbers on damaged copies of them (a bad line, a cut, gzip, a cut gzip)."""

from __future__ import annotations

import gzip
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from tests.conftest import REPLAY_DIR
from vehicle_stack.errors import InputError
from vehicle_stack.io import logs
from vehicle_stack.io.logs import read_log
from vehicle_stack.io.readers import BINARY_READERS, TEXT_READERS, frame_fields

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
FAST_SUFFIXES = (*TEXT_READERS, *BINARY_READERS)


def data_logs() -> list[Path]:
    """Every log of a fast reader's format: the bundled drives, python-can's fixtures and
    the real logs of the shared data."""
    found = [p for p in sorted(REPLAY_DIR.iterdir()) if p.suffix in FAST_SUFFIXES]
    if DATA.is_dir():
        found += sorted(p for p in DATA.rglob("*") if p.suffix.lower() in FAST_SUFFIXES)
    return found


LOGS = [pytest.param(p, id=p.name) for p in data_logs()]


def outcome(path: Path, skip_bad: bool) -> tuple[Any, ...]:
    """What ``read_log`` gives: the frames, the skipped records, or the error's line."""
    frames = read_log(path, skip_bad=skip_bad)
    try:
        got = [frame_fields(f) for f in frames]
    except InputError as exc:
        return ("error", str(exc))
    return ("frames", got, [(r.record, r.line, r.reason) for r in frames.skipped])


def python_can_outcome(path: Path, skip_bad: bool) -> tuple[Any, ...]:
    """The same through python-can's readers (the stack's path without the fast ones)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(logs, "TEXT_READERS", {})
        mp.setattr(logs, "BINARY_READERS", {})
        return outcome(path, skip_bad)


def assert_same_outcomes(path: Path) -> None:
    for skip_bad in (False, True):
        assert outcome(path, skip_bad) == python_can_outcome(path, skip_bad), skip_bad


def test_there_are_logs_of_each_fast_format() -> None:
    suffixes = {p.suffix for p in data_logs()}
    assert {".log"} <= suffixes  # the bundled paper-sim drive
    if DATA.is_dir():
        assert set(FAST_SUFFIXES) <= suffixes


@pytest.mark.parametrize("path", LOGS)
def test_the_frames_are_python_cans(path: Path) -> None:
    reference = [frame_fields(f) for f in can.LogReader(str(path))]
    assert reference
    assert [frame_fields(f) for f in read_log(path)] == reference


def damaged(path: Path, tmp: Path) -> Iterator[Path]:
    """Copies of a log: bad lines in the middle (a text log) or bytes overwritten there (a
    binary one), a bad start, cut in the middle, gzipped, a cut gzip."""
    raw = path.read_bytes()
    lines = raw.splitlines(keepends=True)
    half = len(lines) // 2
    if path.suffix == ".blf":
        mid = len(raw) // 2
        lines = [raw[:mid], raw[mid + 16 :]]
        half = 1
    bad = [
        b"this line is no frame\n",
        b"(1.5) can0 12G#00\n",
        b"   1.500000 1  12G             Rx   d 8 00 00 00 00 00 00 00 00\n",
        b"   1.500000 1  12              Rx   d 8 00 00 00 00  Length = 0 BitCount = 0\n",
    ]
    variants = {
        "bad": b"".join([*lines[:half], *bad, *lines[half:]]),
        "bad-first": b"".join([*bad, *lines]),
        "cut": raw[: len(raw) * 3 // 5],
    }
    if path.suffix == ".blf":  # the header kept: the damage is in the objects
        variants["bad-first"] = raw[:144] + bytes(16) + raw[160:]
    for name, content in variants.items():
        out = tmp / f"{name}-{path.name}"
        out.write_bytes(content)
        yield out
    gz = tmp / f"{path.name}.gz"
    gz.write_bytes(gzip.compress(variants["bad"]))
    yield gz
    cut_gz = tmp / f"cut-{path.name}.gz"
    cut_gz.write_bytes(gz.read_bytes()[: max(len(gz.read_bytes()) * 3 // 5, 30)])
    yield cut_gz


@pytest.mark.parametrize("path", LOGS)
def test_damaged_copies_give_the_python_can_paths_errors(path: Path, tmp_path: Path) -> None:
    for copy in damaged(path, tmp_path):
        assert_same_outcomes(copy)


CANDUMP_FORMS = """\
(1.000000) can0 123#0011223344556677
(1.000001) vcan0 1F334455#DEADBEEF R
(1.000002) can1 7FF# T
(1.000003) can0 123#R
(1.000004) can0 123#R5
(1.000005) can0 20000080#0000000000000000
(1.000006) can0 80000123#00
(1.000007) can0 123##1AABBCCDDEEFF0011
(1.000008) can0 123##3
(1.000009) 0 123#00
(1.000010) can0 123#ABC
(1.000011)  can0   123#00
\t(1.000012) can0 123#00\t
(1.000013) can0 123#00 r

(1e-3) can0 0123#01
(1.000014) can0 1234#0102
(1.000015) can0 123#00 t
(1.000016) can0 123##1R
(1.000017) can0 123#R12
(1.000018) can0 123#r
(1.000019) can0 1ABCDEF0##2001122334455667788
"""

ASC_FORMS = """\
date Sam Sep 30 15:06:13.191 2017
base hex  timestamps absolute
internal events logged
// version 9.0.0
Begin Triggerblock Sam Sep 30 15:06:13.191 2017
   0.000000 Start of measurement
   1.000000 1  123             Rx   d 8 00 11 22 33 44 55 66 77  Length = 0 BitCount = 0
   1.000001 2  1F334455x       Tx   d 4 DE AD BE EF
   1.000002 1  7FF             Rx   d 0
   1.000003 1  100             Tx   r
   1.000004 1  100             Tx   r 8
   1.000005 1  ErrorFrame
   1.000006 1  123             Rx   d 8 00 11 22 33
   1.000007 1  123             rx   d 2 00 11
   1.000008 1  123X            Rx   d 2 00 11
   1.000009 1\t123\tRx\td 2\t00\t11
   1.000010 1  123             Rx   d D 00 11 22 33 44 55 66 77
   1.000011 1  123             Rx   d 2 0011
   1.000012 1  123             Rx   d 2 0 11 22
   1.000013 1  0x12            Rx   d 1 00
   1.000014 CANFD   1 Rx  123  1 0 d 12 00 11 22 33 44 55 66 77 88 99 aa bb  0 0 3000 0 0 0 0 0
   1.000015 1  123             Rx   d 2 00 11 22 33
   1.000020 CANFD   2 Tx  1ABx  Name_1 0 1 8 8 00 11 22 33 44 55 66 77  0 0 3000 0 0 0 0 0
   1.000021 CANFD   1 Rx  123  1 1 a 16 00 11 22 33 44 55 66 77 00 11 22 33 44 55 66 77  0
   1.000022 CANFD   1 Rx  123  1 0 9 0  0 0 3000
   1.000023 CANFD   1 Rx  123  1 0 9 8 00 11 22 33 44 55 66 77  0 0
   1.000024 CANFD   1 Rx  123  1 0 2 2
   1.000025 CANFD   1 Rx  123  1 0 2 2 00 11
   1.000026 CANFD   1 Rx  123  5 0 2 2 00 11 x
   1.000027 CANFD   1 Rx  123  1 0 4 4 00 11 22
   1.000028 CANFD   1 Rx  ErrorFrame
   1.000029 1  1ABx            Rx   r 12
   1.000030 1  123             Rx   r 8x  Length = 0
   1.000031 1  123             Rx   R 8
   1.000032 1  123             Rx   remote 8
   1.000016 1  Statistic: D 0 R 0 XD 0 XR 0 E 0 O 0 B 0.00%
End TriggerBlock
"""


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("forms.log", CANDUMP_FORMS),
        ("forms.asc", ASC_FORMS),
        ("dec.asc", ASC_FORMS.replace("base hex", "base dec").replace("7FF", "2047")),
        ("HEX.asc", ASC_FORMS.replace("base hex", "base HEX")),
        ("noheader.asc", "\n".join(ASC_FORMS.splitlines()[6:9]) + "\n"),
    ],
)
def test_every_line_form_as_python_can_reads_it(name: str, text: str, tmp_path: Path) -> None:
    """Lines of every form python-can's readers know (and some they refuse): the fast
    readers take the common ones and hand the others to python-can's reader."""
    path = tmp_path / name
    path.write_text(text)
    assert_same_outcomes(path)
    shutil.copy(path, tmp_path / f"copy-{name}")
    for copy in damaged(tmp_path / f"copy-{name}", tmp_path):
        assert_same_outcomes(copy)


def test_blf_of_every_object_kind_and_split_objects(tmp_path: Path) -> None:
    """python-can's writer with small containers (objects cut across containers: the tail
    carried on) and every kind of frame it writes: classic, extended, remote, CAN FD with
    BRS and ESI, error frames, on two channels and both directions."""
    path = tmp_path / "kinds.blf"
    with can.BLFWriter(str(path), max_container_size=1000) as writer:
        for i in range(3000):
            kind = i % 6
            writer.on_message_received(
                can.Message(
                    timestamp=1780000000.0 + i * 0.000137,
                    arbitration_id=(0x1ABCDE00 + i) if kind == 1 else (0x100 + i % 0x700),
                    is_extended_id=kind == 1,
                    is_remote_frame=kind == 2,
                    is_error_frame=kind == 5,
                    is_fd=kind in (3, 4),
                    bitrate_switch=kind == 3,
                    error_state_indicator=kind == 4,
                    is_rx=i % 7 != 0,
                    channel=i % 2 + 1,
                    dlc=i % 9 if kind == 2 else None,
                    data=bytes(range(i % 9)) if kind not in (3, 4) else bytes(range(48)),
                )
            )
    reference = [frame_fields(f) for f in can.LogReader(str(path))]
    assert len(reference) == 3000
    assert [frame_fields(f) for f in read_log(path)] == reference
    for copy in damaged(path, tmp_path):
        assert_same_outcomes(copy)
