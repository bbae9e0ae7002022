"""Frames to typed measurements and back, through a vehicle profile and its DBC(s).

Stateless: the checks that need history (counters, timeouts) keep their state in
``rx_checks.RxChecks``, which ``Codec.receive`` is given.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import can
import cantools
import cantools.database

from vehicle_stack.can.bit_layout import MessageLayout, message_layout
from vehicle_stack.can.checksums import ChecksumFn, scheme
from vehicle_stack.can.dbc_loader import load_dbc
from vehicle_stack.can.fields import SplitField
from vehicle_stack.can.frame_reader import Reader, Receiver, reader, receiver
from vehicle_stack.can.profile import MessageChecks, Profile
from vehicle_stack.can.rejected import Rejected
from vehicle_stack.errors import InputError
from vehicle_stack.messages import (
    Acceleration,
    GnssFix,
    Measurement,
    ReferencePosition,
    WheelSpeeds,
)

if TYPE_CHECKING:
    from vehicle_stack.can.rx_checks import RxChecks

ROLE_WHEEL_SPEEDS = "wheel_speeds"
ROLE_ACCELERATION = "acceleration"
ROLE_REFERENCE = "reference"

# What a profile's inputs must reach for the estimate not to be flagged degraded by its
# inputs themselves (``Codec.input_limits``): a tenth of the rate and a few times the step
# of the paper car's bus (Hyundai WHL_SPD11: 50 Hz, 0.03125 km/h; ESP12: 0.01 m/s^2).
MIN_WHEEL_RATE_HZ = 10.0
MAX_SPEED_STEP_MPS = 0.1
MAX_ACCEL_STEP_MPS2 = 0.05


def signal_range(sig: cantools.database.can.Signal) -> tuple[float, float]:
    """The physical values a signal can carry: its DBC minimum and maximum where they lie
    inside what its raw field represents, else that field's own range. opendbc writes raw
    bounds as physical ones in places (the RAV4's ``KINEMATICS.ACCEL_X``: 0 to 65535 on a
    10-bit field whose physical range is -18.4 to 18.3 m/s^2); clamping to those turned
    every negative acceleration into 0."""
    if sig.is_float:
        lo_f = -math.inf if sig.minimum is None else float(sig.minimum)
        return lo_f, math.inf if sig.maximum is None else float(sig.maximum)
    half = 2 ** (sig.length - 1)
    raw_lo, raw_hi = (-half, half - 1) if sig.is_signed else (0, 2 * half - 1)
    lo, hi = sorted((raw_lo * sig.scale + sig.offset, raw_hi * sig.scale + sig.offset))
    tol = abs(sig.scale) * 1e-6
    dbc_lo = lo if sig.minimum is None else float(sig.minimum)
    dbc_hi = hi if sig.maximum is None else float(sig.maximum)
    if lo - tol <= dbc_lo <= dbc_hi <= hi + tol:
        return dbc_lo, dbc_hi
    return lo, hi


@dataclass(frozen=True)
class RxMessage:
    """Everything needed to check and decode one received message."""

    name: str
    frame_id: int
    is_extended: bool
    length: int
    roles: tuple[str, ...]
    dbc_message: cantools.database.can.Message
    layout: MessageLayout | None  # shift-and-mask decode (None: cantools decodes)
    # a multiplexed message: its signals outside the multiplexing (the multiplexor itself),
    # read when the multiplexor has a value the DBC does not define (None: not multiplexed)
    mux_base: MessageLayout | None
    counter: SplitField | None
    checksum: SplitField | None
    checksum_fn: ChecksumFn | None
    valid: tuple[tuple[str, int], ...]
    invalid: tuple[tuple[str, float], ...]
    period_s: float | None
    timeout_s: float | None
    # decode and checks of one frame (``frame_reader``), made from the fields above
    read: Reader = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "read", reader(self))


@dataclass(frozen=True)
class InputLimits:
    """``Codec.input_limits``: the profile's wheel-speed rate (None: not known), the step
    of one raw count of the wheel speed and of the acceleration, and which of them fall
    short (``degraded``)."""

    wheel_speed_rate_hz: float | None
    wheel_speed_step_mps: float
    accel_step_mps2: float
    degraded: tuple[str, ...]

    def as_dict(self) -> dict[str, object]:
        """The replay JSON's ``input_limits`` (``degraded`` as a list)."""
        return {
            "wheel_speed_rate_hz": self.wheel_speed_rate_hz,
            "wheel_speed_step_mps": self.wheel_speed_step_mps,
            "accel_step_mps2": self.accel_step_mps2,
            "degraded": list(self.degraded),
        }


