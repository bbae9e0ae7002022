"""What the stack publishes: the stage messages of a control tick, and the 1 Hz health
message with the windows behind it (input rates and latency percentiles per period).

The pipeline and the live loop count (frames per message, latency samples) into
``HealthWindows``; at every health message these turn the counts since the previous one
into rates and percentiles, beside the counts since the start that the pipeline hands in.
Pure: no Zenoh, no files, no clocks of their own (times come in as arguments); the
messages are handed to the publisher as they are (converted to JSON off the control
thread, ``telemetry/schemas.py``).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable, Mapping

import numpy as np

from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.messages import (
    Acceleration,
    Estimate,
    ForceCommand,
    ReferencePosition,
    StackState,
    WheelSpeeds,
)
from vehicle_stack.model.vehicle import VehicleParams
from vehicle_stack.planning.reference import Preview

LATENCY_SAMPLES = 4096  # per health period; a longer period keeps the newest
MEASUREMENT_TOPICS: dict[type, str] = {
    WheelSpeeds: "measurement/wheel_speed",
    Acceleration: "measurement/imu",
    ReferencePosition: "measurement/reference_position",  # evaluation truth
}


def _sigma(p_ss: float) -> float:
    return math.sqrt(p_ss) if p_ss >= 0.0 else math.nan


def estimate_message(est: Estimate, estimator: Estimator) -> dict[str, object]:
    """Topic ``estimate``: the estimate the controller used, with the estimator's dead
    reckoning, last innovations and position fix beside it."""
    dr = estimator.dead_reckoning
    fix = estimator.last_fix
    return {
        "message": est,
        "sigma_s_m": _sigma(est.p_ss),
        "s_dead_reckoning_m": dr.position_at(est.t) if dr.t is not None else math.nan,
        "innovations": {
            "speed": estimator.last_v_innovation,
            "theta": estimator.last_theta_innovation,
        },
        "last_fix_shift_m": fix.shift_m if fix is not None else math.nan,
    }


def reference_message(t: float, s: float, v_ref: float, preview: Preview) -> dict[str, object]:
    """Topic ``reference``: the references at the controller's position s, and over the
    horizon."""
    return {
        "t": t,
        "s_m": s,
        "v_ref_mps": v_ref,
        "grade": float(preview.grade[0]),
        "v_min_mps": float(preview.v_min[0]),
        "v_max_mps": float(preview.v_max[0]),
        "horizon": {
            "v_ref_mps": preview.v_ref,
            "grade": preview.grade,
            "v_min_mps": preview.v_min,
            "v_max_mps": preview.v_max,
        },
    }


def command_message(cmd: ForceCommand, vehicle: VehicleParams) -> dict[str, object]:
    """Topic ``command``: the command with the force limits it was held to."""
    return {"message": cmd, "force_min_n": vehicle.u_min_n, "force_max_n": vehicle.u_max_n}


class LatencyWindow:
    """Latency samples (us) since the last ``take``, bounded."""

    def __init__(self, maxlen: int = LATENCY_SAMPLES) -> None:
        self._samples: deque[float] = deque(maxlen=maxlen)
        self.total = 0  # samples ever added

    def add(self, us: float) -> None:
        self._samples.append(us)
        self.total += 1

    def take(self) -> dict[str, float | int | None]:
        """p50, p99 and max of the period's samples (None when there were none); resets."""
        n = len(self._samples)
        if n == 0:
            return {"n": 0, "p50_us": None, "p99_us": None, "max_us": None}
        a = np.fromiter(self._samples, dtype=float, count=n)
        self._samples.clear()
        p50, p99 = np.percentile(a, (50, 99))
        return {"n": n, "p50_us": float(p50), "p99_us": float(p99), "max_us": float(a.max())}


class RateWindow:
    """Per-key counts (cumulative) to rates (1/s) over the time since the previous call."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._t: float | None = None

    def rates(self, counts: Mapping[str, int], t: float) -> dict[str, float]:
        """Rates since the previous call; {} on the first call (no period yet) and when no
        time has passed (the counts then go into the next period)."""
        last, t_last = self._last, self._t
        if t_last is not None and t <= t_last:
            return {}
        self._last, self._t = dict(counts), t
        if t_last is None:
            return {}
        dt = t - t_last
        return {k: (n - last.get(k, 0)) / dt for k, n in sorted(counts.items())}


class HealthWindows:
    """The stack's windows for the health message: frames used per message (the input
    rates), compute, loop and solve latency; ``bus`` gives the bus's state (live)."""

    def __init__(self, bus: Callable[[], dict[str, object]] | None = None) -> None:
        self.used_by_message: Counter[str] = Counter()
        self.compute_latency = LatencyWindow()  # a frame in to its command out, in process
        self.loop_latency = LatencyWindow()  # live: rx timestamp to the command on the bus
        self.solve = LatencyWindow()
        self.bus = bus
        self._rates = RateWindow()

    def message(
        self,
        t: float,
        state: StackState,
        est: Estimate,
        last: ForceCommand | None,
        *,
        frames: int,
        used: int,
        rejected: Mapping[str, int],
        counter_gaps: Mapping[str, int],
        solver_failures: int,
        gaps: int,
        faults: list[str],
        fault_events: Mapping[str, int],
        clock_steps: int,
    ) -> dict[str, object]:
        """The health message (topic ``health``) at t: the counts given (since the start),
        rates, latency and solve-time percentiles over the period since the previous
        one (its windows start again)."""
        return {
            "t": t,
            "state": state,
            "estimator_mode": est.mode,
            "frames": frames,
            "frames_used": used,
            "frames_rejected": dict(rejected),
            "input_rate_hz": self._rates.rates(self.used_by_message, t),
            "counter_gaps": dict(counter_gaps),
            "estimate": {
                "s_m": est.s_m,
                "v_mps": est.v_mps,
                "p_ss": est.p_ss,
                "p_sv": est.p_sv,
                "p_vv": est.p_vv,
                "sigma_s_m": _sigma(est.p_ss),
            },
            "command_mode": last.mode if last is not None else None,
            "solver_status": last.solver_status if last is not None else None,
            "solver_failures": solver_failures,
            "solve": self.solve.take(),
            "compute_latency": self.compute_latency.take(),
            "loop_latency": self.loop_latency.take(),
            "bus": self.bus() if self.bus is not None else None,
            "timestamp_gaps": gaps,
            "faults": faults,
            "fault_events": dict(fault_events),
            "clock_steps": clock_steps,
        }
