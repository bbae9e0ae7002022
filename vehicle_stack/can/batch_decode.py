"""Decode every frame of one message in a log at once (numpy), for offline analysis.

The frames of one id are stacked as an (n, length) uint8 array, read as one 64-bit
integer per frame and byte order, and each signal is taken out with the shift and mask
of its ``bit_layout`` (start bit, length, byte order, sign from the DBC), then scaled as
cantools does: the same values as ``Message.decode(data, decode_choices=False)`` frame by
frame (tests/can/test_batch_decode.py checks the bundled drives). Frames up to 8 bytes;
multiplexed messages and float signals are not handled (``message_layout`` is None).

The replay itself still decodes frame by frame: the pipeline checks and uses each frame
as it comes (counters, timeouts, rejections in order), so this is a library function.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import can
import cantools.database
import numpy as np
import numpy.typing as npt

from vehicle_stack.can.bit_layout import message_layout

U8 = npt.NDArray[np.uint8]
Column = npt.NDArray[Any]  # int64 or float64, as cantools gives int or float


def frames_by_id(frames: Iterable[can.Message]) -> dict[tuple[int, bool], U8]:
    """The data of a log's frames as one (n, length) uint8 array per (id, extended);
    an id seen with several lengths keeps the frames of its first length."""
    chunks: dict[tuple[int, bool], list[bytes]] = {}
    lengths: dict[tuple[int, bool], int] = {}
    for f in frames:
        if f.is_error_frame or f.is_remote_frame:
            continue
        key = (f.arbitration_id, bool(f.is_extended_id))
        n = lengths.setdefault(key, len(f.data))
        if len(f.data) == n:
            chunks.setdefault(key, []).append(bytes(f.data))
    return {
        key: np.frombuffer(b"".join(c), dtype=np.uint8).reshape(len(c), lengths[key])
        for key, c in chunks.items()
    }


def decode_batch(msg: cantools.database.can.Message, data: U8) -> dict[str, Column]:
    """Every signal of ``msg`` over the frames ``data`` ((n, msg.length) uint8): int64 where
    cantools gives integers (uint64 for an unsigned 64-bit one), float64 where it gives
    floats."""
    layout = message_layout(msg)
    if layout is None:
        raise ValueError(f"{msg.name}: multiplexed or float signals: decode with cantools")
    if data.ndim != 2 or data.shape[1] != layout.length or layout.length > 8:
        raise ValueError(f"{msg.name}: expected (n, {layout.length}) bytes, got {data.shape}")
    pad = 8 - layout.length
    padded = np.zeros((data.shape[0], 8), dtype=np.uint8)
    padded[:, : layout.length] = data
    words = {
        "little": padded.view("<u8")[:, 0],
        # the frame's bytes as a big-endian integer of ``length`` bytes
        "big": padded.view(">u8")[:, 0].astype(np.uint64) >> np.uint64(8 * pad),
    }
    out: dict[str, Column] = {}
    for sig in layout.signals:
        x = words["big" if sig.big_endian else "little"]
        raw = (x >> np.uint64(sig.shift)) & np.uint64((1 << sig.length) - 1)
        if sig.length == 64:  # the whole frame: two's complement or unsigned as it is
            r = raw.view(np.int64) if sig.signed else raw
        else:
            r = raw.astype(np.int64)
            if sig.signed:
                r = np.where(raw >= np.uint64(1 << (sig.length - 1)), r - (1 << sig.length), r)
        out[sig.name] = r * sig.scale + sig.offset if sig.scaled else r
    return out
