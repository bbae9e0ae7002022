"""The config file (config.py): sections, values checked."""

from __future__ import annotations

from pathlib import Path

import pytest

from vehicle_stack.config import TelemetryConfig, load_config


def test_config_has_a_telemetry_section(tmp_path: Path) -> None:
    cfg = tmp_path / "stack.toml"
    cfg.write_text('[telemetry]\nenabled = false\nconnect = ["tcp/10.0.0.2:7447"]\n')
    tel = load_config(cfg).telemetry
    assert not tel.enabled and tel.connect == ("tcp/10.0.0.2:7447",)
    with pytest.raises(ValueError):
        TelemetryConfig(flush_s=2.0)
