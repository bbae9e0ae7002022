"""The acceptance of the foundation: simulate paper-sim, replay it through the whole stack,
and check the replay JSON, determinism, the commands sent and dead reckoning."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import can
import cantools.database
import numpy as np
import pytest
from conftest import (
    BUNDLED_PAPER_LOG,
    DBC_PATH,
    REPLAY_DIR,
    PaperTruth,
    ReplayRun,
    SimulatedLog,
    replay_json,
    simulate_json,
)

from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.messages import CommandMode
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.replay import commands_digest

CFG = Config()
RATE_STEP_N = CFG.safety.rate_limit_n_per_s * CFG.mpc.ts_s  # 5000 N/s * 0.2 s = 1000 N
KEYS = {
    "frames",
    "frames_used",
    "frames_rejected",
    "duration_s",
    "wall_s",
    "realtime_factor",
    "dead_reckoning",
    "control",
    "commands_sha256",
}


# ------------------------------------------------------------------------------ the JSON
def test_replay_json_has_the_documented_keys(paper_replay: ReplayRun) -> None:
    lines = paper_replay.stdout.splitlines()
    assert len(lines) == 1  # exactly one JSON object on stdout
    r = json.loads(lines[0])
    assert r == paper_replay.result
    assert set(r) >= KEYS
    assert set(r["dead_reckoning"]) >= {"rmse_m", "final_error_m", "max_error_m"}
    assert set(r["control"]) >= {
        "commands",
        "solve_us_p50",
        "solve_us_p99",
        "energy_kwh",
        "solver_failures",
        "modes",
    }
    assert isinstance(r["frames_rejected"], dict)
    est = r["estimation"]
    assert set(est) == {"updates", "gated", "no_fix", "inputs_refused", "theta_off_map"}
    assert est["updates"]["position_fix"] > 0  # the matcher located the car on paper-sim
    assert sum(est["gated"].values()) <= sum(est["updates"].values())
    assert len(r["commands_sha256"]) == 64
    int(r["commands_sha256"], 16)


def test_replay_accounts_for_every_frame(paper_replay: ReplayRun, paper_log: SimulatedLog) -> None:
    r = paper_replay.result
    assert r["frames"] == paper_log.result["frames"]
    assert r["frames"] == r["frames_used"] + sum(r["frames_rejected"].values())
    assert r["frames_rejected"] == {}
    assert r["duration_s"] == pytest.approx(paper_log.result["duration_s"], abs=1e-6)
    assert r["wall_s"] > 0.0
    assert r["realtime_factor"] == pytest.approx(r["duration_s"] / r["wall_s"], rel=1e-9)


def test_replay_control_summary(paper_replay: ReplayRun) -> None:
    r = paper_replay.result
    c = r["control"]
    # 5 Hz from the first wheel speed to the end of the log
    assert abs(c["commands"] - r["duration_s"] / CFG.mpc.ts_s) <= 2
    assert c["solver_failures"] == 0
    assert c["modes"] == {"TRACKING": c["commands"]}
    assert 0.0 <= c["solve_us_p50"] <= c["solve_us_p99"]
    # 3 km of driving: positive traction work, bounded by u_max * distance
    assert 0.05 < c["energy_kwh"] < 3000.0 * 3100.0 / 3.6e6


def test_replay_is_deterministic(
    paper_replay: ReplayRun, paper_log: SimulatedLog, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(paper_log.log), "--json"]) == 0
    out = capsys.readouterr().out
    assert len(out.splitlines()) == 1
    again = json.loads(out)
    assert again["commands_sha256"] == paper_replay.result["commands_sha256"]
    assert again["dead_reckoning"] == paper_replay.result["dead_reckoning"]
    assert again["control"]["energy_kwh"] == paper_replay.result["control"]["energy_kwh"]


def test_commands_sha256_is_over_the_command_frames(
    paper_replay: ReplayRun, paper_log: SimulatedLog
) -> None:
    """The hash can be recomputed from the --out-log: time since the first input frame."""
    frames = list(can.LogReader(str(paper_replay.out_log)))
    first = next(iter(can.LogReader(str(paper_log.log))))
    t0_us = round(first.timestamp * 1e6)
    assert commands_digest(frames, t0_us, 0x200) == paper_replay.result["commands_sha256"]
    assert commands_digest(frames, t0_us + 1, 0x200) != paper_replay.result["commands_sha256"]


# ------------------------------------------------------------------------------ simulate
def test_simulate_is_byte_identical_for_a_seed(
    paper_log: SimulatedLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.log"
    argv = ["simulate", "--scenario", "paper-sim", "--seed", "7", "--out", str(out), "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == paper_log.result["frames"]
    assert out.read_bytes() == paper_log.log.read_bytes()
    for side in ("manifest.json", "map.csv", "truth_map.csv", "route.csv"):
        a = (tmp_path / f"x.{side}").read_bytes()
        b = (paper_log.log.parent / f"x.{side}").read_bytes()
        assert a == b, side
    manifest = json.loads((tmp_path / "x.manifest.json").read_text())
    assert manifest["scenario"] == "paper-sim"
    assert manifest["seed"] == 7
    assert manifest["frames"] == result["frames"]


def test_simulate_other_seed_gives_another_log(paper_log: SimulatedLog, tmp_path: Path) -> None:
    out = tmp_path / "x.log"
    result = simulate_json(out, seed=8)
    assert result["seed"] == 8
    assert out.read_bytes() != paper_log.log.read_bytes()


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


# ------------------------------------------------------------------------------ commands
@pytest.fixture(scope="module")
def sent(paper_replay: ReplayRun, db: cantools.database.can.Database) -> dict[int, list]:
    """The stack's frames from --out-log, decoded strictly: id -> [(t, values, data)]."""
    out: dict[int, list] = {}
    for f in can.LogReader(str(paper_replay.out_log)):
        values = db.decode_message(
            f.arbitration_id, bytes(f.data), decode_choices=False, allow_truncated=False
        )
        out.setdefault(f.arbitration_id, []).append((f.timestamp, values, bytes(f.data)))
    return out


