"""Fast readers of the log formats that dominate real use, by suffix (as python-can's
``MESSAGE_READERS``): each gives exactly python-can's frames, and python-can's reader's
error on a line it refuses (``BadLine``), faster. ``io/logs.py`` uses them for these
suffixes and python-can's readers for the others (and for a file a fast reader does not
take: ``Unsupported``)."""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from typing import Any, TextIO

import can
from can.io.generic import MessageReader

from vehicle_stack.io.readers import asc, blf, candump
from vehicle_stack.io.readers.lines import BadLine, ReadError, Unsupported

TextRecords = Callable[[TextIO], Iterator[can.Message | BadLine]]

BinaryRecords = Callable[[Any, Callable[[], MessageReader]], Iterator[can.Message]]

TEXT_READERS: dict[str, TextRecords] = {".log": candump.records, ".asc": asc.records}
# on python-can's reader of the file (its header read), with a way to open a fresh one
BINARY_READERS: dict[str, BinaryRecords] = {".blf": blf.records}


def frame_fields(m: can.Message) -> tuple[Any, ...]:
    """Every field of a frame, the timestamp's type and bits too: what "python-can's
    frames exactly" compares (the tests, the benchmark)."""
    return (
        type(m.timestamp),
        struct.pack("<d", m.timestamp),
        m.arbitration_id,
        m.is_extended_id,
        m.is_remote_frame,
        m.is_error_frame,
        m.is_fd,
        m.bitrate_switch,
        m.error_state_indicator,
        m.dlc,
        type(m.data),
        bytes(m.data),
        m.channel,
        m.is_rx,
    )


__all__ = [
    "BINARY_READERS",
    "TEXT_READERS",
    "BadLine",
    "BinaryRecords",
    "ReadError",
    "TextRecords",
    "Unsupported",
    "frame_fields",
]
