"""Run a scenario: plant + driver in time, then sensors, then frames on the stack's bus."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np
import numpy.typing as npt

from vehicle_stack.can.codec import Codec
from vehicle_stack.sim import bus_layout as bus
from vehicle_stack.sim.driver import CycleDriver, RouteDriver
from vehicle_stack.sim.plant import grade_lookup, plant_step
from vehicle_stack.sim.scenarios import Scenario
from vehicle_stack.sim.sensors import accelerometer, wheel_speeds

Array = npt.NDArray[np.float64]

PLANT_DT = 0.01  # s: plant and IMU sample period
DRIVER_DT = 0.1  # s: the driver updates its force at 10 Hz


def steps_per_sample(rate_hz: float) -> int:
    """Plant steps between two samples of a sensor at rate_hz (at least 1)."""
    return max(1, round(1.0 / (rate_hz * PLANT_DT)))


@dataclass(frozen=True)
class Truth:
    """The true trajectory at the plant rate (time relative to the start): s, v at t, and
    a, grade, u over the step (t - dt, t] that led there, as an IMU reports its mean
    acceleration over the sample period just ended."""

    t: Array
    s: Array
    v: Array
    a: Array
    grade: Array
    u: Array


def drive(scenario: Scenario, progress: Callable[[float, float], None] | None = None) -> Truth:
    """Integrate the plant with the scenario's driver until it finishes. ``progress(done,
    total)``: every second of plant time, the route's metres (or the cycle's seconds)."""
    p = scenario.vehicle
    driver: RouteDriver | CycleDriver
    if scenario.route is not None:
        driver = RouteDriver(scenario.route, scenario.dwell_s, p)
    elif scenario.cycle is not None:
        c = scenario.cycle
        driver = CycleDriver(c.t_s, c.v_mps, c.a_mps2, p)
    else:
        raise ValueError(f"scenario {scenario.name} has neither a route nor a cycle")
    grade_at = grade_lookup(scenario.road)

    n_max = int(scenario.max_duration_s / PLANT_DT)
    per_driver = round(DRIVER_DT / PLANT_DT)
    ts, ss, vs, acc, gs, us = [], [], [], [], [], []
    s = float(scenario.road.s_min if scenario.start_m is None else scenario.start_m)
    v, u, t = 0.0, 0.0, 0.0
    linger = None
    every_s = round(1.0 / PLANT_DT)
    if scenario.route is not None:
        s_first, s_last = float(scenario.route.s_m[0]), float(scenario.route.s_m[-1])
    for k in range(n_max):
        t = k * PLANT_DT
        if progress is not None and k % every_s == 0:
            if scenario.cycle is not None:
                progress(t, float(scenario.cycle.t_s[-1]))
            else:
                progress(s - s_first, s_last - s_first)
        g = grade_at(s)
        if k % per_driver == 0:
            u = driver.force(t, s, v, g)
            if driver.finished and linger is None:
                linger = k + round(2.0 / PLANT_DT)  # keep 2 s of standstill at the end
        s, v, a = plant_step(p, s, v, u, g, PLANT_DT)
        ts.append(t + PLANT_DT)  # the state after the step; a is the mean over that step
        ss.append(s)
        vs.append(v)
        acc.append(a)
        gs.append(g)
        us.append(u)
        if linger is not None and k >= linger:
            break
    return Truth(*(np.asarray(x, dtype=float) for x in (ts, ss, vs, acc, gs, us)))


def _stamps(
    t: Array, offset: float, jitter: float, rng: np.random.Generator, start: float
) -> Array:
    """Absolute frame timestamps, rounded to whole microseconds as a logger would."""
    stamps = t + offset
    if jitter > 0.0:
        stamps = stamps + np.clip(rng.normal(0.0, jitter, size=t.size), -3 * jitter, 3 * jitter)
    return np.round((start + stamps) * 1e6) / 1e6


def sensor_frames(scenario: Scenario, truth: Truth, codec: Codec) -> list[can.Message]:
    """Frames of the stack's bus for a driven trajectory, in timestamp order."""
    rng = np.random.default_rng([scenario.seed, 0x5E45])
    m = scenario.sensors
    n = truth.t.size
    frames: list[tuple[float, int, can.Message]] = []

    def stamped(stream: bus.Stream, idx: npt.NDArray[np.intp]) -> Array:
        return _stamps(
            truth.t[idx], stream.latency_s, m.timestamp_jitter_s, rng, scenario.start_time
        )

    def put(stream: bus.Stream, stamps: Array, values: list[dict[str, float]]) -> None:
        for k, (ts, vals) in enumerate(zip(stamps, values, strict=True)):
            frames.append((ts, stream.order, codec.frame(stream.message, vals, k, ts)))

    idx = np.arange(0, n, steps_per_sample(m.imu_rate_hz))
    a_sensor = accelerometer(m, truth.t[idx], truth.a[idx], truth.grade[idx], rng)
    put(bus.IMU, stamped(bus.IMU, idx), [bus.imu_signals(a) for a in a_sensor])

    idx = np.arange(0, n, steps_per_sample(m.wheel_rate_hz))
    w = wheel_speeds(m, truth.v[idx], rng)
    put(bus.WHEELS, stamped(bus.WHEELS, idx), [bus.wheel_signals(row) for row in w])

    idx = np.arange(0, n, steps_per_sample(m.ref_rate_hz))
    refs = [bus.reference_signals(truth.s[i], truth.v[i]) for i in idx]
    put(bus.REFERENCE, stamped(bus.REFERENCE, idx), refs)
    return bus.in_bus_order(frames)
