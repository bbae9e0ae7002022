"""Log-driven runs of the whole stack, and their metrics (the ``replay`` JSON keys)."""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from vehicle_stack.can.bus import BusMonitor, link_probe, send_frames
from vehicle_stack.can.fingerprint import Fingerprint, bundled_candidates, fingerprint
from vehicle_stack.config import AUTO_PROFILE, Config, load_config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.io.logs import log_stem, read_log, write_log
from vehicle_stack.model.vehicle import traction_energy_kwh
from vehicle_stack.stack.build import StackInputs, build_pipeline, load_inputs, load_reference
from vehicle_stack.stack.clock import MAX_GAP_S, FrameClock, valid_timestamp
from vehicle_stack.stack.evaluation import Reference, ReferenceOptions
from vehicle_stack.stack.what_ran import ran_block


def manifest_path(log: Path) -> Path:
    stem = log_stem(log)
    return stem.with_name(stem.name + ".manifest.json")


def read_manifest(log: Path) -> dict[str, Any]:
    """The manifest beside a simulated or bundled log ({} when there is none)."""
    path = manifest_path(log)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: unreadable manifest: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: manifest must be a JSON object")
    return data


@dataclass(frozen=True, kw_only=True)
class ReplayInputs(StackInputs):
    """The stack's inputs for a log, and the log."""

    log: Path
    profile: str  # as given (a name or a path), or the fingerprint's pick
    files: dict[str, str | None]  # where map, route and plan came from (None: not given)
    fingerprint: Fingerprint | None = None  # how ``auto`` picked the profile


def resolve_inputs(
    log: Path,
    config: Config,
    profile: str | None = None,
    map_path: Path | None = None,
    route_path: Path | None = None,
    plan_path: Path | None = None,
    skip_bad: bool = False,
) -> ReplayInputs:
    """Explicit options first, then the log's manifest, then nothing; the profile last
    from the config, where ``auto`` (the default) picks it by the log's fingerprint
    (``can/fingerprint.py``: its first seconds)."""
    manifest = read_manifest(log)
    base = manifest_path(log).parent

    def from_manifest(key: str) -> Path | None:
        value = manifest.get(key)
        return base / value if isinstance(value, str) else None

    map_path = map_path or from_manifest("map")
    route_path = route_path or from_manifest("route")
    plan_path = plan_path or from_manifest("plan")
    profile = profile or str(manifest.get("profile", config.profile))
    fp = None
    if profile == AUTO_PROFILE:
        fp = fingerprint(read_log(log, skip_bad=skip_bad), bundled_candidates())
        profile = fp.best.profile
    inputs = load_inputs(profile, map_path, route_path, plan_path)
    return ReplayInputs(
        codec=inputs.codec,
        profile=profile,
        grade_map=inputs.grade_map,
        route=inputs.route,
        plan=inputs.plan,
        log=log,
        files={
            "map": str(map_path) if map_path else None,
            "route": str(route_path) if route_path else None,
            "plan": str(plan_path) if plan_path else None,
        },
        fingerprint=fp,
    )


def commands_digest(frames: list[can.Message], t0_us: int, command_id: int | None) -> str:
    """sha256 over the command frames: time since the first input frame (us), id, data."""
    h = hashlib.sha256()
    for f in frames:
        if f.arbitration_id == command_id:
            rel = round(f.timestamp * 1e6) - t0_us
            h.update(f"{rel} {f.arbitration_id:X} {bytes(f.data).hex()}\n".encode())
    return h.hexdigest()


