"""``replay --record`` end to end: the MCAP holds every published message, every series of the
Foxglove layout, and the report is drawn from it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import ReplayRun, SimulatedLog, replay_json
from tests.system.test_deploy import layout_paths
from tests.telemetry.test_schemas import DESIGN_TOPICS
from vehicle_stack.telemetry.recorder import read_mcap
from vehicle_stack.telemetry.report import make_report


@pytest.mark.slow
def test_replay_record_holds_every_published_message(
    tmp_path: Path, paper_log: SimulatedLog, paper_replay: ReplayRun
) -> None:
    out = tmp_path / "run.mcap"
    result = replay_json(paper_log.log, "--record", str(out))
    rec = result["recording"]
    assert result["mcap"] == str(out)
    assert rec["messages"] == rec["published"] == len(list(read_mcap(out))) > 0
    assert rec["publish_dropped"] == rec["recorder_dropped"] == 0
    assert {k.removeprefix("vehicle/vehicle_stack/") for k in rec["topics"]} >= DESIGN_TOPICS
    assert rec["topics"]["vehicle/vehicle_stack/command"] == result["control"]["commands"]
    # telemetry does not change what the stack does
    assert result["commands_sha256"] == paper_replay.result["commands_sha256"]

    _layout_series_are_in(out)
    png = tmp_path / "report.png"
    rep = make_report(out, png)
    assert rep["panels"] == 5 and png.stat().st_size > 10_000
    assert math.isclose(rep["energy_kwh"], result["control"]["energy_kwh"], rel_tol=0.02)


LIVE_ONLY = ("loop_latency", "bus")  # null in a replay (no bus)


def _layout_series_are_in(mcap: Path) -> None:
    """Every series of deploy/foxglove-layout.json has numbers in the MCAP (live-only
    fields: present, null)."""
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for m in read_mcap(mcap):
        by_topic.setdefault(m.topic, []).append(m.json())
    for topic, field in layout_paths():
        msgs = by_topic.get(topic)
        assert msgs, topic
        if not field:
            continue
        head, *rest = field.split(".")
        values = []
        for msg in msgs:
            value: Any = msg
            for part in [head, *rest]:
                value = value.get(part) if isinstance(value, dict) else None
            values.append(value)
        if head in LIVE_ONLY:
            assert all(head in msg for msg in msgs), (topic, field)
        else:
            assert any(isinstance(v, int | float) for v in values), (topic, field)
