"""What a replay ran and what it did not, and why (stack/what_ran.py): one line each in
the JSON's ``ran`` and on stderr, with or without --json; ``--profile auto`` for a log
without a manifest."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.conftest import REPLAY_DIR, run_cli

GENESIS = (
    Path(__file__).resolve().parents[3]
    / "shared"
    / "data"
    / "canlogs-eldominio"
    / "genesis"
    / "boostloggenesis.log"
)


def _lines(err: str) -> list[str]:
    return [line.removeprefix("vehicle-stack: ") for line in err.splitlines()]


def test_a_full_run_says_so_in_the_json_and_nothing_on_stderr() -> None:
    run = run_cli(["replay", str(REPLAY_DIR / "paper-sim.log"), "--json"])
    assert run.rc == 0 and run.err == ""
    ran = run.json()["ran"]
    assert ran == {
        "estimation": True,
        "map_aided": True,
        "control": True,
        "summary": "ran: estimation (map_odometry) and control (1,166 commands)",
        "lines": [],
    }
    assert "profile_auto" not in run.json()  # the manifest names the profile


@pytest.mark.parametrize("as_json", [True, False])
def test_a_log_without_manifest_is_fingerprinted_and_says_what_did_not_run(
    tmp_path: Path, as_json: bool
) -> None:
    """No manifest: the profile by fingerprint (the stack's own bus), no map, no route:
    estimation by dead reckoning, no control, each said in one line."""
    log = tmp_path / "drive.log"
    shutil.copy(REPLAY_DIR / "paper-sim.log", log)
    run = run_cli(["replay", str(log), *(["--json"] if as_json else [])])
    assert run.rc == 0
    expected = [
        "ran: estimation (dead reckoning); not control",
        "profile auto: vehicle_stack (3 of the 3 ids of the first 5.0 s are its)",
        "no route: no control",
        "no grade map: dead reckoning only (the map_odometry estimator needs --map)",
    ]
    assert _lines(run.err) == expected
    if as_json:
        result = run.json()
        assert result["profile"] == "vehicle_stack" and result["control"]["commands"] == 0
        assert [result["ran"]["summary"], *result["ran"]["lines"]] == expected
        assert result["profile_auto"]["profile"] == "vehicle_stack"
        assert result["profile_auto"]["fits"] is True


def _genesis() -> Path:
    if not GENESIS.exists():
        pytest.skip(f"shared real data not available ({GENESIS} does not exist)")
    return GENESIS


def test_the_genesis_log_says_it_has_no_wheel_speeds() -> None:
    """The real Genesis coupe log (no WHL_SPD11 on its bus): auto picks the closest
    profile, hyundai_genesis, and the user is told what is missing, exit 0."""
    run = run_cli(["replay", str(_genesis()), "--json"])
    assert run.rc == 0
    result = run.json()
    assert result["profile"] == "hyundai_genesis"
    lines = _lines(run.err)
    assert lines[0] == "ran: nothing; not estimation nor control"
    assert lines[1].startswith("profile auto: no profile fits the log; the closest is hyundai_")
    assert "localization only: profile hyundai_genesis has no command message" in lines
    assert "no wheel speeds: message WHL_SPD11 (0x386) never seen in the log" in lines
    assert result["ran"]["lines"] == lines[1:]
    assert result["ran"]["estimation"] is False and result["frames_used"] > 0


def test_the_wrong_profile_warns_with_the_count_of_unknown_ids() -> None:
    run = run_cli(["replay", str(_genesis()), "--profile", "vehicle_stack", "--json"])
    assert run.rc == 0
    result = run.json()
    unknown = result["frames_rejected"]["unknown_id"]
    assert unknown == result["frames"] == 7402
    warning = [line for line in _lines(run.err) if line.startswith("warning:")]
    assert warning == [
        "warning: 7,402 of 7,402 frames (100 %) have ids profile vehicle_stack does not read "
        "(unknown_id): is it the car's profile? (--profile auto picks one by fingerprint)"
    ]
    assert "profile_auto" not in result


def test_the_right_profile_counts_the_unknown_ids_without_doubting_itself() -> None:
    kona = GENESIS.parents[1] / "kona" / "turnonlog.log"
    if not kona.exists():
        pytest.skip(f"shared real data not available ({kona} does not exist)")
    run = run_cli(["replay", str(kona), "--json"])
    assert run.rc == 0 and run.json()["profile"] == "hyundai_kona"
    assert _lines(run.err)[-1] == (
        "warning: 14,888 of 17,173 frames (87 %) have ids profile hyundai_kona does not read "
        "(unknown_id)"
    )


def test_grade_fixes_off_is_velocity_integration_and_says_so(tmp_path: Path) -> None:
    """``grade_fixes = "off"`` on a drive whose wheel speed does resolve the grade: no
    fixes, map odometry's errors are velocity integration's, and one line says why."""
    config = tmp_path / "off.toml"
    config.write_text('[estimator]\ngrade_fixes = "off"\n')
    run = run_cli(["replay", str(REPLAY_DIR / "paper-sim.log"), "--config", str(config), "--json"])
    assert run.rc == 0
    result = run.json()
    assert result["ran"]["lines"] == [
        'grade map not used: estimator.grade_fixes = "off"; velocity integration'
    ]
    assert result["estimation"]["updates"].get("position_fix", 0) == 0
    assert result["ekf"]["rmse_m"] == pytest.approx(result["dead_reckoning"]["rmse_m"])


def test_an_unknown_grade_fixes_value_is_refused(tmp_path: Path) -> None:
    config = tmp_path / "bad.toml"
    config.write_text('[estimator]\ngrade_fixes = "maybe"\n')
    run = run_cli(["replay", str(REPLAY_DIR / "paper-sim.log"), "--config", str(config)])
    assert run.rc == 2
    assert "grade_fixes 'maybe' is not one of auto, on, off" in run.err


def test_the_growing_window_is_said_even_after_it_handed_over(tmp_path: Path) -> None:
    """paper-sim from its bus reference's first fix, no growing fix ever informative
    enough (``grow_min_gain`` near 0): the sliding fixes take over at 800 m, and the run
    still says the window grew from the fix (``grow = "auto"``)."""
    config = tmp_path / "c.toml"
    config.write_text("[estimator.matching]\ngrow_min_gain = 0.0001\n")
    log = str(REPLAY_DIR / "paper-sim.log")
    run = run_cli(["replay", log, "--reference", "bus", "--config", str(config), "--json"])
    assert run.rc == 0, run.err
    result = run.json()
    assert result["estimation"]["updates"].get("start_fix", 0) == 0
    assert result["estimation"]["updates"]["position_fix"] > 0  # the sliding fixes
    grows = "window grows from the reference's first fix (s = "
    assert any(line.startswith(grows) for line in result["ran"]["lines"]), result["ran"]
