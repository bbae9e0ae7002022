"""Telemetry: schemas, the Zenoh publisher, the MCAP recorder (another process), replay
--record and the report. Real Zenoh sessions on loopback ports free per test, multicast
scouting off; MCAP read back with the official ``mcap`` reader."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
import jsonschema
import pytest
import zenoh
from mcap.reader import make_reader

from tests.conftest import REPLAY_DIR, ReplayRun, SimulatedLog, make_pipeline, replay_json
from tests.test_deploy import layout_paths
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config, MpcConfig, TelemetryConfig, load_config
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import read_log
from vehicle_stack.messages import Acceleration, WheelSpeeds
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.live import run_loop
from vehicle_stack.telemetry.publisher import TelemetryPublisher, make_publisher
from vehicle_stack.telemetry.recorder import Recorder, read_mcap, read_mcap_tolerant
from vehicle_stack.telemetry.report import make_report
from vehicle_stack.telemetry.schemas import SCHEMAS, TOPICS, key_expr, to_payload
from vehicle_stack.telemetry.session import RecordedRun
from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint, zenoh_config

DESIGN_TOPICS = {
    "measurement/wheel_speed",
    "measurement/imu",
    "estimate",
    "reference",
    "command",
    "health",
}


# ------------------------------------------------------------------------------ schemas
def test_every_stage_message_matches_its_schema(codec: Codec, paper_references: References) -> None:
    """60 s of the bundled paper-sim drive through the pipeline: every published message
    is valid JSON (no NaN) and valid against its topic's schema."""
    for schema in SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(schema)
    got: list[tuple[str, object]] = []
    pipeline = make_pipeline(Config(), codec, paper_references)
    pipeline.publish = lambda topic, msg: got.append((topic, msg))
    for frame in read_log(REPLAY_DIR / "paper-sim.log"):
        pipeline.process(frame)
        if pipeline.clock > 60.0:
            break
    topics = {t for t, _ in got}
    assert DESIGN_TOPICS <= topics <= set(TOPICS)
    validators = {t: jsonschema.Draft202012Validator(s) for t, s in SCHEMAS.items()}
    for topic, msg in got:
        payload = to_payload(msg)
        text = json.dumps(payload, allow_nan=False)
        validators[topic].validate(json.loads(text))
        assert payload["t_ns"] == round(payload["t"] * 1e9)
    est = next(to_payload(m) for t, m in got if t == "estimate")
    assert est["mode"] == "MAP_ODOMETRY" and est["sigma_s_m"] is not None
    cmd = next(to_payload(m) for t, m in got if t == "command")
    assert cmd["force_max_n"] == 3000.0 and cmd["solver_status"]
    assert key_expr("sim", "command") == "vehicle/sim/command"


def test_config_has_a_telemetry_section(tmp_path: Path) -> None:
    cfg = tmp_path / "stack.toml"
    cfg.write_text('[telemetry]\nenabled = false\nconnect = ["tcp/10.0.0.2:7447"]\n')
    tel = load_config(cfg).telemetry
    assert not tel.enabled and tel.connect == ("tcp/10.0.0.2:7447",)
    with pytest.raises(ValueError):
        TelemetryConfig(flush_s=2.0)


# ---------------------------------------------------------------------------- publisher
def test_missing_peer_and_full_queue_never_block() -> None:
    """Publishing into nothing is fine; a full queue drops and counts, never waits."""
    pub = TelemetryPublisher("t", connect=[free_tcp_endpoint()], queue_size=4)
    worst = 0.0
    for i in range(2000):
        t0 = time.perf_counter()
        pub.publish("measurement/imu", Acceleration(i * 0.01, 0.1))
        worst = max(worst, time.perf_counter() - t0)
    pub.close()
    assert pub.dropped > 0
    assert pub.dropped + pub.count == 2000
    assert worst < 0.05  # no call waited on Zenoh (a put is ~10 us; generous for CI)
    pub.publish("measurement/imu", Acceleration(0.0, 0.0))  # after close: a no-op


# ----------------------------------------------------------------------- recorder, lossless
def _publish_paced(pub: TelemetryPublisher, n: int, rate_hz: float) -> None:
    """Message i: wheel speeds (even i) or IMU (odd i) with i in a field, at rate_hz."""
    start = time.perf_counter()
    for i in range(n):
        delay = start + i / rate_hz - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t = i / rate_hz
        if i % 2 == 0:
            pub.publish("measurement/wheel_speed", WheelSpeeds(t, float(i), 0.0, 0.0, 0.0))
        else:
            pub.publish("measurement/imu", Acceleration(t, float(i)))


