"""Checksum schemes of the buses the stack reads and writes.

Each scheme computes the value the checksum signal must carry for a frame. The stack's
own scheme is written out here (a 256-entry CRC table is shorter than a dependency);
the vehicle schemes follow the algorithms in opendbc (see ``dbc/profiles/README.md``).
"""

from __future__ import annotations

from collections.abc import Callable

ChecksumFn = Callable[[int, bytes], int]


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_SAE_J1850 = _crc8_table(0x1D)


def vs_crc8(frame_id: int, data: bytes) -> int:
    """The stack's own scheme: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF).

    Covers the frame id (two bytes, little endian, so a frame read under the wrong id
    fails) and every data byte but the last, which holds the checksum.
    """
    crc = 0xFF
    for byte in (frame_id & 0xFF, (frame_id >> 8) & 0xFF, *data[:-1]):
        crc = _CRC8_SAE_J1850[crc ^ byte]
    return crc ^ 0xFF


SCHEMES: dict[str, ChecksumFn] = {
    "vs_crc8": vs_crc8,
}


def scheme(name: str) -> ChecksumFn:
    """Look up a checksum scheme by name (KeyError names the known ones)."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise KeyError(f"unknown checksum scheme {name!r} (known: {', '.join(SCHEMES)})") from None
