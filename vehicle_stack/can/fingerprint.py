"""Which vehicle profile a log comes from (``--profile auto``), from its first seconds.

As openpilot fingerprints a car by the ids and lengths of the CAN frames it sees first:
the frames of the first seconds give a set of (id, length). A profile fits when its
wheel-speed and acceleration messages are in that set with their DBC length; among the
profiles that fit (or, when none does, among all: the closest), the one that explains the
largest share of the ids seen wins. A profile explains the ids of its ``fingerprint``
(the ids and lengths seen on a real bus of that car) and of the messages it reads; a
profile without a fingerprint, those of every message its DBCs define.

The DBCs are read for their message table only (``BO_`` lines: id, name, length), not
loaded with cantools (0.6 s for opendbc's Hyundai file): fingerprinting costs the reading
of the first seconds of the log. Works on any source of frames (``can.Message``).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import can

from vehicle_stack.can.profile import PROFILE_DIR, Profile, load_profile
from vehicle_stack.errors import InputError

MIN_WINDOW_S = 5.0  # the frames of at least this long (unless the log is shorter)
# ... and, while no profile fits, up to this long: a logger's own GNSS/IMU channel may
# start 16 s into the file (CANedge), after its OBD responses
MAX_WINDOW_S = 30.0
MAX_FRAMES = 10_000  # never more frames than this (4.4 s of a 2,300 frames/s Hyundai bus)
FIRST_PROFILE = "vehicle_stack"  # the stack's own bus comes first among equals
ID_MASK = 0x1FFFFFFF  # a DBC id without its extended flag (bit 31)

_BO = re.compile(r"^BO_\s+(\d+)\s+(\w+)\s*:\s*(\d+)", re.MULTILINE)

Key = tuple[int, int]  # (arbitration id, length)


@functools.cache
def dbc_messages(path: Path) -> dict[str, Key]:
    """Message name -> (id, length) from a DBC's ``BO_`` lines."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"{path}: cannot read DBC: {exc.strerror or exc}") from None
    return {m[2]: (int(m[1]) & ID_MASK, int(m[3])) for m in _BO.finditer(text)}


def _hex_id(profile: Profile, text: str) -> int:
    try:
        return int(text, 16)
    except ValueError:
        raise InputError(f"{profile.path}: fingerprint id {text!r} is not hex") from None


@dataclass(frozen=True)
class Candidate:
    """A profile as the fingerprint sees it."""

    name: str
    required: tuple[tuple[str, Key], ...]  # wheel speeds, acceleration: (message, key)
    known: frozenset[Key]  # the (id, length) pairs it explains

    @classmethod
    def of(cls, profile: Profile) -> Candidate:
        messages: dict[str, Key] = {}
        for path in profile.dbc_paths():
            messages.update(dbc_messages(path))

        def key(name: str) -> Key:
            if name not in messages:
                raise InputError(f"{profile.path}: message {name!r} is not in its DBC")
            return messages[name]

        roles = [profile.wheel_speeds.message, profile.acceleration.message]
        required = tuple((name, key(name)) for name in roles)
        if profile.fingerprint:
            reads = {key(n) for n in (*roles, *profile.messages)}
            bus = {(_hex_id(profile, k), dlc) for k, dlc in profile.fingerprint.items()}
            known = frozenset(bus | reads)
        else:
            known = frozenset(messages.values())
        return cls(profile.name, required, known)


def bundled_candidates() -> list[Candidate]:
    """Every bundled profile (``dbc/profiles``), the stack's own first."""
    names = sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))
    names.sort(key=lambda n: n != FIRST_PROFILE)
    return [Candidate.of(load_profile(n)) for n in names]


@dataclass(frozen=True)
class Match:
    """How one profile matches the ids seen."""

    profile: str
    missing: tuple[str, ...]  # its required messages not seen: "WHL_SPD11 (0x386)"
    required: int  # how many it requires
    explained: int  # ids seen that it explains
    unseen: int  # ids it explains that were not seen

    @property
    def fits(self) -> bool:
        return not self.missing

    def rank(self, seen: int) -> tuple[int, float, int]:
        share = self.explained / seen if seen else 0.0
        return (self.required - len(self.missing), share, -self.unseen)


@dataclass(frozen=True)
class Fingerprint:
    """The profiles ranked on the first frames of a log, best first."""

    matches: tuple[Match, ...]
    seen: int  # distinct (id, length) pairs
    frames: int  # frames looked at
    window_s: float  # the time they span

    @property
    def best(self) -> Match:
        return self.matches[0]

    def line(self) -> str:
        """One line: the pick, or that none fits and the closest."""
        b = self.best
        where = f"{b.explained} of the {self.seen} ids of the first {self.window_s:.1f} s are its"
        if b.fits:
            return f"profile auto: {b.profile} ({where})"
        return (
            f"profile auto: no profile fits the log; the closest is {b.profile} "
            f"({where}; it misses {', '.join(b.missing)})"
        )

    def json(self) -> dict[str, object]:
        return {
            "profile": self.best.profile,
            "fits": self.best.fits,
            "frames": self.frames,
            "window_s": self.window_s,
            "ids": self.seen,
            "candidates": [
                {
                    "profile": m.profile,
                    "fits": m.fits,
                    "missing": list(m.missing),
                    "explained": m.explained,
                }
                for m in self.matches
            ],
        }


def _match(c: Candidate, seen: set[Key]) -> Match:
    missing = tuple(f"{name} (0x{key[0]:X})" for name, key in c.required if key not in seen)
    explained = len(seen & c.known)
    return Match(c.name, missing, len(c.required), explained, len(c.known) - explained)


def fingerprint(
    frames: Iterable[can.Message],
    candidates: Sequence[Candidate],
    min_window_s: float = MIN_WINDOW_S,
    max_window_s: float = MAX_WINDOW_S,
    max_frames: int = MAX_FRAMES,
) -> Fingerprint:
    """Rank the candidates on the first frames: at least ``min_window_s`` of them, then
    until one fits, at most ``max_window_s`` or ``max_frames``. Error and remote frames
    and frames with a bad stamp are left out."""
    if not candidates:
        raise ValueError("no candidate profiles")
    seen: set[Key] = set()
    fits = False
    n = 0
    t0 = t_last = None
    for frame in frames:
        n += 1
        ts = frame.timestamp
        if frame.is_error_frame or frame.is_remote_frame or not abs(ts) <= 1e11:
            continue
        if t0 is None:
            t0 = ts
        t_last = ts if t_last is None else max(t_last, ts)
        key = (frame.arbitration_id, len(frame.data))
        if key not in seen:
            seen.add(key)
            fits = fits or any(all(k in seen for _, k in c.required) for c in candidates)
        elapsed = t_last - t0
        if elapsed >= max_window_s or n >= max_frames or (fits and elapsed >= min_window_s):
            break
    matches = [_match(c, seen) for c in candidates]
    n_seen = len(seen)
    order = sorted(range(len(matches)), key=lambda i: (matches[i].rank(n_seen), -i), reverse=True)
    ranked = tuple(matches[i] for i in order)
    window = float(t_last - t0) if t0 is not None and t_last is not None else 0.0
    return Fingerprint(ranked, len(seen), n, window)