def _lossless(tmp_path: Path, seconds: float) -> None:
    n = round(200 * seconds)
    out = tmp_path / "lossless.mcap"
    run = RecordedRun(out, "test", TelemetryConfig(), lossless=False)
    # A second Zenoh session with its own listen and connect endpoints (as if on a
    # second computer) receives the telemetry too.
    second: list[str] = []
    other = zenoh.open(zenoh_config(listen=[free_tcp_endpoint()], connect=[run.endpoint]))
    sub = other.declare_subscriber("vehicle/**", lambda s: second.append(str(s.key_expr)))
    try:
        assert run.publisher.wait_matched(10.0)
        time.sleep(0.2)  # the second session's subscription to arrive too
        _publish_paced(run.publisher, n, 200.0)
        result = run.finish()
    finally:
        sub.undeclare()
        other.close()
        if run.proc.poll() is None:  # a failure above: leave no recorder behind
            run.proc.kill()
            run.publisher.close(drain=False)
    assert result["publish_dropped"] == 0 and result["recorder_dropped"] == 0
    assert result["published"] == result["messages"] == n
    msgs = list(read_mcap(out))
    assert len(msgs) == n
    seq = [
        m.json()["fl"] if m.topic.endswith("wheel_speed") else m.json()["a_sensor"] for m in msgs
    ]
    assert seq == [float(i) for i in range(n)]  # every message once, in order
    assert [m.log_time for m in msgs] == [round(i / 200.0 * 1e9) for i in range(n)]
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == n
        assert {c.topic for c in summary.channels.values()} == {
            "vehicle/test/measurement/wheel_speed",
            "vehicle/test/measurement/imu",
        }
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert len(second) == n


def test_recorder_is_lossless_at_200_per_s(tmp_path: Path) -> None:
    _lossless(tmp_path, 10.0)


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("VEHICLE_STACK_LONG_TESTS") != "1",
    reason="60 s: run with VEHICLE_STACK_LONG_TESTS=1 (the suite stays under ~5 min)",
)
def test_recorder_is_lossless_at_200_per_s_for_60_s(tmp_path: Path) -> None:
    _lossless(tmp_path, 60.0)


