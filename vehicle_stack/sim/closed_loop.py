"""Closed loop: the plant and sensors of ``sim/`` with the whole stack in the loop.

At each plant step (100 Hz) the sensor frames that fall due are encoded exactly as
``sim/run.py`` encodes them (the same Codec, counters and checksums) and fed, in timestamp
order, to the same ``Pipeline`` object replay uses (estimator, plan lookup, MPC, safety
gate). The command frames it returns are decoded like a vehicle would (checksum and
rolling counter checked; a bad frame is counted and not applied) and their force is held
from the first plant step that starts at or after the frame's timestamp (zero-order hold
at the plant rate).

The controller's position is the stack's estimate. For experiments it can come instead
from the truth (s and v of the plant), from the truth shifted by an offset (the paper's
"60 m ahead"), or from velocity integration of the wheel speeds: only the position the
controller sees is replaced; the estimator, the reference-unit evaluation and the status
frames are untouched. The truth is otherwise used only for the metrics.

Sensor noise is drawn sample by sample from generators seeded by the scenario's seed (one
per sensor stream), so a run is deterministic, but not the same draw as the open-loop
``simulate`` of the same seed (that draws each stream as one vector after the drive).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import can
import numpy as np
import numpy.typing as npt

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_plan, load_route, save_plan
from vehicle_stack.messages import CommandMode, Estimate
from vehicle_stack.model.vehicle import traction_energy_kwh
from vehicle_stack.planning import dp
from vehicle_stack.planning.reference import Plan
from vehicle_stack.sim import bus_layout as bus
from vehicle_stack.sim.faults import Delivery, Fault, FaultInjector
from vehicle_stack.sim.plant import grade_lookup, plant_step
from vehicle_stack.sim.run import PLANT_DT, steps_per_sample
from vehicle_stack.sim.scenarios import (
    SCENARIOS,
    Scenario,
    _hilly_sensors,
    _omaha_road,
    build_scenario,
    survey_map,
)
from vehicle_stack.sim.sensors import accelerometer, wheel_speeds
from vehicle_stack.stack.build import StackInputs, build_pipeline
from vehicle_stack.stack.pipeline import Pipeline, PositionSource

Array = npt.NDArray[np.float64]
POSITION_SOURCES = ("estimate", "truth", "dead_reckoning")
URBAN_ROUTE = "urban-12km"
DEFAULT_GAMMA = 10.0
STOP_NEAR_END_M = 50.0


def urban_scenario(seed: int) -> Scenario:
    """The bundled ``urban-12km`` route on its own grade (the Omaha road), with the
    ``hilly-drive`` sensors and a prior map from a 2 m RMSE elevation source."""
    from vehicle_stack.io.plan_inputs import resolve_route

    rng = np.random.default_rng(seed)
    road = _omaha_road()
    route = load_route(resolve_route(URBAN_ROUTE))
    return Scenario(
        URBAN_ROUTE,
        seed,
        road,
        survey_map(road, rng),
        _hilly_sensors(rng),
        route=route,
        notes="bundled urban-12km route (RSK Twizy traffic) on the Omaha road grade",
    )


def closed_loop_scenario(name: str, seed: int) -> Scenario:
    if name == URBAN_ROUTE:
        return urban_scenario(seed)
    if name not in SCENARIOS:
        known = ", ".join([*SCENARIOS, URBAN_ROUTE])
        raise InputError(f"unknown scenario {name!r} (known in closed loop: {known})")
    scenario = build_scenario(name, seed)
    if scenario.route is None:
        raise InputError(f"scenario {name!r} follows a driving cycle: no route to close the loop")
    return scenario


def plan_for(scenario: Scenario, gamma: float) -> Plan:
    """The DP plan of the scenario's route, on the grade the stack knows (the route's
    grade column, else the prior map)."""
    assert scenario.route is not None
    gm = None if scenario.route.grade is not None else scenario.prior_map
    return dp.plan_route(scenario.route, gamma, scenario.vehicle, gm).plan


@dataclass
class _TruthClock:
    """The plant state in the stack's clock (seconds since its first frame)."""

    t_plant: float = 0.0
    s: float = 0.0
    v: float = 0.0
    offset_s: float = 0.0  # stack clock + offset = plant time

    def at(self, t: float) -> tuple[float, float]:
        dt = t + self.offset_s - self.t_plant
        return self.s + self.v * dt, self.v


def controller_position(source: str, truth: _TruthClock, offset_m: float) -> PositionSource | None:
    """The controller's position (the pipeline's ``position_source``): the estimate
    (None: the stack's own), the truth or dead reckoning, shifted by ``offset_m``."""
    if source == "estimate" and offset_m == 0.0:
        return None

    def position(est: Estimator, t: float) -> Estimate:
        e = est.estimate(t)
        if source == "truth":
            s, v = truth.at(t)
            return replace(e, s_m=s + offset_m, v_mps=v)
        if source == "dead_reckoning":
            dr = est.dead_reckoning
            if dr.t is None:
                return e
            return replace(e, s_m=dr.position_at(t) + offset_m, v_mps=dr.v_mps)
        return replace(e, s_m=e.s_m + offset_m)

    return position