def test_only_command_and_status_frames_are_sent(sent: dict[int, list]) -> None:
    assert set(sent) == {0x200, 0x300}


def test_command_frames(
    sent: dict[int, list], paper_replay: ReplayRun, paper_references: References
) -> None:
    cmds = sent[0x200]
    v_top = float(np.max(paper_references.route.v_max_mps))
    assert len(cmds) == paper_replay.result["control"]["commands"]
    limit = CFG.vehicle.u_max_n
    prev = None
    for i, (_t, values, data) in enumerate(cmds):
        assert data[7] == vs_crc8(0x200, data)
        assert values["COUNTER"] == i % 16
        assert abs(values["FORCE_CMD"]) <= limit
        assert values["MODE"] in {int(m) for m in CommandMode}
        assert 0.0 <= values["V_REF"] <= v_top + 0.005
        if prev is not None and values["MODE"] == prev["MODE"] == CommandMode.TRACKING:
            assert abs(values["FORCE_CMD"] - prev["FORCE_CMD"]) <= RATE_STEP_N + 0.5
        prev = values
    forces = np.array([v["FORCE_CMD"] for _, v, _ in cmds])
    assert forces.max() > 500.0 and forces.min() < -500.0  # it both drives and brakes
    # 5 Hz: 0.2 s apart on average, never closer than one input period less
    t = np.array([c[0] for c in cmds])
    dt = np.diff(t)
    assert dt.mean() == pytest.approx(0.2, abs=1e-3)
    assert dt.min() > 0.18 and dt.max() < 0.22


