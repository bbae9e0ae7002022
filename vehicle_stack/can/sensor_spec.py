"""What a profile's bus gives the localization bound: the rates and resolutions of the
wheel speeds and the accelerometer (``map assess``, ``experiment map-assess``), as the
pure ``estimation.assess.SensorSpec``."""

from __future__ import annotations

import math

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import Profile
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.assess import SensorSpec


def sensor_spec(profile: Profile) -> SensorSpec:
    """The profile's inputs through its DBC (``Codec.input_limits``, ``Codec.rate_hz``);
    a profile that names no rate for either is bad input."""
    codec = Codec(profile)
    limits = codec.input_limits()
    wheel_rate = limits.wheel_speed_rate_hz
    imu_rate = codec.rate_hz(profile.acceleration.message, math.nan)
    if wheel_rate is None or not imu_rate > 0.0:
        raise InputError(
            f"profile {profile.name}: no rate for its wheel speeds or acceleration (give "
            "rate_hz under [messages.NAME], or a cycle time in the DBC)"
        )
    ws = profile.wheel_speeds
    return SensorSpec(
        profile.name,
        wheel_rate,
        imu_rate,
        limits.wheel_speed_step_mps,
        limits.accel_step_mps2,
        len({ws.fl, ws.fr, ws.rl, ws.rr}),
        limits.degraded,
    )