class SensorFrames:
    """The sensor frames of each plant step, encoded as ``simulate`` encodes them (the
    closed loop here, and the vehicle on a bus, ``sim/vehicle.py``). Noise is drawn sample
    by sample from generators seeded by the scenario's seed, one per stream."""

    def __init__(self, scenario: Scenario, codec: Codec, inject: FaultInjector) -> None:
        m = scenario.sensors
        self.m, self.codec, self.inject = m, codec, inject
        self.rng_imu = np.random.default_rng([scenario.seed, 0xC105ED, 1])
        self.rng_wheel = np.random.default_rng([scenario.seed, 0xC105ED, 2])
        self.rng_jitter = np.random.default_rng([scenario.seed, 0xC105ED, 3])
        self.imu_every = steps_per_sample(m.imu_rate_hz)
        self.wheel_every = steps_per_sample(m.wheel_rate_hz)
        self.ref_every = steps_per_sample(m.ref_rate_hz)
        self.start = scenario.start_time
        self.counters = [0, 0, 0]

    def stamp(self, t: float, latency: float) -> float:
        jitter = self.m.timestamp_jitter_s
        j = 0.0
        if jitter > 0.0:
            j = float(np.clip(self.rng_jitter.normal(0.0, jitter), -3 * jitter, 3 * jitter))
        return round((self.start + t + latency + j) * 1e6) / 1e6

    def step(
        self, kk: int, t_end: float, s: float, v: float, a: float, g: float, u: float
    ) -> list[can.Message]:
        """The frames due after plant step ``kk`` (1-based) that ended at ``t_end`` with
        the state s, v, the mean acceleration a, grade g and force u over it: in bus
        order, after the fault injector."""
        m, codec, inject, counters = self.m, self.codec, self.inject, self.counters
        step_frames: list[tuple[float, int, Delivery]] = []
        if kk % self.imu_every == 0:
            a_s = accelerometer(m, np.array([t_end]), np.array([a]), np.array([g]), self.rng_imu)
            ts_f = self.stamp(t_end, bus.IMU.latency_s)
            vals = bus.imu_signals(inject.accel(t_end, float(a_s[0])))
            frame = codec.frame(bus.IMU.message, vals, counters[0], ts_f)
            step_frames.append((ts_f, bus.IMU.order, Delivery("imu", frame)))
            counters[0] += 1
        if kk % self.wheel_every == 0:
            w = inject.wheels(t_end, wheel_speeds(m, np.array([v]), self.rng_wheel)[0], u)
            ts_f = self.stamp(t_end, bus.WHEELS.latency_s)
            vals = bus.wheel_signals(float(x) for x in w)
            frame = codec.frame(bus.WHEELS.message, vals, counters[1], ts_f)
            step_frames.append((ts_f, bus.WHEELS.order, Delivery("wheel", frame)))
            counters[1] += 1
        if kk % self.ref_every == 0:
            ts_f = self.stamp(t_end, bus.REFERENCE.latency_s)
            vals = bus.reference_signals(s, v)
            frame = codec.frame(bus.REFERENCE.message, vals, counters[2], ts_f)
            step_frames.append((ts_f, bus.REFERENCE.order, Delivery("ref", frame)))
            counters[2] += 1
        return inject.frames(t_end, self.start + t_end, bus.in_bus_order(step_frames))


@dataclass
class ClosedLoopRun:
    frames: list[can.Message]
    t: Array  # plant time at the end of each step
    s: Array
    v: Array
    u: Array  # force applied over each step
    v_ref: Array  # the plan's v_ref at the true position
    commands: list[tuple[float, float, CommandMode]]  # (stack time, force, mode) as decoded
    pipeline: Pipeline
    rejected_commands: Counter[str] = field(default_factory=Counter)
    wall_s: float = 0.0

    def energy_kwh(self, s_from: float = -math.inf, s_to: float = math.inf) -> float:
        """Positive traction work of the applied force at the true speed (steps whose
        start lies in [s_from, s_to))."""
        s_start = np.concatenate([[self.s[0] - self.v[0] * PLANT_DT], self.s[:-1]])
        v_prev = np.concatenate([[self.v[0]], self.v[:-1]])
        sel = (s_start >= s_from) & (s_start < s_to)
        v_mid = 0.5 * (v_prev + self.v)
        return traction_energy_kwh(self.u[sel], v_mid[sel], PLANT_DT)

    def tracking_rmse(self, s_from: float = -math.inf, s_to: float = math.inf) -> float:
        sel = (self.s >= s_from) & (self.s < s_to)
        err = self.v[sel] - self.v_ref[sel]
        return float(np.sqrt(np.mean(err**2))) if err.size else math.nan


