"""Counter and checksum fields, which some cars split over several signals.

Hyundai's WHL_SPD11 carries its 4-bit counter as two 2-bit signals (LSB, MSB) and its
checksum likewise; a field lists its signals LSB first and reads or writes the whole.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cantools.database


@dataclass(frozen=True)
class SplitField:
    signals: tuple[str, ...]  # LSB first
    lengths: tuple[int, ...]
    mask: bytes  # the frame bits the field occupies

    @classmethod
    def of(cls, msg: cantools.database.can.Message, names: tuple[str, ...]) -> SplitField:
        lengths = tuple(msg.get_signal_by_name(n).length for n in names)
        mask = bytearray(msg.length)
        for n in names:
            raw = {s.name: 0 for s in msg.signals}
            raw[n] = (1 << msg.get_signal_by_name(n).length) - 1
            bits = msg.encode(raw, scaling=False, strict=False, padding=False)
            for i, b in enumerate(bits):
                mask[i] |= b
        return cls(names, lengths, bytes(mask))

    @cached_property
    def modulo(self) -> int:
        return 1 << sum(self.lengths)

    def value(self, values: dict[str, float]) -> int:
        out, shift = 0, 0
        for name, length in zip(self.signals, self.lengths, strict=True):
            out |= (int(values[name]) & ((1 << length) - 1)) << shift
            shift += length
        return out

    def assign(self, value: int, values: dict[str, float]) -> None:
        shift = 0
        for name, length in zip(self.signals, self.lengths, strict=True):
            values[name] = (value >> shift) & ((1 << length) - 1)
            shift += length