def paced(frames: Iterable[can.Message], clock: FrameClock) -> Iterator[can.Message]:
    """The frames at their log times (``--realtime``), handed on as the pipeline takes them.

    Written here instead of python-can's ``MessageSync``: one stamp far ahead makes that
    sleep up to its ``skip`` (60 s) and then pace nothing for the rest of the log (every
    later frame is behind the bogus one). Here a frame is waited for at most MAX_GAP_S
    past the pipeline's own clock, which only frames that pass their checks move; after a
    clock step (a confirmed jump or step back, ``FrameClock.steps``) pacing starts
    again from the next frame, so a pause of the log longer than MAX_GAP_S plays as
    about MAX_GAP_S."""
    origin: tuple[float, float] | None = None  # (log time, perf_counter) of the pacing
    steps = clock.steps
    for frame in frames:
        ts = frame.timestamp
        if valid_timestamp(ts):
            if origin is None or clock.steps != steps:
                origin, steps = (float(ts), time.perf_counter()), clock.steps
            now = clock.log_now()
            target = float(ts) if now is None else min(float(ts), now + MAX_GAP_S)
            wait = origin[1] + (target - origin[0]) - time.perf_counter()
            if wait > 1e-4:
                time.sleep(wait)
        yield frame


def _percentile_us(ns: Sequence[int], q: float) -> float:
    return float(np.percentile(np.asarray(ns) / 1e3, q)) if ns else 0.0


def estimation_counts(est: Estimator) -> dict[str, Any]:
    """What the estimator did with its inputs: updates and gated ones by measurement,
    position fixes the profile matcher gave none for (by reason), inputs refused."""
    matcher = est.matcher
    return {
        "updates": dict(sorted(est.updates.items())),
        "gated": dict(sorted(est.gated.items())),
        "no_fix": dict(sorted(matcher.rejected.items())) if matcher is not None else {},
        "inputs_refused": dict(sorted(est.rejected.items())),
        "theta_off_map": est.left_map,
    }


