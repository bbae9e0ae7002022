"""Where each signal of a DBC message sits in the frame, read as one integer.

cantools decodes through several Python layers per signal; a message whose signals are
all plain integers (no multiplexing, no IEEE floats) can instead be read as one integer
per byte order and each signal taken out by a shift and a mask. ``decode_frame`` gives
exactly cantools' ``Message.decode(data, decode_choices=False, scaling=True)`` values:
the raw integer for a signal without scaling (scale 1, offset 0), else
``raw * scale + offset`` with the signal's own scale and offset (so an int where cantools
gives an int, the same double where it gives a float). ``batch_decode`` applies the same
layout to a whole log with numpy.
"""

from __future__ import annotations

from typing import NamedTuple

import cantools.database


class SignalLayout(NamedTuple):
    name: str
    big_endian: bool
    shift: int  # of the signal's least significant bit in the frame's integer
    length: int
    signed: bool
    scaled: bool  # False: cantools returns the raw integer
    scale: float
    offset: float


# name, shift, mask, sign bit (0: unsigned), 2**length, scaled, scale, offset
Extract = tuple[str, int, int, int, int, bool, float, float]


class MessageLayout(NamedTuple):
    length: int  # bytes
    orders: tuple[tuple[str, tuple[Extract, ...]], ...]  # ("little" | "big", extracts)
    names: tuple[str, ...] | None  # the message's signal order, when both orders mix
    signals: tuple[SignalLayout, ...]


def signal_layout(sig: cantools.database.can.Signal, length_bytes: int) -> SignalLayout:
    """The signal's bit position; Motorola (big endian) start bits are the DBC's: the MSB
    in sawtooth numbering."""
    if sig.byte_order == "little_endian":
        shift = sig.start
        big = False
    else:
        msb = 8 * (sig.start // 8) + 7 - sig.start % 8  # index from the frame's first bit
        shift = 8 * length_bytes - msb - sig.length
        big = True
    scaled = not (sig.scale == 1 and sig.offset == 0)
    return SignalLayout(
        sig.name, big, shift, sig.length, sig.is_signed, scaled, sig.scale, sig.offset
    )


def message_layout(msg: cantools.database.can.Message) -> MessageLayout | None:
    """The layout of a message of plain integer signals; None for a multiplexed message,
    one with float signals, or one cantools cannot decode at all (overlapping signals):
    those stay with cantools."""
    if msg.is_multiplexed() or any(s.is_float for s in msg.signals):
        return None
    try:
        msg.decode(bytes(msg.length), decode_choices=False)
    except Exception:  # cantools' DecodeError and the bitstruct errors under it
        return None
    sigs = tuple(signal_layout(s, msg.length) for s in msg.signals)
    if any(s.shift < 0 for s in sigs):
        return None  # a signal past the frame's end: cantools' error handling applies

    def extracts(big: bool) -> tuple[Extract, ...]:
        return tuple(
            (
                s.name,
                s.shift,
                (1 << s.length) - 1,
                1 << (s.length - 1) if s.signed else 0,
                1 << s.length,
                s.scaled,
                s.scale,
                s.offset,
            )
            for s in sigs
            if s.big_endian == big
        )

    orders = tuple(
        (order, ex) for order, ex in (("little", extracts(False)), ("big", extracts(True))) if ex
    )
    names = tuple(s.name for s in sigs) if len(orders) > 1 else None
    return MessageLayout(msg.length, orders, names, sigs)


def decode_frame(layout: MessageLayout, data: bytes) -> dict[str, float]:
    """cantools' scaled values of one frame of exactly ``layout.length`` bytes."""
    out: dict[str, float] = {}
    for order, extracts in layout.orders:
        x = int.from_bytes(data, order)  # type: ignore[arg-type]
        for name, shift, mask, sign, full, scaled, scale, offset in extracts:
            r = (x >> shift) & mask
            if r & sign:
                r -= full
            out[name] = r * scale + offset if scaled else r
    if layout.names is not None:  # cantools' order
        return {n: out[n] for n in layout.names}
    return out