def test_kill_9_keeps_everything_up_to_the_last_flush(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    run = RecordedRun(out, "test", TelemetryConfig(), lossless=False, flush_s=0.2)
    try:
        assert run.publisher.wait_matched(10.0)
        _publish_paced(run.publisher, 1000, 2000.0)
        run.publisher.drain()
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            stats = run.recorder_stats()
            if stats is not None and stats["written"] == 1000:
                break
            time.sleep(0.05)
        time.sleep(0.6)  # past the flush period
        os.kill(run.proc.pid, signal.SIGKILL)
        run.proc.wait()
    finally:
        run.publisher.close(drain=False)
    msgs = read_mcap_tolerant(out)
    assert [m.log_time for m in msgs] == [round(i / 2000.0 * 1e9) for i in range(1000)]
    # a file cut in the middle of a record is read up to that record
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(out.read_bytes()[: out.stat().st_size - 7])
    assert 0 < len(read_mcap_tolerant(cut)) <= 1000


def test_recorder_exit_json_on_sigterm(tmp_path: Path) -> None:
    out = tmp_path / "empty.mcap"
    run = RecordedRun(out, "test", TelemetryConfig())
    run.proc.send_signal(signal.SIGTERM)
    stdout, _ = run.proc.communicate(timeout=20)
    run.publisher.close()
    assert run.proc.returncode == 0
    assert json.loads(stdout) == {
        "messages": 0,
        "topics": {},
        "dropped": 0,
        "missed": 0,
        "gaps": [],
        "out": str(out),
        "files": [str(out)],
    }
    assert list(read_mcap(out)) == []


# ------------------------------------------------------------------ replay --record, report
def test_replay_record_holds_every_published_message(
    tmp_path: Path, paper_log: SimulatedLog, paper_replay: ReplayRun
) -> None:
    out = tmp_path / "run.mcap"
    result = replay_json(paper_log.log, "--record", str(out))
    rec = result["recording"]
    assert result["mcap"] == str(out)
    assert rec["messages"] == rec["published"] == len(list(read_mcap(out))) > 0
    assert rec["publish_dropped"] == rec["recorder_dropped"] == 0
    assert {k.removeprefix("vehicle/sim/") for k in rec["topics"]} >= DESIGN_TOPICS
    assert rec["topics"]["vehicle/sim/command"] == result["control"]["commands"]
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


def test_report_rejects_a_non_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from vehicle_stack.cli import main

    bad = tmp_path / "bad.mcap"
    bad.write_text("not mcap")
    assert main(["report", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert "bad.mcap" in capsys.readouterr().err


def test_recorder_rotates_files_by_size(tmp_path: Path) -> None:
    """In-process recorder (the same class the command runs): every file is finished with
    its summary, and the files together hold every message once, in order."""
    endpoint = free_tcp_endpoint()
    pub = TelemetryPublisher("test", listen=[endpoint])
    rec = Recorder(tmp_path / "long.mcap", connect=[endpoint], flush_s=0.1, rotate_mb=0.005)
    writer = threading.Thread(target=rec.run)
    writer.start()
    try:
        assert pub.wait_matched(10.0)
        _publish_paced(pub, 3000, 3000.0)
        pub.drain()
        deadline = time.monotonic() + 10.0
        while rec.received < 3000 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        rec.stop()
        writer.join()
        pub.close()
    assert len(rec.files) >= 3 and rec.files[1].name == "long.001.mcap"
    times: list[int] = []
    for f in rec.files:
        with f.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics is not None
        msgs = list(read_mcap(f))
        assert summary.statistics.message_count == len(msgs)
        times += [m.log_time for m in msgs]
    assert times == [round(i / 3000.0 * 1e9) for i in range(3000)]


def test_telemetry_can_be_turned_off(tmp_path: Path) -> None:
    off = Config(telemetry=TelemetryConfig(enabled=False))
    assert make_publisher(off) is None
    # the health log still works without Zenoh: one JSON line per health message
    log = tmp_path / "health.jsonl"
    only_log = make_publisher(off, log)
    assert only_log is not None and only_log.query("vehicle/**") == []
    only_log.publish("health", {"t": 1.5, "state": "RUNNING"})
    only_log.publish("measurement/imu", Acceleration(1.5, 0.0))  # not a health topic
    only_log.close()
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert lines == [
        {
            "topic": "health",
            "payload": {
                "t": 1.5,
                "state": "RUNNING",
                "t_ns": 1_500_000_000,
                "telemetry_dropped": 0,
            },
        }
    ]
    with pytest.raises(InputError, match="health log"):
        make_publisher(off, tmp_path / "no" / "such" / "dir" / "h.jsonl")
    tel = TelemetryConfig(listen=(free_tcp_endpoint(),))
    pub = make_publisher(Config(telemetry=tel))
    assert pub is not None
    pub.close()


# ------------------------------------------------------ the control loop and the recorder
LATENCY_RUN_S = 6.0


def _live_loop_latency(
    tmp_path: Path, codec: Codec, refs: References, recorder: str
) -> dict[str, Any]:
    """The live loop on a virtual bus (paper-sim frames at their real pace, control at
    20 Hz for more samples) publishing to Zenoh; ``recorder``: "live" (a ``vehicle-stack
    record`` process), "absent" (nobody subscribed) or "killed" (kill -9 half way)."""
    endpoint = free_tcp_endpoint()
    config = Config(
        mpc=MpcConfig(ts_s=0.05),
        telemetry=TelemetryConfig(listen=(endpoint,)),
        status_period_s=1000.0,  # the health never takes the latency window: all samples
    )
    pub = make_publisher(config)
    assert pub is not None
    proc = None
    out = tmp_path / f"{recorder}.mcap"
    if recorder != "absent":
        cmd = [sys.executable, "-m", "vehicle_stack", "record", "--out", str(out)]
        cmd += ["--connect", endpoint, "--flush-s", "0.2"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        assert pub.wait_matched(30.0)
    pipeline = make_pipeline(config, codec, refs)
    pipeline.publish = pub.publish
    channel = f"vs-latency-{recorder}"
    stack_bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    loop = threading.Thread(target=run_loop, args=(stack_bus, pipeline, stop))
    loop.start()
    frames = list(read_log(REPLAY_DIR / "paper-sim.log"))
    t0 = frames[0].timestamp
    start = time.perf_counter()
    killed = False
    try:
        for f in frames:
            rel = f.timestamp - t0
            if rel >= LATENCY_RUN_S:
                break
            if recorder == "killed" and not killed and rel >= LATENCY_RUN_S / 2:
                assert proc is not None
                os.kill(proc.pid, signal.SIGKILL)
                killed = True
            delay = start + rel - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            peer.send(f)
    finally:
        stop.set()
        loop.join(timeout=10)
        stack_bus.shutdown()
        peer.shutdown()
        pub.close(drain=recorder == "live")
        if proc is not None:
            if recorder == "live":
                proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
    lat = pipeline.health_windows.loop_latency.take()
    return {
        **lat,
        "commands": len(pipeline.commands),
        "submitted": pub.submitted,
        "published": pub.count,
        "dropped": pub.dropped,
        "recorded": len(read_mcap_tolerant(out)) if proc is not None else 0,
    }


def test_control_loop_is_not_slower_with_the_recorder_dead_or_absent(
    tmp_path: Path, codec: Codec, paper_references: References
) -> None:
    """Loop latency (rx timestamp to the command handed to the bus) with a live recorder,
    with none, and with the recorder killed -9 half way: the same (the publisher's queue
    is the only coupling; what cannot go out is dropped and counted)."""
    runs = {
        r: _live_loop_latency(tmp_path, codec, paper_references, r)
        for r in ("live", "absent", "killed")
    }
    print(json.dumps(runs))  # the figures (pytest -s)
    live = runs["live"]
    for name, r in runs.items():
        assert r["n"] >= 0.8 * LATENCY_RUN_S / 0.05, (name, r)
        assert r["published"] <= r["submitted"]  # (dropped ones are not submitted)
        # measured (2 shared cores, two runs): p50 0.9-1.1 ms, p99 1.8-5.8 ms in every mode
        assert r["p50_us"] < 10 * live["p50_us"] + 1000.0, (name, r, live)
        assert r["p99_us"] < 100_000.0, (name, r)
    assert live["recorded"] == live["published"] and live["dropped"] == 0
    killed = runs["killed"]
    assert 0 < killed["recorded"] < killed["submitted"]  # up to its last flush
