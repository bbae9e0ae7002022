"""The GNSS track of a log (``map track``): the profile's ``[reference]`` latitude and
longitude paired with its ``[reference_altitude]``, invalid fixes dropped and counted.

A logger's receiver sends position and altitude as two messages of one fix (the CANedge
sends ``gnss_pos`` and ``gnss_altitude`` 0.4 ms apart, about 1 Hz); each position is paired
with the nearest altitude within ``PAIR_S``. A fix is dropped, counted under the first
reason that applies: ``position_invalid`` (the valid flag off), ``position_accuracy``
(horizontal accuracy over the limit), ``altitude_missing`` (no altitude frame near it),
``altitude_invalid`` (its valid flag off, or below ``MIN_ALTITUDE_M``: a CANedge reads
-5400 m when it has no fix), ``altitude_accuracy`` (vertical accuracy over the limit).
Frames of either message that cannot be decoded are counted as ``undecodable``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import can
import numpy as np
import numpy.typing as npt

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.errors import InputError

PAIR_S = 0.5  # half the period of a 1 Hz receiver: a position and its own altitude
MIN_ALTITUDE_M = -1000.0  # below any road on Earth (the Dead Sea shore is at -430 m)
DROP_REASONS = (
    "position_invalid",
    "position_accuracy",
    "altitude_missing",
    "altitude_invalid",
    "altitude_accuracy",
)

FloatArray = npt.NDArray[np.float64]


@dataclass
class GnssTrack:
    """The fixes kept, on the log's clock, and how many were read and dropped (by reason)."""

    t_s: FloatArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    alt_m: FloatArray
    fixes: int  # position frames decoded
    altitudes: int  # altitude frames decoded
    dropped: Counter[str] = field(default_factory=Counter)
    undecodable: int = 0


@dataclass
class _Series:
    t: list[float] = field(default_factory=list)
    value: list[tuple[float, ...]] = field(default_factory=list)


def gnss_track(
    frames: Iterable[can.Message],
    codec: Codec,
    max_accuracy_m: float,
    max_altitude_accuracy_m: float,
) -> GnssTrack:
    """The track of ``frames`` through the codec's profile (see the module docstring)."""
    p = codec.profile
    ref, alt = p.reference, p.reference_altitude
    lat_sig = ref.latitude if ref is not None else None
    lon_sig = ref.longitude if ref is not None else None
    if ref is None or lat_sig is None or lon_sig is None or alt is None:
        raise InputError(
            f"{p.path}: map track needs a GNSS [reference] (latitude, longitude) "
            "and a [reference_altitude]"
        )
    pos_rx, alt_rx = codec.checks_of(ref.message), codec.checks_of(alt.message)
    for rx, sig in ((alt_rx, alt.altitude), (alt_rx, alt.valid), (alt_rx, alt.accuracy)):
        if sig is not None and sig not in {s.name for s in rx.dbc_message.signals}:
            raise InputError(f"{p.path}: {rx.name} has no signal {sig!r}")
    pos_key = (pos_rx.frame_id, pos_rx.is_extended)
    alt_key = (alt_rx.frame_id, alt_rx.is_extended)
    pos, alts = _Series(), _Series()
    undecodable = 0
    for frame in frames:
        key = (frame.arbitration_id, bool(frame.is_extended_id))
        if frame.is_error_frame or frame.is_remote_frame or key not in (pos_key, alt_key):
            continue
        rx = pos_rx if key == pos_key else alt_rx
        try:
            if len(frame.data) != rx.length:
                raise Rejected("dlc_mismatch")
            v = codec.decode(rx, frame.data)
        except Rejected:
            undecodable += 1
            continue
        if key == pos_key:
            pos.t.append(float(frame.timestamp))
            pos.value.append((v[lat_sig], v[lon_sig], _flag(v, ref.valid), _num(v, ref.accuracy)))
        else:
            alts.t.append(float(frame.timestamp))
            alts.value.append((v[alt.altitude], _flag(v, alt.valid), _num(v, alt.accuracy)))
    track = _pair(pos, alts, max_accuracy_m, max_altitude_accuracy_m)
    track.undecodable = undecodable
    return track


def _flag(values: dict[str, float], name: str | None) -> float:
    return 1.0 if name is None else float(values[name] != 0)


def _num(values: dict[str, float], name: str | None) -> float:
    return math.nan if name is None else float(values[name])


def _pair(
    pos: _Series, alts: _Series, max_accuracy_m: float, max_altitude_accuracy_m: float
) -> GnssTrack:
    """Each position with its nearest altitude; the drop reasons in their order."""
    t = np.asarray(pos.t, dtype=float)
    pv = np.asarray(pos.value, dtype=float).reshape(-1, 4)
    ta = np.asarray(alts.t, dtype=float)
    av = np.asarray(alts.value, dtype=float).reshape(-1, 3)
    lat, lon, p_valid, p_acc = pv.T
    if ta.size:
        order = np.argsort(ta, kind="stable")
        ta, av = ta[order], av[order]
        j = np.clip(np.searchsorted(ta, t), 1, ta.size) - 1
        nxt = np.minimum(j + 1, ta.size - 1)
        j = np.where(np.abs(ta[nxt] - t) < np.abs(ta[j] - t), nxt, j)
        near = np.abs(ta[j] - t) <= PAIR_S
        alt, a_valid, a_acc = av[j].T
    else:
        near = np.zeros(t.size, dtype=bool)
        alt = a_valid = a_acc = np.full(t.size, math.nan)
    finite = np.isfinite(lat) & np.isfinite(lon)
    tests = {
        "position_invalid": (p_valid == 0) | ~finite,
        "position_accuracy": p_acc > max_accuracy_m,  # NaN (not given) passes
        "altitude_missing": ~near,
        "altitude_invalid": (a_valid == 0) | ~(alt >= MIN_ALTITUDE_M),
        "altitude_accuracy": a_acc > max_altitude_accuracy_m,
    }
    dropped: Counter[str] = Counter()
    keep = np.ones(t.size, dtype=bool)
    for reason in DROP_REASONS:
        bad = keep & tests[reason]
        dropped[reason] = int(bad.sum())
        keep &= ~bad
    return GnssTrack(
        t_s=t[keep],
        lat_deg=lat[keep],
        lon_deg=lon[keep],
        alt_m=alt[keep],
        fixes=int(t.size),
        altitudes=int(ta.size),
        dropped=dropped,
    )
