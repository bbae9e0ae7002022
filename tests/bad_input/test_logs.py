"""Bad logs (missing, empty, junk, a bad record, truncated, an unsupported format): exit
code 2 with one line on stderr naming the file, never a traceback; ``--skip-bad`` reads past
a bad record."""

from __future__ import annotations

import json
from pathlib import Path

import can
import pytest

from tests.bad_input.helpers import (
    PAPER,
    assert_one_line_naming,
    short_log,
    stderr_lines,
    with_sidecars,
)
from vehicle_stack.cli import main
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import write_log


def test_missing_log(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "missing.log"
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "no such file" in lines[0]


def test_directory_as_log(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "dir.log"
    log.mkdir()
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("x.log", b"", "empty"),
        ("x.asc", bytes(range(256)) * 20 + b"\xff\xfe\x00junk", "x.asc"),
        ("x.log", b"hello world\nthis is not a candump log\n", "x.log"),
        ("x.log", b"(1.0) vcan0 100#zz\n", "x.log"),
        ("x.blf", b"LOGG" + b"\x00" * 200, "x.blf"),
        ("x.log.gz", b"not gzip at all", "x.log.gz"),
    ],
    ids=["empty", "junk-asc", "garbage-log", "bad-hex", "bad-blf", "bad-gz"],
)
def test_unreadable_log(tmp_path: Path, capsys, caplog, name: str, content: bytes, words: str):
    log = with_sidecars(tmp_path, name)
    log.write_bytes(content)
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log), words)


def test_text_without_frames_is_no_frames(tmp_path: Path, capsys, caplog) -> None:
    """A candump file that python-can reads as zero frames (comments only) is still bad."""
    log = with_sidecars(tmp_path, "x.log")
    log.write_text("\n\n")
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "no frames" in lines[0]


def test_unreadable_log_without_manifest_gives_one_line(tmp_path: Path, capsys, caplog):
    log = tmp_path / "x.asc"
    log.write_bytes(bytes(range(256)) * 20)
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


def test_unknown_log_extension(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "x.foo"
    log.write_text("(1.0) vcan0 100#00\n")
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "unknown log format" in lines[0]


def test_unknown_scenario(tmp_path: Path, capsys, caplog) -> None:
    out = tmp_path / "a.log"
    assert main(["simulate", "--scenario", "nope", "--out", str(out), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), "'nope'", "paper-sim")
    assert not out.exists()


def test_bad_record_names_its_number_and_skip_bad_keeps_the_good_frames(
    tmp_path: Path, capsys, caplog
) -> None:
    log = short_log(tmp_path)
    with log.open("a") as f:
        f.write("this line is no frame\n")
        f.write(PAPER.read_text().splitlines(keepends=True)[1000])
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log), "record 1001")
    assert main(["replay", str(log), "--json", "--skip-bad"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["frames"] == r["frames_used"] == 1001  # the frame after the bad line too
    assert r["records_skipped"] == 1
    assert r["skipped_records"][0]["line"] == 1001


def test_truncated_gzip_log(tmp_path: Path, capsys, caplog) -> None:
    import gzip

    log = with_sidecars(tmp_path, "x.log.gz")
    log.write_bytes(gzip.compress(PAPER.read_bytes()[:200_000])[:20_000])
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log), "record")
    assert main(["replay", str(log), "--json", "--skip-bad"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] > 100


@pytest.fixture
def no_asammdf(monkeypatch: pytest.MonkeyPatch) -> None:
    """An install without asammdf (``pip install --no-deps``, or python-can alone, as
    before it was a dependency): the import fails and python-can's MF4 reader and writer
    raise NotImplementedError, as they do then."""
    import sys

    import can.io.mf4

    monkeypatch.setitem(sys.modules, "asammdf", None)  # import asammdf: ImportError
    monkeypatch.setattr(can.io.mf4, "asammdf", None)


def test_write_mf4_without_asammdf_is_an_input_error(tmp_path: Path, no_asammdf: None) -> None:
    frame = can.Message(timestamp=1.0, arbitration_id=0x200, is_extended_id=False, data=bytes(8))
    with pytest.raises(InputError, match=r"x\.mf4"):
        write_log(tmp_path / "x.mf4", [frame])


def test_replay_out_log_mf4_without_asammdf(tmp_path: Path, capsys, caplog, no_asammdf) -> None:
    log = short_log(tmp_path, 300)
    out = tmp_path / "out.mf4"
    assert main(["replay", str(log), "--out-log", str(out), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(out))


def test_read_mf4_without_asammdf_is_an_input_error(
    tmp_path: Path, capsys, caplog, no_asammdf
) -> None:
    log = with_sidecars(tmp_path, "x.mf4")
    log.write_bytes(b"MDF     4.10    ")
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


def test_simulate_mf4_without_asammdf_fails_before_simulating(
    tmp_path: Path, capsys, caplog, no_asammdf
) -> None:
    out = tmp_path / "x.mf4"
    assert main(["simulate", "--scenario", "paper-sim", "--out", str(out)]) == 2
    assert stderr_lines(capsys, caplog) == [
        f"vehicle-stack: {out}: format needs an optional dependency: asammdf (pip install asammdf)"
    ]
    assert not tmp_path.joinpath("x.manifest.json").exists()


def test_a_junk_mf4_is_one_line_of_error(tmp_path: Path) -> None:
    """With asammdf (a dependency): a file named .MF4 that is not one is a one-line error,
    in a process of its own: asammdf's half-built reader must not print "Exception ignored"
    when it is collected (io/logs.py ``_release``)."""
    import subprocess
    import sys

    log = with_sidecars(tmp_path, "x.MF4")
    log.write_bytes(b"MDF     4.10    " + bytes(12))
    proc = subprocess.run(
        [sys.executable, "-m", "vehicle_stack", "replay", str(log), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert_one_line_naming(proc.stderr.splitlines(), str(log), "cannot open log")
