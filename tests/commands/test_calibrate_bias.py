"""``vehicle-stack calibrate-bias`` end to end on the bundled hilly drive, and its bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vehicle_stack.cli import main

REPLAY = Path(__file__).resolve().parents[2] / "replay"


def test_calibrate_bias_command_on_the_bundled_hilly_drive(capsys) -> None:
    """End to end through the CAN log: against the true road the fit recovers the
    simulated drift (manifest) within 10 %."""
    log = REPLAY / "hilly-drive.blf"
    sensors = json.loads((REPLAY / "hilly-drive.manifest.json").read_text())["sensors"]
    truth = REPLAY / "hilly-drive.truth_map.csv"
    assert main(["calibrate-bias", str(log), "--map", str(truth), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    b0, b1 = out["bias_calibration"]
    assert b1 == pytest.approx(sensors["accel_bias_rate_mps2_per_s"], rel=0.1)
    assert b0 == pytest.approx(sensors["accel_offset_mps2"], rel=0.1)
    assert "bias_calibration = [" in out["config_toml"]
    assert main(["calibrate-bias", str(log), "--from", "50", "--to", "10"]) == 2
    assert "--from" in capsys.readouterr().err
    assert main(["calibrate-bias", str(REPLAY / "missing.blf")]) == 2
    assert "no such log file" in capsys.readouterr().err
