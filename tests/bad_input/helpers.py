"""Shared by the bad-input tests (and tests/faults/test_bad_files.py): a log path with a
bundled drive's sidecars beside it, the stderr of a run, the one-line error check."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

from tests.conftest import REPLAY_DIR

PAPER = REPLAY_DIR / "paper-sim.log"


def with_sidecars(tmp_path: Path, name: str, drive: str = "paper-sim") -> Path:
    """A path ``tmp_path/name`` whose stem has a bundled drive's manifest, map and route
    beside it, so the replay has all it needs but the log itself."""
    stem = name.split(".")[0]
    manifest = json.loads((REPLAY_DIR / f"{drive}.manifest.json").read_text())
    for key in ("map", "route", "truth_map"):
        dest = tmp_path / f"{stem}.{key}.csv"
        shutil.copy(REPLAY_DIR / manifest[key], dest)
        manifest[key] = dest.name
    manifest["log"] = name
    (tmp_path / f"{stem}.manifest.json").write_text(json.dumps(manifest))
    return tmp_path / name


def stderr_lines(capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture) -> list:
    """What a real run prints on stderr: the CLI's own lines plus its log records (the CLI
    logs to stderr at INFO; under pytest those records land in caplog instead)."""
    captured = capsys.readouterr()
    assert captured.out == ""
    logged = [f"{r.levelname} {r.name}: {r.getMessage()}" for r in caplog.records]
    return logged + captured.err.splitlines()


def assert_one_line_naming(lines: list, *names: str) -> None:
    text = "\n".join(lines)
    assert "Traceback" not in text
    assert len(lines) == 1, text
    assert lines[0].startswith("vehicle-stack: ")
    for name in names:
        assert name in lines[0], (name, lines[0])


@pytest.fixture(autouse=True)
def _info_logs(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="vehicle_stack")


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def short_log(tmp_path: Path, n: int = 1000, name: str = "x.log") -> Path:
    """The first n frames of the bundled paper-sim drive, with its manifest, map, route."""
    log = with_sidecars(tmp_path, name)
    lines = PAPER.read_text().splitlines(keepends=True)[:n]
    log.write_text("".join(lines))
    return log
