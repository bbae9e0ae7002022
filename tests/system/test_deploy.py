"""deploy/: the example config is the built-in defaults, key for key; the systemd units
pass ``systemd-analyze verify``; the Foxglove layout plots fields the schemas have (the
MCAP side is checked in tests/system/test_record_and_report.py against a recorded replay)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from vehicle_stack.config import Config, load_config
from vehicle_stack.telemetry.schemas import SCHEMAS, key_expr

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
LAYOUT = DEPLOY / "foxglove-layout.json"


def _dataclass_keys(obj: Any, prefix: str = "") -> Iterator[str]:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from _dataclass_keys(value, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name


def _toml_keys(table: dict[str, Any], prefix: str = "") -> Iterator[str]:
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _toml_keys(value, f"{prefix}{key}.")
        else:
            yield prefix + key


def test_example_config_is_the_defaults_with_every_key() -> None:
    path = DEPLOY / "stack.toml"
    assert load_config(path) == Config()
    with path.open("rb") as f:
        in_file = sorted(_toml_keys(tomllib.load(f)))
    assert in_file == sorted(_dataclass_keys(Config()))
    uncommented = [
        line
        for line in path.read_text().splitlines()
        if "=" in line and not line.startswith("#") and "#" not in line
    ]
    # the only keys without a comment continue the one above (e.g. u_max_n after u_min_n)
    assert len(uncommented) <= 6, uncommented


def layout_paths() -> list[tuple[str, str]]:
    """(topic, field path) of every plotted series and raw-message panel of the layout."""
    layout = json.loads(LAYOUT.read_text())
    out = []
    for panel_id, panel in layout["configById"].items():
        if panel_id.startswith("Plot!"):
            for p in panel["paths"]:
                topic, _, field = p["value"].partition(".")
                out.append((topic, field))
        elif panel_id.startswith("RawMessages!"):
            out.append((panel["topicPath"], ""))
    return out


def _panels_in(node: Any) -> Iterator[str]:
    if isinstance(node, str):
        yield node
    else:
        yield from _panels_in(node["first"])
        yield from _panels_in(node["second"])


def test_foxglove_layout_plots_fields_of_the_schemas() -> None:
    layout = json.loads(LAYOUT.read_text())
    assert sorted(_panels_in(layout["layout"])) == sorted(layout["configById"])
    topics = {key_expr(Config().topic_id("vehicle_stack"), t): t for t in SCHEMAS}
    paths = layout_paths()
    assert len(paths) >= 20
    for topic, field in paths:
        assert topic in topics, topic
        schema = SCHEMAS[topics[topic]]
        for part in field.split(".") if field else []:
            assert part in schema.get("properties", {}), (topic, field)
            schema = schema["properties"][part]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_units_verify() -> None:
    units = [str(DEPLOY / "vehicle-stack.service"), str(DEPLOY / "vehicle-stack-recorder.service")]
    proc = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", *units],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    # the one complaint on a machine without the install: the venv's executable
    problems = [
        line
        for line in (proc.stdout + proc.stderr).splitlines()
        if line.strip() and "/opt/vehicle-stack/bin/vehicle-stack is not executable" not in line
    ]
    assert problems == []
