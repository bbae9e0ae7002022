"""The bundled paper-sim drive: what its manifest regenerates byte for byte, and replayed
cleanly."""

from __future__ import annotations

import json

from tests.conftest import BUNDLED_PAPER_LOG, SimulatedLog, replay_json


def test_bundled_paper_sim_log_is_what_its_manifest_regenerates(paper_log: SimulatedLog) -> None:
    """replay/paper-sim.log is `simulate --scenario paper-sim --seed 7` byte for byte."""
    manifest = json.loads(BUNDLED_PAPER_LOG.with_name("paper-sim.manifest.json").read_text())
    assert (manifest["scenario"], manifest["seed"]) == ("paper-sim", 7)
    assert BUNDLED_PAPER_LOG.read_bytes() == paper_log.log.read_bytes()


def test_bundled_paper_sim_log_replays_cleanly() -> None:
    r = replay_json(BUNDLED_PAPER_LOG)
    manifest = json.loads(BUNDLED_PAPER_LOG.with_name("paper-sim.manifest.json").read_text())
    assert r["frames"] == manifest["frames"] == r["frames_used"]
    assert r["frames_rejected"] == {}
    assert r["control"]["commands"] > 1000
    assert r["control"]["solver_failures"] == 0
    assert 0.0 < r["dead_reckoning"]["rmse_m"] < 3.0
