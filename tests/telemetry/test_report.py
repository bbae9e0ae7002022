"""``vehicle-stack report``: a file that is no MCAP is an input error."""

from __future__ import annotations

from pathlib import Path

import pytest


def test_report_rejects_a_non_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from vehicle_stack.cli import main

    bad = tmp_path / "bad.mcap"
    bad.write_text("not mcap")
    assert main(["report", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert "bad.mcap" in capsys.readouterr().err