def test_status_frames(sent: dict[int, list], paper_log: SimulatedLog) -> None:
    status = sent[0x300]
    t = np.array([s[0] for s in status])
    assert np.diff(t).mean() == pytest.approx(1.0, abs=0.01)
    s_est = [v["S_EST"] for _, v, _ in status]
    for i, (_t, values, data) in enumerate(status):
        assert data[7] == vs_crc8(0x300, data)
        assert values["COUNTER"] == i % 16
        assert values["FAULT_FLAGS"] == 0
    assert s_est[-1] == pytest.approx(paper_log.result["distance_m"], abs=30.0)
    assert np.all(np.diff(s_est) >= -1.0)  # the position estimate never goes far back


# ------------------------------------------------------------------------------ estimation
def _independent_dead_reckoning(log: Path) -> tuple[list[float], dict[str, float]]:
    """Velocity integration of the mean wheel speed (trapezoid), extrapolated at constant
    speed to each reference frame, against REF_DISTANCE: errors and their summary."""
    db = cantools.database.load_file(str(DBC_PATH), strict=True)
    t0 = None
    s = v = t_last = None
    errors: list[float] = []
    for f in can.LogReader(str(log)):
        us = round(f.timestamp * 1e6)
        t0 = us if t0 is None else t0
        t = (us - t0) * 1e-6
        values = db.decode_message(f.arbitration_id, bytes(f.data), decode_choices=False)
        if f.arbitration_id == 0x100:
            v_m = 0.25 * sum(values[f"WHEEL_SPEED_{w}"] for w in ("FL", "FR", "RL", "RR"))
            if t_last is None:
                s = 0.0
            else:
                s += 0.5 * (v + v_m) * (t - t_last)
            v, t_last = v_m, t
        elif f.arbitration_id == 0x120 and t_last is not None and values["REF_VALID"]:
            errors.append(s + v * (t - t_last) - values["REF_DISTANCE"])
    e = np.asarray(errors)
    return errors, {
        "rmse_m": float(np.sqrt(np.mean(e * e))),
        "final_error_m": float(abs(e[-1])),
        "max_error_m": float(np.max(np.abs(e))),
    }


def test_dead_reckoning_errors_match_an_independent_integration(
    paper_replay: ReplayRun, paper_log: SimulatedLog
) -> None:
    errors, expected = _independent_dead_reckoning(paper_log.log)
    assert len(errors) > 2000  # 10 Hz over 233 s
    got = paper_replay.result["dead_reckoning"]
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-6), key


def test_dead_reckoning_rmse_is_sane(paper_replay: ReplayRun, paper_truth: PaperTruth) -> None:
    """Velocity integration drifts as a random walk of the wheel-speed noise (plus the
    tire-radius scale error): RMSE over the drive about (sigma/2) sqrt(dt T / 2), 0.76 m
    for paper-sim's documented 1.0 m/s per wheel (the paper's 0.83 m)."""
    dr = paper_replay.result["dead_reckoning"]
    assert 0.0 < dr["rmse_m"] < 3.0
    assert dr["rmse_m"] <= dr["max_error_m"]
    assert dr["final_error_m"] <= dr["max_error_m"]
    assert all(math.isfinite(v) for v in dr.values())
    sensors = paper_truth.scenario.sensors
    duration = paper_replay.result["duration_s"]
    walk = 0.5 * sensors.wheel_noise_std_mps * math.sqrt(duration / sensors.wheel_rate_hz / 2)
    s = paper_truth.truth.s
    scale = float(np.mean(sensors.tire_radius_error)) * float(np.sqrt(np.mean(s * s)))
    expected = math.hypot(walk, scale)
    assert 0.2 * expected < dr["rmse_m"] < 3.0 * expected


# ------------------------------------------------------------------------------ entry points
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