def run_replay(
    inputs: ReplayInputs,
    config: Config,
    out_log: Path | None = None,
    skip_bad: bool = False,
    record: Path | None = None,
    progress: Callable[[int], None] | None = None,
    realtime: bool = False,
    bus: can.BusABC | None = None,
    phase: Callable[[str], None] | None = None,
    reference: Reference | None = None,
) -> dict[str, Any]:
    """Feed the log through the pipeline; return the replay JSON.

    As fast as possible by default; ``realtime`` paces the frames at their recorded times
    (``paced``), for hardware in the loop. Either way the clock is the
    frames' own log time, so both give the same commands. ``bus``: the stack's output
    frames (commands, status) are sent on it as they come, as live (``bus.send_frames``:
    nothing while the bus is down, failures counted; the ``bus`` block of the JSON);
    ``out_log`` writes them to a log at the end.
    ``record``: publish the stage messages through Zenoh on loopback to a recorder
    process writing this MCAP (``mcap`` key of the JSON). ``progress(frames)`` is called
    every 10,000 frames; ``phase(text)`` names the step after the frames (the recorder's
    finish). ``reference``: the position reference of ``--reference`` (``reference`` key;
    a file that does not overlap the log is an InputError at the end)."""
    recorded = None
    if record is not None:
        from vehicle_stack.telemetry.session import RecordedRun

        vehicle_id = config.topic_id(inputs.codec.profile.name)
        recorded = RecordedRun(record, vehicle_id, config.telemetry)
    publish = recorded.publisher.publish if recorded is not None else None
    pipeline = build_pipeline(config, inputs, publish=publish, reference=reference)
    if recorded is not None:  # MCAP log times in the log's own time
        recorded.publisher.time_base_us = lambda: pipeline.frame_clock.t0_us
    codec = pipeline.codec
    sent: list[can.Message] = []
    monitor = BusMonitor(link=link_probe(bus)) if bus is not None else None
    first = last = None
    log_frames = read_log(inputs.log, skip_bad=skip_bad)
    frames: Iterable[can.Message] = (
        paced(log_frames, pipeline.frame_clock) if realtime else log_frames
    )
    wall0 = time.perf_counter()
    try:
        for frame in frames:
            if first is None:
                first = frame.timestamp
            last = frame.timestamp
            out = pipeline.process(frame)
            if bus is not None and monitor is not None:
                monitor.update(time.monotonic())
                send_frames(bus, out, monitor, time.time)
            sent.extend(out)
            if progress is not None and pipeline.frames % 10_000 == 0:
                progress(pipeline.frames)
    except BaseException:
        if recorded is not None:
            recorded.finish()
        raise
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(pipeline.frames)
    if recorded is not None and phase is not None:
        phase("waiting for the recorder to write everything")
    mcap = recorded.finish() if recorded is not None else None
    if reference is not None:
        reference.check_overlap(pipeline.frame_clock)
    if out_log is not None:
        write_log(out_log, sent)
    duration = float(last - first) if first is not None and last is not None else 0.0
    cmd_id = (
        codec.messages[codec.profile.command.message].frame_id if codec.profile.command else None
    )
    commands = pipeline.control.commands
    ts = config.mpc.ts_s
    energy = traction_energy_kwh([c.force_n for c in commands], [c.v_mps for c in commands], ts)
    modes = Counter(c.mode.name for c in commands)
    result: dict[str, Any] = {
        "log": str(inputs.log),
        "profile": inputs.profile,
        "input_limits": codec.input_limits().as_dict(),
        "inputs": inputs.files,
        "frames": pipeline.frames,
        "frames_used": pipeline.used,
        "frames_rejected": dict(sorted(pipeline.rejected.items())),
        "duration_s": duration,
        "wall_s": wall,
        "realtime_factor": duration / wall if wall > 0 else 0.0,
        "estimator": config.estimator.kind,
        "ekf": pipeline.ekf_errors.summary(),
        "dead_reckoning": pipeline.dr_errors.summary(),
        "estimation": estimation_counts(pipeline.estimator),
        "control": {
            "commands": len(commands),
            "solve_us_p50": _percentile_us(pipeline.control.solve_ns, 50),
            "solve_us_p99": _percentile_us(pipeline.control.solve_ns, 99),
            "solver_failures": pipeline.control.solver_failures,
            "energy_kwh": energy,
            "modes": dict(sorted(modes.items())),
        },
        "commands_sha256": commands_digest(sent, pipeline.frame_clock.t0_us or 0, cmd_id),
        "counter_gaps": dict(sorted(pipeline.rx.counter_gaps.items())),
        "timestamp_gaps": pipeline.frame_clock.gaps,
        "records_skipped": len(log_frames.skipped),
        "ran": ran_block(pipeline, [inputs.fingerprint.line()] if inputs.fingerprint else []),
    }
    if inputs.fingerprint is not None:
        result["profile_auto"] = inputs.fingerprint.json()
    if log_frames.skipped:
        result["skipped_records"] = [
            {"record": r.record, "line": r.line, "reason": r.reason}
            for r in log_frames.skipped[:20]
        ]
    if reference is not None:
        result["reference"] = reference.summary()
    if realtime:
        result["realtime"] = True
    if bus is not None and monitor is not None:
        result["bus"] = {"channel": str(bus.channel_info), **monitor.snapshot(time.monotonic())}
    if out_log is not None:
        result["out_log"] = str(out_log)
    if mcap is not None:
        result["mcap"] = mcap.pop("path")
        result["recording"] = mcap
    return result


def replay_log(
    log: Path,
    config_path: Path | None = None,
    profile: str | None = None,
    map_path: Path | None = None,
    route_path: Path | None = None,
    plan_path: Path | None = None,
    out_log: Path | None = None,
    skip_bad: bool = False,
    record: Path | None = None,
    progress: Callable[[int], None] | None = None,
    realtime: bool = False,
    bus: can.BusABC | None = None,
    phase: Callable[[str], None] | None = None,
    reference: ReferenceOptions | None = None,
) -> dict[str, Any]:
    """``vehicle-stack replay LOG``: the config, the inputs (options, then the log's
    manifest) and ``run_replay``; the one function behind ``replay``, ``demo`` and each
    task of ``fleet replay``."""
    read_log(log)  # a missing or empty log is reported before anything else
    config = load_config(config_path)
    inputs = resolve_inputs(log, config, profile, map_path, route_path, plan_path, skip_bad)
    ref = load_reference(reference, config, inputs, inputs.files["map"])
    return run_replay(
        inputs,
        config,
        out_log=out_log,
        skip_bad=skip_bad,
        record=record,
        progress=progress,
        realtime=realtime,
        bus=bus,
        phase=phase,
        reference=ref,
    )
