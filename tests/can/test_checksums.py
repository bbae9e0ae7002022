"""Checksums: the stack's CRC-8/SAE-J1850 (vs_crc8) against a bitwise reference, the scheme
lookup, and the opendbc schemes (Toyota sum, Hyundai nibble) by hand."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.can import checksums
from vehicle_stack.can.checksums import hyundai_nibble, toyota_sum, vs_crc8


def crc8_sae_j1850_bitwise(data: bytes) -> int:
    """Reference CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, no reflection, xorout 0xFF),
    bit by bit, independent of the package's table."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def test_crc8_sae_j1850_catalogue_check_value() -> None:
    assert crc8_sae_j1850_bitwise(b"123456789") == 0x4B
    crc = 0xFF
    for byte in b"123456789":
        crc = checksums._CRC8_SAE_J1850[crc ^ byte]
    assert crc ^ 0xFF == 0x4B


def test_vs_crc8_is_crc_over_id_little_endian_then_bytes_0_to_6() -> None:
    rng = np.random.default_rng(11)
    for _ in range(300):
        frame_id = int(rng.integers(0, 0x800))
        data = bytes(rng.integers(0, 256, size=8, dtype=np.uint8))
        expected = crc8_sae_j1850_bitwise(frame_id.to_bytes(2, "little") + data[:7])
        assert vs_crc8(frame_id, data) == expected
        # the last byte (the checksum itself) is not covered
        assert vs_crc8(frame_id, data[:7] + bytes([data[7] ^ 0xFF])) == expected


def test_checksum_scheme_lookup() -> None:
    assert checksums.scheme("vs_crc8") is vs_crc8
    with pytest.raises(KeyError, match="vs_crc8"):
        checksums.scheme("nope")


def test_checksum_schemes_by_hand() -> None:
    # Toyota: length + id bytes + data but the last
    data = bytes([1, 2, 3, 4, 5, 6, 7, 0])
    assert toyota_sum(0xB4, data, b"", b"") == (8 + 0xB4 + 28) & 0xFF
    # Hyundai nibble sum, checksum nibble (low nibble of byte 7) zeroed first
    mask = bytes(7) + b"\x0f"
    d = bytes([0x12, 0, 0, 0, 0, 0, 0, 0x3A])  # nibbles 1 + 2 + 3 (A masked) = 6
    assert hyundai_nibble(0x260, d, mask, b"") == 10
