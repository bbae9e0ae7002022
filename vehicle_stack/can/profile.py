"""Vehicle profiles (``dbc/profiles/NAME.toml``): where a car's bus carries each measurement.

Adding a car is a file, not code: the DBC(s), the message and signals of each wheel speed
and of the longitudinal acceleration, unit scale and sign, the counter/checksum of each
message, and where commands go if the car takes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vehicle_stack.errors import InputError
from vehicle_stack.io.tomlconf import from_dict, read_toml

PROFILE_DIR = Path(__file__).resolve().parent.parent / "data" / "dbc" / "profiles"


@dataclass(frozen=True)
class MessageChecks:
    """Rx checks of one message."""

    counter: str | list[str] | None = None  # a list: one field split over signals, LSB first
    checksum: str | list[str] | None = None
    checksum_scheme: str | None = None
    valid: dict[str, int] = field(default_factory=dict)  # signal -> value it must have
    invalid: dict[str, float] = field(default_factory=dict)  # signal -> "not available" value
    rate_hz: float | None = None  # None: from the DBC's GenMsgCycleTime
    timeout_periods: float = 5.0


@dataclass(frozen=True)
class WheelSpeedSignals:
    message: str
    fl: str
    fr: str
    rl: str
    rr: str
    scale: float = 1.0  # decoded unit -> m/s


@dataclass(frozen=True)
class AccelerationSignal:
    message: str
    signal: str
    scale: float = 1.0  # decoded unit -> m/s^2, sign included


@dataclass(frozen=True)
class ReferenceSignals:
    """The position reference on the bus (evaluation only): either the distance along the
    road (and its speed) of a reference unit (the simulator's ``VS_REF_POSITION``), or a
    GNSS receiver's latitude and longitude, projected onto the map's s (docs/reference.md).
    ``valid``: a fix counts only where it is nonzero; ``accuracy``: the fix's horizontal
    accuracy in m (fixes beyond ``[reference] max_accuracy_m`` of the config are dropped)."""

    message: str
    distance: str | None = None
    speed: str | None = None
    latitude: str | None = None
    longitude: str | None = None
    valid: str | None = None
    accuracy: str | None = None

    def __post_init__(self) -> None:
        gnss = (self.latitude is not None, self.longitude is not None)
        if gnss[0] != gnss[1]:
            raise ValueError("reference: latitude and longitude go together")
        if (self.distance is None) == (not gnss[0]):
            raise ValueError("reference: name either distance or latitude and longitude")
        if self.speed is not None and self.distance is None:
            raise ValueError("reference: speed goes with distance")

    @property
    def gnss(self) -> bool:
        """A GNSS position (latitude/longitude), not a distance along the road."""
        return self.latitude is not None

    def signals(self) -> tuple[str | None, ...]:
        return (
            self.distance,
            self.speed,
            self.latitude,
            self.longitude,
            self.valid,
            self.accuracy,
        )


@dataclass(frozen=True)
class AltitudeSignals:
    """The GNSS altitude beside the ``[reference]`` position (``map track``: the grade map
    from the bus GNSS): its message, the altitude in m, a valid flag (a fix counts only
    where it is nonzero) and the vertical accuracy in m."""

    message: str
    altitude: str
    valid: str | None = None
    accuracy: str | None = None


@dataclass(frozen=True)
class CommandSignals:
    message: str
    force: str
    mode: str
    v_ref: str | None = None


@dataclass(frozen=True)
class StatusSignals:
    message: str
    state: str
    estimator_mode: str
    faults: str
    s_est: str


@dataclass(frozen=True)
class Profile:
    name: str
    dbc: list[str]
    wheel_speeds: WheelSpeedSignals
    acceleration: AccelerationSignal
    description: str = ""
    messages: dict[str, MessageChecks] = field(default_factory=dict)
    reference: ReferenceSignals | None = None
    reference_altitude: AltitudeSignals | None = None
    command: CommandSignals | None = None
    status: StatusSignals | None = None
    # hex id -> length of the frames a real bus of this car carries, as openpilot's
    # fingerprints: what ``--profile auto`` matches a log on (can/fingerprint.py)
    fingerprint: dict[str, int] = field(default_factory=dict)
    path: str = ""  # the file it was read from (set by load_profile)

    def dbc_paths(self) -> list[Path]:
        base = Path(self.path).parent
        return [(base / p).resolve() for p in self.dbc]


def load_profile(name_or_path: str) -> Profile:
    """Load a profile by name (bundled ``dbc/profiles/NAME.toml``) or by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = PROFILE_DIR / f"{name_or_path}.toml"
        if not path.exists():
            known = sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))
            raise InputError(f"unknown profile {name_or_path!r} (known: {', '.join(known)})")
    data = read_toml(path)
    data["path"] = str(path)
    return from_dict(Profile, data, str(path))
