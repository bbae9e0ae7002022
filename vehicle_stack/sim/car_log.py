"""A simulated drive as a production car records it: CAN frames in the car's own DBC, and
the GNSS track a logger beside it writes (``experiment track-outage``).

``car_frames`` encodes the scenario's sensors into the profile's wheel-speed and
acceleration messages, at the rates the profile expects, with its counters, checksums
and sign, on an absolute (epoch) clock as a real logger stamps them. ``gnss_track``
gives the track a user turns into a map (``map build``) and a reference
(``--reference``): 10 Hz fixes along a straight road north (the road's s is the along-track
distance), with the receiver's altitude error drawn from an :class:`AltitudeError`.
Seeded; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can
import numpy as np
import numpy.typing as npt
from scipy.signal import lfilter

from vehicle_stack.can.codec import Codec
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.sim.run import Truth
from vehicle_stack.sim.sensors import SensorModel, accelerometer, wheel_speeds

Array = npt.NDArray[np.float64]

EPOCH_S = 1_700_000_000.0  # the log's clock: s since the epoch at the truth's t = 0
GNSS_RATE_HZ = 10.0
M_PER_DEG_LAT = 111_132.0  # near 41 deg N (the road's s becomes latitude)
ORIGIN_DEG = (41.25, -96.0)  # Omaha, the road's own place


@dataclass(frozen=True)
class AltitudeError:
    """A receiver's altitude error: first-order Gauss-Markov (std ``sigma_m``, time constant
    ``tau_s``) plus white noise per fix."""

    sigma_m: float
    tau_s: float
    white_m: float


#: The altitude sources of ``experiment track-outage``:
#: ``exact`` (a survey-grade track), ``ins`` (a GNSS/INS altitude: 0.3 m over 30 s,
#: 2 cm per fix), ``gnss`` (a plain receiver: 1.5 m over 60 s, 0.2 m per fix; with
#: ``map build``'s 50 m smoothing the map's grade is off by about 1.9 %, as measured on
#: the CANedge drives' own receiver).
ALTITUDE_ERRORS = {
    "exact": AltitudeError(0.0, 1.0, 0.0),
    "ins": AltitudeError(0.3, 30.0, 0.02),
    "gnss": AltitudeError(1.5, 60.0, 0.2),
}


def car_frames(
    codec: Codec,
    sensors: SensorModel,
    truth: Truth,
    t0: float,
    t1: float,
    rng: np.random.Generator,
) -> list[can.Message]:
    """The profile's wheel-speed and acceleration frames over [t0, t1) of the truth, in
    time order, stamped ``EPOCH_S`` + t. The accelerometer at the profile's rate of its
    message (``sensors.imu_rate_hz`` where it states none), the wheels at
    ``sensors.wheel_rate_hz``; values in the DBC's units (the profile's scale and sign
    undone)."""
    profile = codec.profile
    acc, whl = profile.acceleration, profile.wheel_speeds
    imu_rate = codec.rate_hz(acc.message, sensors.imu_rate_hz)
    t_imu = np.arange(t0, t1, 1.0 / imu_rate)
    a = accelerometer(
        sensors,
        t_imu - float(truth.t[0]),
        np.interp(t_imu, truth.t, truth.a),
        np.interp(t_imu, truth.t, truth.grade),
        rng,
    )
    stamped: list[tuple[float, int, can.Message]] = []
    for k, (t, x) in enumerate(zip(t_imu, a, strict=True)):
        values = {acc.signal: float(x) / acc.scale}
        stamped.append((float(t), 0, codec.frame(acc.message, values, k, EPOCH_S + t)))
    t_wheel = np.arange(t0, t1, 1.0 / sensors.wheel_rate_hz)
    w = wheel_speeds(sensors, np.interp(t_wheel, truth.t, truth.v), rng) / whl.scale
    names = (whl.fl, whl.fr, whl.rl, whl.rr)
    for k, (t, row) in enumerate(zip(t_wheel, w, strict=True)):
        values = dict(zip(names, map(float, row), strict=True))
        stamped.append((float(t), 1, codec.frame(whl.message, values, k, EPOCH_S + t)))
    stamped.sort(key=lambda item: (item[0], item[1]))
    return [frame for _, _, frame in stamped]


def gnss_track(
    road: GradeMap,
    truth: Truth,
    t0: float,
    t1: float,
    error: AltitudeError,
    rng: np.random.Generator,
) -> tuple[Array, Array, Array, Array]:
    """(t_s since the epoch, lat_deg, lon_deg, alt_m): fixes at ``GNSS_RATE_HZ`` over
    [t0, t1), on a straight road north from ``ORIGIN_DEG`` whose along-track distance is
    the truth's s - s(t0); the altitude the road's plus the receiver's error."""
    t = np.arange(t0, t1, 1.0 / GNSS_RATE_HZ)
    s = np.interp(t, truth.t, truth.s)
    alt = np.asarray(road.altitude_at(s), dtype=float)
    if error.sigma_m > 0.0 or error.white_m > 0.0:
        # drift[0] ~ N(0, sigma), drift[i] = phi drift[i-1] + step[i]: an AR(1) filter
        phi = math.exp(-1.0 / (GNSS_RATE_HZ * error.tau_s))
        step = rng.normal(0.0, error.sigma_m * math.sqrt(1.0 - phi * phi), size=t.size)
        step[0] = rng.normal(0.0, error.sigma_m)
        drift = lfilter([1.0], [1.0, -phi], step)
        alt = alt + drift + rng.normal(0.0, error.white_m, size=t.size)
    lat = ORIGIN_DEG[0] + (s - s[0]) / M_PER_DEG_LAT
    lon = np.full(t.size, ORIGIN_DEG[1])
    return EPOCH_S + t, lat, lon, alt