def test_a_bounded_history_keeps_memory_flat_and_the_metrics_equal() -> None:
    """A live run keeps only the last commands, solve times and reference errors; its
    running metrics (RMSE, final, max error, counts) equal those of a replay keeping all."""
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import load_route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    log = REPLAY_DIR / "paper-sim.log"
    manifest = read_manifest(log)
    gm = load_grade_map(REPLAY_DIR / manifest["map"])
    refs = References(load_route(REPLAY_DIR / manifest["route"]), gm, None)
    codec = Codec(load_profile("vehicle_stack"))
    full = Pipeline(Config(), codec, gm, refs)
    bounded = Pipeline(Config(), codec, gm, refs, history=50)
    for frame in read_log(log):
        if frame.timestamp - 1.78e9 > 60.0:
            break
        sent = [full.process(frame), bounded.process(frame)]
        a, b = ([(m.timestamp, m.arbitration_id, bytes(m.data)) for m in out] for out in sent)
        assert a == b
    assert len(bounded.commands) == len(bounded.solve_ns) == 50
    assert len(bounded.ekf_errors.errors) == 50
    assert bounded.n_commands == full.n_commands == len(full.commands) > 250
    assert bounded.ekf_errors.summary() == full.ekf_errors.summary()
    assert bounded.dr_errors.summary() == full.dr_errors.summary()
    key = [
        [(c.t, c.force_n, c.mode, c.v_mps) for c in cs] for cs in (bounded.commands, full.commands)
    ]
    assert key[0] == key[1][-50:]  # the last ones (solve_us is wall time: not compared)


def _paper_pipeline():
    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import load_route
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.stack.replay import read_manifest

    manifest = read_manifest(REPLAY_DIR / "paper-sim.log")
    gm = load_grade_map(REPLAY_DIR / manifest["map"])
    refs = References(load_route(REPLAY_DIR / manifest["route"]), gm, None)
    return Pipeline(Config(), Codec(load_profile("vehicle_stack")), gm, refs)


def _commands_of(frames: list[can.Message]) -> list[tuple[float, bytes]]:
    pipeline = _paper_pipeline()
    out = []
    for f in frames:
        out += [
            (m.timestamp, bytes(m.data)) for m in pipeline.process(f) if m.arbitration_id == 0x200
        ]
    return out


@pytest.mark.parametrize("ahead_s", [3.0, 1e4])
def test_one_frame_far_ahead_does_not_move_the_clock(ahead_s: float) -> None:
    """A wheel frame (valid) and an unknown frame stamped far ahead are rejected
    (``timestamp_ahead``) and change no command: they never move the clock."""
    from vehicle_stack.io.logs import read_log

    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        if f.timestamp - 1.78e9 > 30.0:
            break
        frames.append(f)
    bogus = next(f for f in frames[2000:2200] if f.arbitration_id == 0x100)
    late = can.Message(timestamp=bogus.timestamp + ahead_s, arbitration_id=0x100, data=bogus.data)
    unknown = can.Message(timestamp=bogus.timestamp + ahead_s, arbitration_id=0x7FF, data=b"1")
    dirty = [*frames[:3000], late, *frames[3000:4000], unknown, *frames[4000:]]
    assert _commands_of(dirty) == _commands_of(frames)


def test_a_real_silence_is_a_gap_after_the_frames_agree() -> None:
    """All frames missing for 8 s (a paused logger): the first CLOCK_STEP_FRAMES after it
    are held back, then the clock jumps (a gap) and the estimate bridges it."""
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.stack.clock import CLOCK_STEP_FRAMES

    frames = []
    for f in read_log(REPLAY_DIR / "paper-sim.log"):
        t = f.timestamp - 1.78e9
        if t > 60.0:
            break
        if not 30.0 <= t < 38.0:
            frames.append(f)
    pipeline = _paper_pipeline()
    for f in frames:
        pipeline.process(f)
    assert pipeline.rejected["timestamp_ahead"] == CLOCK_STEP_FRAMES
    assert pipeline.frame_clock.gaps == pipeline.frame_clock.steps == 1
    summary = pipeline.ekf_errors.summary()
    assert summary["max_error_m"] < 20.0  # bridged, not dropped (8 s at 15 m/s = 120 m)
