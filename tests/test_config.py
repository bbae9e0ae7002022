"""The config file (config.py): sections, values checked."""

from __future__ import annotations

from pathlib import Path

import pytest

from vehicle_stack.config import TelemetryConfig, load_config
from vehicle_stack.errors import InputError


def test_config_has_a_telemetry_section(tmp_path: Path) -> None:
    cfg = tmp_path / "stack.toml"
    cfg.write_text('[telemetry]\nenabled = false\nconnect = ["tcp/10.0.0.2:7447"]\n')
    tel = load_config(cfg).telemetry
    assert not tel.enabled and tel.connect == ("tcp/10.0.0.2:7447",)
    with pytest.raises(ValueError):
        TelemetryConfig(flush_s=2.0)


def test_the_vehicle_id_is_the_profile_s_name_unless_the_config_names_one(
    tmp_path: Path,
) -> None:
    from vehicle_stack.config import Config

    assert Config().topic_id("hyundai_kona") == "hyundai_kona"
    assert Config(vehicle_id="car7").topic_id("hyundai_kona") == "car7"
    cfg = tmp_path / "stack.toml"
    cfg.write_text('vehicle_id = "a/b"\n')
    with pytest.raises(InputError, match="one key segment"):
        load_config(cfg)
    cfg.write_text("estimate_rate_hz = 0.0\n")
    with pytest.raises(InputError, match="estimate_rate_hz must be > 0"):
        load_config(cfg)