def run_closed_loop(
    scenario: Scenario,
    config: Config,
    plan: Plan | None,
    position: str = "estimate",
    offset_m: float = 0.0,
    s_start: float | None = None,
    s_end: float | None = None,
    drop_wheels: tuple[float, float] | None = None,
    max_duration_s: float | None = None,
    faults: FaultInjector | None = None,
    publish: Callable[[str, object], None] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> ClosedLoopRun:
    """Drive the scenario's route with the stack in the loop.

    ``s_start``/``s_end``: a stretch of the route (the plant starts at s_start at the
    plan's speed there, the estimator knows s_start; the run ends when s_end is passed).
    ``drop_wheels``: plant times (from, to) in which the wheel-speed frames are lost.
    ``faults``: sensor and frame faults (``sim/faults.py``) on the way to the stack.
    ``publish``: the stack's telemetry callback (topic, message), as replay's.
    ``progress(done_m, total_m)``: the stretch driven so far, every second of plant time.
    """
    if position not in POSITION_SOURCES:
        raise InputError(f"position {position!r} is not one of {', '.join(POSITION_SOURCES)}")
    route = scenario.route
    if route is None:
        raise InputError(f"scenario {scenario.name!r} has no route")
    p = scenario.vehicle
    s0 = float(route.s_m[0]) if s_start is None else float(s_start)
    s_stop = float(route.s_m[-1]) if s_end is None else float(s_end)
    if s0 != config.estimator.s0_m:
        config = replace(config, estimator=replace(config.estimator, s0_m=s0))
    truth_clock = _TruthClock()
    if drop_wheels is not None:
        dropout = Fault("wheel_dropout", drop_wheels[0], drop_wheels[1])
        faults = FaultInjector((*(faults.faults if faults else ()), dropout))
    inject = faults or FaultInjector(())
    pipeline = build_pipeline(
        config,
        StackInputs(Codec(load_profile("vehicle_stack")), scenario.prior_map, route, plan),
        publish=publish,
        position_source=controller_position(position, truth_clock, offset_m),
    )
    codec, refs = pipeline.codec, pipeline.references
    assert refs is not None

    cmd_profile = codec.profile.command
    assert cmd_profile is not None
    cmd_rx = codec.checks_of(cmd_profile.message)
    cmd_checks = RxChecks()

    grade_at = grade_lookup(scenario.road)
    sensors = SensorFrames(scenario, codec, inject)
    start = scenario.start_time

    limit = max_duration_s
    if limit is None:
        trip = float(plan.t_s[-1]) if plan is not None and plan.t_s.size else 0.0
        limit = max(scenario.max_duration_s, 1.5 * trip + 120.0)
    n_max = int(limit / PLANT_DT)
    v0 = float(refs.v_ref_at(s0)) if s_start is not None else 0.0
    s, v, u = s0, v0, 0.0
    pending: list[tuple[float, float]] = []  # (plant time from which, force), in order
    out_frames: list[can.Message] = []
    ts_l, ss, vs, us = [], [], [], []
    commands: list[tuple[float, float, CommandMode]] = []
    rejected: Counter[str] = Counter()
    linger: int | None = None
    standing_since: float | None = None
    t0_abs: float | None = None
    wall0 = time.perf_counter()
    every_s = round(1.0 / PLANT_DT)
    for k in range(n_max):
        t = k * PLANT_DT
        if progress is not None and k % every_s == 0:
            progress(s - s0, s_stop - s0)
        while pending and pending[0][0] <= t + 1e-9:
            u = pending.pop(0)[1]
        g = grade_at(s)
        s, v, a = plant_step(p, s, v, u, g, PLANT_DT)
        t_end = t + PLANT_DT
        ts_l.append(t_end)
        ss.append(s)
        vs.append(v)
        us.append(u)
        truth_clock.t_plant, truth_clock.s, truth_clock.v = t_end, s, v
        delivered = sensors.step(k + 1, t_end, s, v, a, g, u)
        for frame in delivered:
            if t0_abs is None:
                t0_abs = frame.timestamp
                truth_clock.offset_s = frame.timestamp - start
            out_frames.append(frame)
            for sent in pipeline.process(frame):
                sent.is_rx = False
                out_frames.append(sent)
                if sent.arbitration_id != cmd_rx.frame_id:
                    continue
                try:
                    values = codec.decode(cmd_rx, sent.data)
                    cmd_checks.check_counter(cmd_rx, values)
                except Rejected as r:
                    rejected[r.reason] += 1
                    continue
                force = float(values[cmd_profile.force])
                mode = CommandMode(int(values[cmd_profile.mode]))
                t_cmd = float(sent.timestamp) - start
                commands.append((t_cmd, force, mode))
                pending.append((t_cmd, force))
        standing_since = None if v > 0.0 else (t_end if standing_since is None else standing_since)
        if s_end is not None and s >= s_stop:
            break
        # the destination: standing near it (the controller's position may be off by
        # metres, so it may stop short) for 2 s
        near_end = s_end is None and s >= s_stop - STOP_NEAR_END_M
        if near_end and standing_since is not None and linger is None:
            linger = k + round(2.0 / PLANT_DT)
        if linger is not None and k >= linger:
            break
    wall = time.perf_counter() - wall0
    s_a = np.asarray(ss)
    return ClosedLoopRun(
        frames=out_frames,
        t=np.asarray(ts_l),
        s=s_a,
        v=np.asarray(vs),
        u=np.asarray(us),
        v_ref=np.asarray(refs.v_ref_at(s_a), dtype=float),
        commands=commands,
        pipeline=pipeline,
        rejected_commands=rejected,
        wall_s=wall,
    )


def summarize(run: ClosedLoopRun, config: Config, s_from: float = -math.inf) -> dict[str, Any]:
    """Metrics of a closed-loop run (the JSON of ``simulate --closed-loop``)."""
    forces = np.asarray([c[1] for c in run.commands])
    # per control period, as the gate limits it (the frames' own spacing jitters by a ms)
    rate = float(np.max(np.abs(np.diff(forces)))) / config.mpc.ts_s if forces.size > 1 else 0.0
    modes = Counter(c[2].name for c in run.commands)
    pl = run.pipeline
    p = config.vehicle
    return {
        "tracking_rmse_mps": run.tracking_rmse(s_from),
        "energy_kwh": run.energy_kwh(s_from),
        "max_abs_u_n": float(np.max(np.abs(forces))) if forces.size else 0.0,
        "max_du_dt_n_per_s": rate,
        "rate_limit_n_per_s": config.safety.rate_limit_n_per_s,
        "within_limits": bool(
            forces.size == 0
            or (np.all(forces >= p.u_min_n - 0.5) and np.all(forces <= p.u_max_n + 0.5))
        ),
        "modes": dict(sorted(modes.items())),
        "commands": len(run.commands),
        "commands_rejected": dict(run.rejected_commands),
        "solver_failures": pl.control.solver_failures,
        "solve_us_p50": float(np.percentile(np.asarray(pl.control.solve_ns) / 1e3, 50))
        if pl.control.solve_ns
        else 0.0,
        "trip_time_s": float(run.t[-1]),
        "final_s_m": float(run.s[-1]),
        "estimator": config.estimator.kind,
        "estimator_errors": pl.ekf_errors.summary(),
        "dead_reckoning_errors": pl.dr_errors.summary(),
        "wall_s": run.wall_s,
    }


def simulate_closed_loop(
    scenario_name: str,
    seed: int,
    out: Path,
    config: Config,
    plan_path: Path | None = None,
    gamma: float | None = None,
    position: str = "estimate",
) -> dict[str, Any]:
    """``simulate --closed-loop``: run, write the log (both directions) and side files."""
    from vehicle_stack.io.logs import write_log
    from vehicle_stack.io.progress import Progress
    from vehicle_stack.sim.export import sidecar, write_manifest, write_side_files

    scenario = closed_loop_scenario(scenario_name, seed)
    if plan_path is not None:
        plan = load_plan(plan_path)
    else:
        plan = plan_for(scenario, DEFAULT_GAMMA if gamma is None else gamma)
    out.parent.mkdir(parents=True, exist_ok=True)
    files = write_side_files(scenario, out)
    plan_file = sidecar(out, "plan.csv")
    save_plan(plan_file, plan)
    files["plan"] = plan_file.name
    # the stack runs on its files as written (CSV precision), so that a replay of the log
    # with them gives the same commands, bit for bit
    base = out.parent
    stack_scenario = replace(
        scenario,
        prior_map=load_grade_map(base / files["map"]),
        route=load_route(base / files["route"]),
    )
    plan = load_plan(plan_file)
    with Progress("simulate", unit="m") as bar:
        run = run_closed_loop(
            stack_scenario, config, plan, position=position, progress=bar.update_to
        )
    n = write_log(out, run.frames)
    duration = float(run.frames[-1].timestamp - run.frames[0].timestamp) if run.frames else 0.0
    metrics = summarize(run, config)
    result = write_manifest(
        scenario,
        seed,
        out,
        files,
        n,
        duration,
        float(run.s[-1] - run.s[0]),
        closed_loop=True,
        position=position,
    )
    return {**result, "position": position, **metrics}
