"""The entry points: ``python -m vehicle_stack`` and the ``vehicle-stack`` console script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import BUNDLED_PAPER_LOG


def test_entry_points_and_exit_codes(tmp_path: Path) -> None:
    """The one subprocess test: ``python -m vehicle_stack`` and the ``vehicle-stack``
    console script, exit code 0 with one JSON object on stdout, 2 with one line on stderr."""
    lines = BUNDLED_PAPER_LOG.read_text().splitlines(keepends=True)[:3000]  # ~19 s of drive
    log = tmp_path / "short.log"
    log.write_text("".join(lines))
    manifest = json.loads(BUNDLED_PAPER_LOG.with_name("paper-sim.manifest.json").read_text())
    for key in ("map", "route"):
        (tmp_path / manifest[key]).write_bytes(
            BUNDLED_PAPER_LOG.with_name(manifest[key]).read_bytes()
        )
    (tmp_path / "short.manifest.json").write_text(json.dumps({**manifest, "log": log.name}))

    ok = subprocess.run(
        [sys.executable, "-m", "vehicle_stack", "replay", str(log), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        # no warning on stderr; the progress lines (a loaded machine may take > 2 s) are
        # tested in test_progress.py
        env={**os.environ, "VEHICLE_STACK_PROGRESS": "0"},
    )
    assert ok.returncode == 0, ok.stderr
    assert ok.stderr == ""
    out = ok.stdout.splitlines()
    assert len(out) == 1
    result = json.loads(out[0])
    assert result["frames"] == result["frames_used"] == 3000
    assert result["control"]["commands"] > 50

    script = Path(sys.executable).parent / "vehicle-stack"
    assert script.is_file()
    bad_config = tmp_path / "bad.toml"
    bad_config.write_text('[mpc]\nhorizon = "five"\n')
    bad = subprocess.run(
        [str(script), "replay", str(log), "--config", str(bad_config), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stdout == ""
    err = bad.stderr.splitlines()
    assert len(err) == 1, bad.stderr
    assert err[0].startswith("vehicle-stack: ") and str(bad_config) in err[0]
    assert "Traceback" not in bad.stderr
