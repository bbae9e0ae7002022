"""Checksum schemes of the buses the stack reads and writes.

Each scheme computes the value the checksum field must carry for a frame, from the frame
id, its data, and the bit masks of its checksum and counter fields. The stack's own
scheme is written out here (a 256-entry CRC table is shorter than a dependency); the
vehicle schemes follow the algorithms of opendbc's safety code (dbc/opendbc/README.md),
checked against real frames in the tests.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

ChecksumFn = Callable[[int, bytes, bytes, bytes], int]


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_SAE_J1850 = _crc8_table(0x1D)


def vs_crc8(
    frame_id: int, data: bytes, checksum_mask: bytes = b"", counter_mask: bytes = b""
) -> int:
    """The stack's own scheme: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF).

    Covers the frame id (two bytes, little endian, so a frame read under the wrong id
    fails) and every data byte but the last, which holds the checksum.
    """
    crc = 0xFF
    for byte in (frame_id & 0xFF, (frame_id >> 8) & 0xFF, *data[:-1]):
        crc = _CRC8_SAE_J1850[crc ^ byte]
    return crc ^ 0xFF


def vs_crc8_source(frame_id: int, length: int) -> str:
    """``vs_crc8(frame_id, data)`` of a frame of ``length`` bytes as one Python expression
    over ``data`` and the table ``CRC8`` (``SOURCE_NAMES``), for the readers that
    ``can/frame_reader.py`` generates: the id's two bytes folded into the start value,
    then one table step per data byte but the last, unrolled."""
    crc = 0xFF
    for byte in (frame_id & 0xFF, (frame_id >> 8) & 0xFF):
        crc = _CRC8_SAE_J1850[crc ^ byte]
    expr = f"0x{crc:02x}"
    for i in range(length - 1):
        expr = f"CRC8[{expr} ^ data[{i}]]"
    return f"{expr} ^ 0xff"


def toyota_sum(frame_id: int, data: bytes, checksum_mask: bytes, counter_mask: bytes) -> int:
    """Toyota: (length + the id's bytes + every data byte but the last) & 0xFF."""
    total = len(data)
    addr = frame_id
    while addr:
        total += addr & 0xFF
        addr >>= 8
    return (total + sum(data[:-1])) & 0xFF


def hyundai_nibble(frame_id: int, data: bytes, checksum_mask: bytes, counter_mask: bytes) -> int:
    """Hyundai EMS16 / SCC12 style: (16 - sum of all nibbles, checksum bits zeroed) % 16."""
    total = 0
    for b, m in zip(data, checksum_mask, strict=True):
        b &= ~m & 0xFF
        total += (b & 0xF) + (b >> 4)
    return (16 - total % 16) % 16


def hyundai_whl_spd11(frame_id: int, data: bytes, checksum_mask: bytes, counter_mask: bytes) -> int:
    """Hyundai WHL_SPD11: popcount of every bit outside the counter and checksum fields,
    XOR 9, & 0xF."""
    bits = 0
    for b, cm, km in zip(data, checksum_mask, counter_mask, strict=True):
        bits += bin(b & ~(cm | km) & 0xFF).count("1")
    return (bits ^ 9) & 0xF


SCHEMES: dict[str, ChecksumFn] = {
    "vs_crc8": vs_crc8,
    "toyota_sum": toyota_sum,
    "hyundai_nibble": hyundai_nibble,
    "hyundai_whl_spd11": hyundai_whl_spd11,
}


# the schemes the generated readers write out inline (the others they call): the source of
# the value for a frame id and length, an expression over ``data`` and SOURCE_NAMES
INLINE: Mapping[ChecksumFn, Callable[[int, int], str]] = {vs_crc8: vs_crc8_source}
SOURCE_NAMES: Mapping[str, object] = {"CRC8": _CRC8_SAE_J1850}


def scheme(name: str) -> ChecksumFn:
    """Look up a checksum scheme by name (KeyError names the known ones)."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise KeyError(f"unknown checksum scheme {name!r} (known: {', '.join(SCHEMES)})") from None