class Codec:
    """Decode the profile's messages into measurements; encode the stack's own messages."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self.messages: dict[str, cantools.database.can.Message] = {}
        for path in profile.dbc_paths():
            for msg in load_dbc(path).messages:
                self.messages[msg.name] = msg
        self._checks: dict[str, MessageChecks] = dict(profile.messages)
        self._tx: dict[str, tuple[SplitField | None, SplitField | None]] = {}
        self._tx_ranges: dict[str, list[tuple[str, float, float]]] = {}
        roles: dict[str, list[str]] = {}
        roles.setdefault(profile.wheel_speeds.message, []).append(ROLE_WHEEL_SPEEDS)
        roles.setdefault(profile.acceleration.message, []).append(ROLE_ACCELERATION)
        if profile.reference is not None:
            roles.setdefault(profile.reference.message, []).append(ROLE_REFERENCE)
        self.rx: dict[tuple[int, bool], RxMessage] = {}
        # the profile's other messages are monitored (rx checks, no role), but not the
        # stack's own output: a frame with a command or status id is not an input
        own = {m.message for m in (profile.command, profile.status) if m is not None}
        for name in self._checks:
            if name not in own:
                roles.setdefault(name, [])
        for name, msg_roles in roles.items():
            rx = self._rx_message(name, tuple(msg_roles))
            self.rx[(rx.frame_id, rx.is_extended)] = rx
        self._ws = profile.wheel_speeds
        self._acc = profile.acceleration
        self._ref = profile.reference
        self._check_signals()
        self._check_multiplexing()
        self._own_ids = {
            (self.messages[n].frame_id, self.messages[n].is_extended_frame) for n in own
        }
        # The live path, what ``Pipeline.process`` runs on every frame before the
        # estimator: ``receive(frame, checks) -> (rx, values)``, the lookup's frame checks,
        # decode, checksum, validity signals and the counter check against the RxChecks
        # ``checks``; raises Rejected. One generated function (``frame_reader.receiver``)
        # with a branch per message of plain integer signals; the others and every frame
        # it does not expect take ``receive_reference``, which does the same by its steps.
        self.receive: Receiver = receiver(self.rx.values(), self.receive_reference)

    def _check_signals(self) -> None:
        """Every signal the profile names exists in its message: a misspelt command
        signal must not silently send 0 N."""
        p = self.profile
        named: list[tuple[str, tuple[str | None, ...]]] = [
            (
                p.wheel_speeds.message,
                (p.wheel_speeds.fl, p.wheel_speeds.fr, p.wheel_speeds.rl, p.wheel_speeds.rr),
            ),
            (p.acceleration.message, (p.acceleration.signal,)),
        ]
        if p.reference is not None:
            named.append((p.reference.message, p.reference.signals()))
        if p.command is not None:
            named.append((p.command.message, (p.command.force, p.command.mode, p.command.v_ref)))
        if p.status is not None:
            st = p.status
            named.append((st.message, (st.state, st.estimator_mode, st.faults, st.s_est)))
        for name, signals in named:
            msg = self._message(name)
            for sig in signals:
                self._signal_check(msg, sig)

    def _check_multiplexing(self) -> None:
        """Wheel speeds and acceleration may be multiplexed signals (an OBD-II PID), the
        reference may not: its frames must each carry a position."""
        ref = self.profile.reference
        if ref is not None and self._message(ref.message).is_multiplexed():
            raise InputError(
                f"{self.profile.path}: reference message {ref.message!r} is multiplexed"
            )

    def _message(self, name: str) -> cantools.database.can.Message:
        try:
            return self.messages[name]
        except KeyError:
            raise InputError(
                f"{self.profile.path}: message {name!r} is not in {', '.join(self.profile.dbc)}"
            ) from None

    def _signal_check(self, msg: cantools.database.can.Message, signal: str | None) -> None:
        if signal is not None and signal not in {s.name for s in msg.signals}:
            raise InputError(f"{self.profile.path}: {msg.name} has no signal {signal!r}")

    def _field(
        self, msg: cantools.database.can.Message, names: str | list[str] | None
    ) -> SplitField | None:
        if names is None:
            return None
        signals = (names,) if isinstance(names, str) else tuple(names)
        for sig in signals:
            self._signal_check(msg, sig)
        return SplitField.of(msg, signals)

    def _rx_message(self, name: str, roles: tuple[str, ...]) -> RxMessage:
        msg = self._message(name)
        checks = self._checks.get(name, MessageChecks())
        for sig in (*checks.valid, *checks.invalid):
            self._signal_check(msg, sig)
        checksum_fn = None
        if checks.checksum is not None:
            if checks.checksum_scheme is None:
                raise InputError(f"{self.profile.path}: {name}: checksum without checksum_scheme")
            try:
                checksum_fn = scheme(checks.checksum_scheme)
            except KeyError as exc:
                raise InputError(f"{self.profile.path}: {name}: {exc.args[0]}") from None
        rate = checks.rate_hz
        if rate is None and msg.cycle_time:
            rate = 1000.0 / msg.cycle_time
        period = 1.0 / rate if rate else None
        return RxMessage(
            name=name,
            frame_id=msg.frame_id,
            is_extended=msg.is_extended_frame,
            length=msg.length,
            roles=roles,
            dbc_message=msg,
            layout=message_layout(msg),
            mux_base=_mux_base(msg),
            counter=self._field(msg, checks.counter),
            checksum=self._field(msg, checks.checksum),
            checksum_fn=checksum_fn,
            valid=tuple(checks.valid.items()),
            invalid=tuple(checks.invalid.items()),
            period_s=period,
            timeout_s=period * checks.timeout_periods if period else None,
        )

    def checks_of(self, name: str) -> RxMessage:
        """Checks and decoder of any message of the profile (e.g. to verify the stack's
        own output as a peer would)."""
        return self._rx_message(name, ())

    def rate_hz(self, name: str, default: float) -> float:
        """Expected rate of a received message (profile, else the DBC's cycle time)."""
        for rx in self.rx.values():
            if rx.name == name and rx.period_s:
                return 1.0 / rx.period_s
        return default

    def lookup(self, frame: can.Message) -> RxMessage:
        """The profile's message for this frame, after the frame-level checks."""
        if frame.is_error_frame:
            raise Rejected("error_frame")
        if frame.is_remote_frame:
            raise Rejected("remote_frame")
        key = (frame.arbitration_id, bool(frame.is_extended_id))
        rx = self.rx.get(key)
        if rx is None:
            raise Rejected("stack_output" if key in self._own_ids else "unknown_id")
        if frame.is_fd and len(frame.data) > 8:
            raise Rejected("fd_frame")
        if len(frame.data) != rx.length:
            raise Rejected("dlc_mismatch")
        return rx

    def decode(self, rx: RxMessage, data: bytes | bytearray) -> dict[str, float]:
        """Decode and verify the checksum and validity signals; raises Rejected.

        cantools' values (``decode_choices=False``), through the message's reader
        (``frame_reader``: generated for plain integer signals, else cantools). A
        multiplexed message gives the signals its multiplexor selects; a multiplexor
        value the DBC does not define (an OBD-II PID it does not list) is not an error:
        the frame gives its signals outside the multiplexing only."""
        return rx.read(data)[0]

    def receive_reference(
        self, frame: can.Message, checks: RxChecks
    ) -> tuple[RxMessage, dict[str, float]]:
        """``receive`` by its steps: ``lookup``, ``rx.read``, ``check_counter_value``."""
        rx = self.lookup(frame)
        values, counter = rx.read(frame.data)
        checks.check_counter_value(rx, counter)
        return rx, values

    def measurements(self, rx: RxMessage, t: float, values: dict[str, float]) -> list[Measurement]:
        """Typed measurements of a decoded frame (a message may serve several roles).

        A multiplexed frame whose multiplexor selects other signals than a role's (an
        OBD-II response to another PID than the vehicle speed's) is a good frame that
        measures nothing for that role."""
        out: list[Measurement] = []
        for role in rx.roles:
            if rx.mux_base is not None and not self._selected(role, values):
                continue
            if role == ROLE_WHEEL_SPEEDS:
                ws, k = self._ws, self._ws.scale
                out.append(
                    WheelSpeeds(
                        t,
                        values[ws.fl] * k,
                        values[ws.fr] * k,
                        values[ws.rl] * k,
                        values[ws.rr] * k,
                    )
                )
            elif role == ROLE_ACCELERATION:
                out.append(Acceleration(t, values[self._acc.signal] * self._acc.scale))
            elif role == ROLE_REFERENCE and self._ref is not None:
                out.append(self._reference(t, values))
        for m in out:
            for v in _floats(m):
                if not math.isfinite(v):
                    raise Rejected("non_finite", rx.name)
        return out

    def _selected(self, role: str, values: dict[str, float]) -> bool:
        """The role's signals are in a multiplexed frame's values (the reference is
        never multiplexed: ``_check_multiplexing``)."""
        if role == ROLE_WHEEL_SPEEDS:
            ws = self._ws
            return all(sig in values for sig in (ws.fl, ws.fr, ws.rl, ws.rr))
        if role == ROLE_ACCELERATION:
            return self._acc.signal in values
        return True

    def _reference(self, t: float, values: dict[str, float]) -> ReferencePosition | GnssFix:
        """The reference message: a GNSS fix (latitude/longitude) or a reference unit's
        distance along the road (the profile's ``[reference]``)."""
        ref = self._ref
        assert ref is not None
        valid = True if ref.valid is None else bool(values[ref.valid])
        if ref.latitude is not None and ref.longitude is not None:
            accuracy = math.nan if ref.accuracy is None else values[ref.accuracy]
            return GnssFix(t, values[ref.latitude], values[ref.longitude], valid, accuracy)
        assert ref.distance is not None
        speed = math.nan if ref.speed is None else values[ref.speed]
        return ReferencePosition(t, values[ref.distance], speed, valid)

    def input_limits(self) -> InputLimits:
        """The profile's speed and acceleration as the bus gives them: the wheel-speed rate
        (profile, else DBC cycle time), the step of one raw count of each in m/s and
        m/s^2, and ``degraded``: which of them falls short (``MIN_WHEEL_RATE_HZ``,
        ``MAX_SPEED_STEP_MPS``, ``MAX_ACCEL_STEP_MPS2``). An OBD-II speed (2 Hz, 1 km/h)
        is all three short of the paper car's bus: its estimate is degraded by its inputs,
        whatever the filter does."""
        ws, acc = self._ws, self._acc
        speed_sig = self.messages[ws.message].get_signal_by_name(ws.fl)
        accel_sig = self.messages[acc.message].get_signal_by_name(acc.signal)
        rate = self.rate_hz(ws.message, math.nan)
        speed_step = abs(float(speed_sig.scale) * ws.scale)
        accel_step = abs(float(accel_sig.scale) * acc.scale)
        degraded = []
        if not rate >= MIN_WHEEL_RATE_HZ:  # NaN (no rate known) is not a claim of one
            degraded.append("wheel_speed_rate")
        if speed_step > MAX_SPEED_STEP_MPS:
            degraded.append("wheel_speed_step")
        if accel_step > MAX_ACCEL_STEP_MPS2:
            degraded.append("accel_step")
        return InputLimits(
            rate if math.isfinite(rate) else None, speed_step, accel_step, tuple(degraded)
        )

    def encode(self, name: str, values: dict[str, float], counter: int = 0) -> bytes:
        """Encode one message of the profile's DBC with its counter and checksum.

        Values are clamped to each signal's range first (``signal_range``: cantools raises
        past the raw field), then the checksum is computed over the encoded frame and
        written in.
        """
        msg = self._message(name)
        checks = self._checks.get(name, MessageChecks())
        ranges = self._tx_ranges.get(name)
        if ranges is None:  # once per message: its signals' ranges do not change
            ranges = self._tx_ranges[name] = [(sig.name, *signal_range(sig)) for sig in msg.signals]
        full = {sig: min(max(float(values.get(sig, 0.0)), lo), hi) for sig, lo, hi in ranges}
        ctr, ck = self._tx_fields(name)
        if ctr is not None:
            ctr.assign(counter % ctr.modulo, full)
        if ck is not None:
            ck.assign(0, full)
        data = msg.encode(full, scaling=True, strict=False)
        if ck is not None and checks.checksum_scheme is not None:
            ctr_mask = ctr.mask if ctr is not None else bytes(len(data))
            value = scheme(checks.checksum_scheme)(msg.frame_id, data, ck.mask, ctr_mask)
            ck.assign(value, full)
            data = msg.encode(full, scaling=True, strict=False)
        return bytes(data)

    def _tx_fields(self, name: str) -> tuple[SplitField | None, SplitField | None]:
        """Counter and checksum fields of a message the stack sends (built once: each
        costs a cantools encode per signal)."""
        fields = self._tx.get(name)
        if fields is None:
            msg = self._message(name)
            checks = self._checks.get(name, MessageChecks())
            fields = (self._field(msg, checks.counter), self._field(msg, checks.checksum))
            self._tx[name] = fields
        return fields

    def frame(self, name: str, values: dict[str, float], counter: int, t: float) -> can.Message:
        msg = self._message(name)
        return can.Message(
            timestamp=float(t),
            arbitration_id=msg.frame_id,
            is_extended_id=msg.is_extended_frame,
            data=self.encode(name, values, counter),
        )


def _mux_base(msg: cantools.database.can.Message) -> MessageLayout | None:
    """The layout of a multiplexed message's signals outside the multiplexing."""
    if not msg.is_multiplexed():
        return None
    base = [copy.copy(s) for s in msg.signals if s.multiplexer_ids is None]
    for sig in base:
        sig.is_multiplexer = False  # a plain signal of the layout
    return message_layout(cantools.database.can.Message(msg.frame_id, msg.name, msg.length, base))


def _floats(m: Measurement) -> tuple[float, ...]:
    if isinstance(m, WheelSpeeds):
        return (m.fl, m.fr, m.rl, m.rr)
    if isinstance(m, Acceleration):
        return (m.a_sensor,)
    if isinstance(m, GnssFix):  # accuracy may be NaN: not given
        return (m.lat_deg, m.lon_deg)
    return (m.s_m,) if math.isnan(m.v_mps) else (m.s_m, m.v_mps)
