"""Simulation scenarios: road, prior map, route or cycle, sensors. Everything seeded.

- ``paper-sim``: the paper's simulation (Localization Results): a polynomial altitude map
  known exactly, Gaussian noise on wheel speed and acceleration (hence on theta_m).
- ``hilly-drive``: 12 km of urban driving (traffic speeds, signals, stops) on a real road
  (Omaha, DrivePlotR drive 15), MEMS-grade sensors with a tire-radius error and a
  linearly drifting accelerometer bias; the stack's map comes from a noisier elevation
  source (about 2 m RMSE, like the paper's Google elevation data).
- ``flat``: the same kind of drive with no grade at all: a grade map cannot help there.
- ``outage``: GPS lost at a known position on the Omaha road, a production car's sensors
  (tire error 0.5-1.5 %, 50/80 Hz wheel speeds at their real resolution, an offset
  accelerometer with vibration) and the elevation-source map: ``sim/outage.py``.
- ``rfs``: the three real Hyundai Genesis speed/acceleration runs at Richmond Field
  Station (UC Berkeley MPC lab) as driving cycles, on the Omaha road's grade.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter1d

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import read_columns
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.maps.builder import map_from_altitude
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.model.vehicle import VehicleParams
from vehicle_stack.planning.route import Route
from vehicle_stack.sim import outage
from vehicle_stack.sim.sensors import SensorModel

Array = npt.NDArray[np.float64]
DATA = Path(__file__).resolve().parent.parent / "data"
START_TIME = 1_780_000_000.0  # epoch seconds of every simulated log's first sample


@dataclass(frozen=True)
class Cycle:
    t_s: Array
    v_mps: Array
    a_mps2: Array


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    road: GradeMap  # the true road the plant drives on
    prior_map: GradeMap  # the grade map the stack is given
    sensors: SensorModel
    route: Route | None = None  # for route-following drives
    dwell_s: Array = field(default_factory=lambda: np.zeros(0))
    cycle: Cycle | None = None  # for cycle-following drives
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    max_duration_s: float = 3600.0
    start_time: float = START_TIME
    notes: str = ""
    start_m: float | None = None  # where the plant starts (None: the road's start)
    outage_start_m: float | None = None  # the known position where the GPS is lost


def traffic_route(
    length_m: float, rng: np.random.Generator, ds: float = 10.0
) -> tuple[Route, Array]:
    """A traffic-flow profile v_max(s) with signals: segments of 300-1200 m at 30-60 km/h
    (slow zones at 20 km/h), a signal after each segment that is red with probability 0.4
    (dwell 5-30 s), and the destination. Returns the route and one dwell per stop."""
    s = np.arange(0.0, length_m + ds / 2, ds)
    v = np.empty_like(s)
    speeds = np.array([20.0, 30.0, 40.0, 50.0, 60.0]) / 3.6
    probs = np.array([0.1, 0.2, 0.3, 0.25, 0.15])
    stops: list[int] = []
    start = 0.0
    while start < length_m:
        end = min(start + rng.uniform(300.0, 1200.0), length_m)
        v[(s >= start) & (s <= end)] = rng.choice(speeds, p=probs)
        if end < length_m - 200.0 and rng.random() < 0.4:
            stops.append(int(np.argmin(np.abs(s - end))))
        start = end
    v[stops] = 0.0
    v[-1] = 0.0
    route = Route.from_limits(s, v)
    dwell = rng.uniform(5.0, 30.0, size=route.stops_m().size)
    return route, dwell


def survey_map(
    road: GradeMap,
    rng: np.random.Generator,
    rmse_m: float = 2.0,
    correlation_m: float = 250.0,
    white_m: float = 0.3,
    spacing_m: float = 10.0,
) -> GradeMap:
    """A map built from a noisier elevation source than the true road.

    Elevation-model error is mostly smooth (correlated over hundreds of metres) with a
    small sample-to-sample part; the map is then built like any other, through the
    smoothing of ``map_from_altitude``.
    """
    s = np.arange(road.s_min, road.s_max, spacing_m)
    smooth = gaussian_filter1d(rng.normal(size=s.size), correlation_m / spacing_m, mode="wrap")
    smooth *= np.sqrt(rmse_m**2 - white_m**2) / smooth.std()
    z = np.asarray(road.altitude_at(s)) + smooth + rng.normal(0.0, white_m, size=s.size)
    return map_from_altitude(s, z, spacing_m=5.0, smoothing_m=100.0)


PAPER_SIM_LENGTH_M = 3000.0
PAPER_SIM_SCALE_STD = 0.0005  # per-run wheel-speed scale error: velocity integration drifts
PAPER_SIM_GRADE = np.polynomial.Chebyshev([0, 0, 0, 0, 0, 0, 0, 0.05])  # 0.05 T7: |p| <= 5 %


def paper_sim_road(length_m: float = PAPER_SIM_LENGTH_M) -> GradeMap:
    """The paper's polynomial road: grade p(s) = 0.05 T7(2 s / L - 1), a rolling road of
    four hills, and its altitude, the integral of p (exact polynomials, 1 m grid)."""
    s = np.arange(0.0, length_m + 0.5, 1.0)
    x = 2.0 * s / length_m - 1.0
    altitude = PAPER_SIM_GRADE.integ(lbnd=-1.0)(x) * (length_m / 2.0)
    return GradeMap(s, altitude, PAPER_SIM_GRADE(x))


def _paper_sim(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    road = paper_sim_road()
    s = road.s_m
    v = np.full_like(s, 15.0)
    v[(s > 1200.0) & (s < 1800.0)] = 10.0
    v[-1] = 0.0
    route = Route.from_limits(s[::10], v[::10])
    scale = float(rng.normal(0.0, PAPER_SIM_SCALE_STD))
    sensors = SensorModel(
        wheel_noise_std_mps=0.1,
        tire_radius_error=(scale, scale, scale, scale),
        accel_noise_std_mps2=0.05,
        timestamp_jitter_s=0.0,
    )
    return Scenario(
        "paper-sim",
        seed,
        road,
        road,
        sensors,
        route=route,
        dwell_s=np.zeros(0),
        notes="polynomial road (grade 0.05*T7), exact map, white noise on wheels and accel",
    )


def _omaha_road() -> GradeMap:
    return load_grade_map(DATA / "roads" / "omaha_nds15.csv")


def _hilly_sensors(rng: np.random.Generator) -> SensorModel:
    radius = 0.005 + rng.normal(0.0, 0.0005, size=4)
    return SensorModel(
        wheel_noise_std_mps=0.05,
        tire_radius_error=(float(radius[0]), float(radius[1]), float(radius[2]), float(radius[3])),
        accel_noise_std_mps2=0.08,
        accel_offset_mps2=float(rng.normal(0.0, 0.05)),
        accel_bias_rate_mps2_per_s=float(rng.choice([-1.0, 1.0]) * rng.uniform(1e-5, 3e-5)),
    )


def _hilly_drive(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    road = _omaha_road()
    route, dwell = traffic_route(12000.0, rng)
    return Scenario(
        "hilly-drive",
        seed,
        road,
        survey_map(road, rng),
        _hilly_sensors(rng),
        route=route,
        dwell_s=dwell,
        notes="Omaha road (DrivePlotR drive 15), map from a 2 m RMSE elevation source",
    )


def _flat(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, 6100.0, 5.0)
    road = map_from_altitude(s, np.zeros_like(s), spacing_m=5.0, smoothing_m=0.0)
    route, dwell = traffic_route(6000.0, rng)
    return Scenario(
        "flat",
        seed,
        road,
        road,
        _hilly_sensors(rng),
        route=route,
        dwell_s=dwell,
        notes="no grade at all",
    )


def _outage(seed: int) -> Scenario:
    """The outage family (sim/outage.py): the start s0 drawn by the start rule, the run-up
    and the 3 km outage on the Omaha road, a real car, the 2 m RMSE elevation map."""
    rng = np.random.default_rng([seed, 0x0A7A])
    road = _omaha_road()
    starts = outage.informative_starts(road)
    s0 = float(starts[int(rng.integers(starts.size))])
    s_start = s0 - outage.RUN_UP_M
    route, dwell = traffic_route(outage.RUN_UP_M + outage.OUTAGE_M + outage.TAIL_M, rng)
    shifted = Route(route.s_m + s_start, route.v_max_mps, route.v_min_mps)
    return Scenario(
        "outage",
        seed,
        road,
        survey_map(road, rng),
        outage.real_car(rng),
        route=shifted,
        dwell_s=dwell,
        max_duration_s=1800.0,
        notes=f"Omaha road, GPS lost at s0 = {s0:.0f} m, production-car sensors",
        start_m=s_start,
        outage_start_m=s0,
    )


def _rfs(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    parts_t, parts_v, parts_a = [], [], []
    t0 = 0.0
    for i in (1, 2, 3):
        cols = read_columns(DATA / "cycles" / f"rfs_path{i}.csv", ("t_s", "v_mps", "a_mps2"))
        pause = np.array([0.0, 10.0])  # 10 s standing between the runs
        parts_t += [t0 + pause, t0 + 10.0 + cols["t_s"]]
        parts_v += [np.zeros(2), cols["v_mps"]]
        parts_a += [np.zeros(2), cols["a_mps2"]]
        t0 += 10.0 + float(cols["t_s"][-1]) + 0.1
    cycle = Cycle(np.concatenate(parts_t), np.concatenate(parts_v), np.concatenate(parts_a))
    road = _omaha_road()
    return Scenario(
        "rfs",
        seed,
        road,
        survey_map(road, rng),
        _hilly_sensors(rng),
        cycle=cycle,
        max_duration_s=float(cycle.t_s[-1]) + 5.0,
        notes="Genesis RFS runs 1-3 (real speed/acceleration) on the Omaha road grade",
    )


SCENARIOS: dict[str, Callable[[int], Scenario]] = {
    "paper-sim": _paper_sim,
    "hilly-drive": _hilly_drive,
    "flat": _flat,
    "outage": _outage,
    "rfs": _rfs,
}


def build_scenario(name: str, seed: int) -> Scenario:
    try:
        builder = SCENARIOS[name]
    except KeyError:
        raise InputError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})") from None
    return builder(seed)
