"""Vector BLF logs (``.blf``): python-can's ``BLFReader``'s frames, faster.

python-can's reader builds each frame from three ``struct`` unpacks, a ``Decimal``
timestamp and keyword arguments. This one walks the objects of each LOG_CONTAINER the
same way (the same tail carried into the next container, the same object search), but
takes a run of plain CAN_MESSAGE objects (48 bytes, object header v1: what python-can and
CANoe write) as one numpy structured array, and builds the frames of a container with
``map``. The timestamp ``float(Decimal(t) * 1e-5)`` (or 1e-9) is ``t / 1e5`` (``t /
1e9``) for t < 2**53, both the correctly rounded quotient, so bit for bit python-can's.

Only the regular case is taken (the file's objects all log containers, whole, zlib or
uncompressed; objects of header v1 or v2 with room for their fields). At anything else
(a cut or damaged file, an unknown compression or header version) python-can's own
reader takes over from the start, its first frames (the ones already given) passed over:
so the frames, and the error or warning python-can gives there, are python-can's.
"""

from __future__ import annotations

import itertools
import zlib
from collections.abc import Callable, Iterator
from decimal import Decimal
from io import BufferedIOBase
from typing import Any, BinaryIO

import can
import numpy as np
from can.io import blf
from can.io.generic import MessageReader
from can.util import dlc2len

_BASE = blf.OBJ_HEADER_BASE_STRUCT
_V1 = blf.OBJ_HEADER_V1_STRUCT
_V2 = blf.OBJ_HEADER_V2_STRUCT
_CAN = blf.CAN_MSG_STRUCT
_ERROR = blf.CAN_ERROR_EXT_STRUCT
_FD = blf.CAN_FD_MSG_STRUCT
_FD64 = blf.CAN_FD_MSG_64_STRUCT
_PAYLOAD = {
    blf.CAN_MESSAGE: _CAN.size,
    blf.CAN_MESSAGE2: _CAN.size,
    blf.CAN_ERROR_EXT: _ERROR.size,
    blf.CAN_FD_MESSAGE: _FD.size,
    blf.CAN_FD_MESSAGE_64: _FD64.size,
}
_EXACT_INT = 2**53  # below it a uint64 is exactly a float64
_FLAG_EXT, _ID_MASK = blf.CAN_MSG_EXT, 0x1FFFFFFF

# a CAN_MESSAGE object with a v1 header, as one record
_RECORD = np.dtype(
    [
        ("signature", "<u4"),
        ("header_size", "<u2"),
        ("header_version", "<u2"),
        ("object_size", "<u4"),
        ("object_type", "<u4"),
        ("time_flags", "<u4"),
        ("client", "<u2"),
        ("object_version", "<u2"),
        ("time", "<u8"),
        ("channel", "<u2"),
        ("flags", "u1"),
        ("dlc", "u1"),
        ("id", "<u4"),
        ("data", "V8"),
    ]
)
_LOBJ = int.from_bytes(b"LOBJ", "little")
_RUN = 512  # records looked at at a time


class _Irregular(Exception):
    """Something the walk does not take: python-can's reader takes over."""


def records(reader: blf.BLFReader, reopen: Callable[[], MessageReader]) -> Iterator[can.Message]:
    """The frames of the file behind ``reader`` (python-can's, its header read), in order;
    ``reopen()`` gives a fresh python-can reader of the file for the irregular case."""
    n = 0
    try:
        for frames in _containers(reader.file, reader.start_timestamp):
            n += len(frames)
            yield from frames
    except _Irregular:
        rest = reopen()
        try:
            yield from itertools.islice(rest, n, None)
        finally:
            rest.stop()


def _containers(file: BinaryIO | BufferedIOBase, start: float) -> Iterator[list[can.Message]]:
    """The frames of each log container (python-can's ``BLFReader.__iter__``)."""
    tail = b""
    while True:
        head = file.read(_BASE.size)
        if not head:
            return
        if len(head) < _BASE.size:
            raise _Irregular
        signature, _, _, obj_size, obj_type = _BASE.unpack(head)
        if signature != b"LOBJ" or obj_size < _BASE.size:
            raise _Irregular
        body = file.read(obj_size - _BASE.size)
        if len(body) < obj_size - _BASE.size or len(file.read(obj_size % 4)) < obj_size % 4:
            raise _Irregular
        if obj_type != blf.LOG_CONTAINER:
            continue
        if len(body) < blf.LOG_CONTAINER_STRUCT.size:
            raise _Irregular
        method, _ = blf.LOG_CONTAINER_STRUCT.unpack_from(body)
        packed = body[blf.LOG_CONTAINER_STRUCT.size :]
        if method == blf.NO_COMPRESSION:
            data = packed
        elif method == blf.ZLIB_DEFLATE:
            try:
                data = zlib.decompressobj().decompress(packed)
            except zlib.error:
                raise _Irregular from None
        else:
            raise _Irregular
        data = tail + data if tail else data
        rows: list[tuple[Any, ...]] = []
        frames: list[can.Message] = []
        tail = data[_walk(data, start, rows, frames) :]
        yield frames


def _walk(data: bytes, start: float, rows: list[tuple[Any, ...]], frames: list[can.Message]) -> int:
    """python-can's ``_parse_data`` on a container: the frames into ``frames``; returns
    where the tail for the next container starts."""
    max_pos = len(data)
    pos = 0
    while True:
        begin = pos
        pos = data.find(b"LOBJ", pos, pos + 8)
        if pos < 0:
            if begin + 8 > max_pos:
                _flush(rows, frames)
                return begin
            raise _Irregular
        if pos + _BASE.size > max_pos:
            _flush(rows, frames)
            return begin
        if pos == begin and pos + _RECORD.itemsize <= max_pos:
            run = _run(data, pos, start)
            if run is not None:
                _flush(rows, frames)
                frames.extend(run)
                pos += len(run) * _RECORD.itemsize
                continue
        _, header_size, version, obj_size, obj_type = _BASE.unpack_from(data, pos)
        next_pos = pos + obj_size
        if next_pos > max_pos:
            _flush(rows, frames)
            return begin
        pos += _BASE.size
        header = _V1 if version == 1 else _V2 if version == 2 else None
        if header is None or pos + header.size + _PAYLOAD.get(obj_type, 0) > next_pos:
            raise _Irregular
        time_flags, _, _, t = header.unpack_from(data, pos)
        pos += header.size
        if obj_type in _PAYLOAD:
            ts = _timestamp(t, time_flags, start)
            rows.append(_row(data, pos, obj_type, ts, header_size, obj_size))
        pos = next_pos


def _timestamp(t: int, time_flags: int, start: float) -> float:
    """python-can's ``float(Decimal(t) * factor) + start``."""
    if t < _EXACT_INT:
        return (t / 1e5 if time_flags == 1 else t / 1e9) + start
    factor = blf.TIME_TEN_MICS_FACTOR if time_flags == 1 else blf.TIME_ONE_NANS_FACTOR
    return float(Decimal(t) * factor) + start


def _row(
    data: bytes, pos: int, obj_type: int, ts: float, header_size: int, obj_size: int
) -> tuple[Any, ...]:
    """``Message``'s positional arguments for one object, as python-can's reader sets
    them (timestamp, id, extended, remote, error, channel, dlc, data, FD, rx, BRS, ESI)."""
    if obj_type == blf.CAN_ERROR_EXT:
        m = _ERROR.unpack_from(data, pos)
        channel, dlc, can_id, payload = m[0], m[5], m[7], m[9]
        ext = bool(can_id & _FLAG_EXT)
        return (ts, can_id & _ID_MASK, ext, False, True, channel - 1, dlc, payload[:dlc])
    if obj_type == blf.CAN_FD_MESSAGE:
        channel, flags, dlc, can_id, _, _, fd, valid, payload = _FD.unpack_from(data, pos)
        return (
            *(ts, can_id & _ID_MASK, bool(can_id & _FLAG_EXT), bool(flags & blf.REMOTE_FLAG)),
            *(False, channel - 1, dlc2len(dlc), payload[:valid], bool(fd & 0x1)),
            *(not bool(flags & blf.DIR), bool(fd & 0x2), bool(fd & 0x4)),
        )
    if obj_type == blf.CAN_FD_MESSAGE_64:
        m = _FD64.unpack_from(data, pos)
        channel, dlc, valid, can_id, fd, direction, ext_offset = (
            *(m[0], m[1], m[2], m[4], m[6], m[12], m[13]),
        )
        length = min(valid, (ext_offset or obj_size) - header_size - _FD64.size)
        offset = pos + _FD64.size
        payload = data[offset : offset + length].ljust(valid, b"\x00")
        return (
            *(ts, can_id & _ID_MASK, bool(can_id & _FLAG_EXT), bool(fd & 0x0010), False),
            *(channel - 1, dlc2len(dlc), payload, bool(fd & 0x1000), not direction),
            *(bool(fd & 0x2000), bool(fd & 0x4000)),
        )
    channel, flags, dlc, can_id, payload = _CAN.unpack_from(data, pos)
    return (
        *(ts, can_id & _ID_MASK, bool(can_id & _FLAG_EXT), bool(flags & blf.REMOTE_FLAG)),
        *(False, channel - 1, dlc, payload[:dlc], False, not bool(flags & blf.DIR)),
    )


def _flush(rows: list[tuple[Any, ...]], frames: list[can.Message]) -> None:
    frames.extend(itertools.starmap(can.Message, rows))
    rows.clear()


def _run(data: bytes, pos: int, start: float) -> list[can.Message] | None:
    """The frames of the plain CAN_MESSAGE objects (v1 header, 48 bytes, no padding)
    from ``pos`` on, up to _RUN of them, column-wise; None when the first is not one."""
    count = min((len(data) - pos) // _RECORD.itemsize, _RUN)
    r = np.frombuffer(data, _RECORD, count, pos)
    plain = (
        (r["signature"] == _LOBJ)
        & (r["header_version"] == 1)
        & (r["object_size"] == _RECORD.itemsize)
        & (r["object_type"] == blf.CAN_MESSAGE)
        & (r["time"] < _EXACT_INT)
    )
    k = count if plain.all() else int(np.argmin(plain))
    if k == 0:
        return None
    r = r[:k]
    t = r["time"].astype(np.float64)
    ts = (np.where(r["time_flags"] == 1, t / 1e5, t / 1e9) + start).tolist()
    can_id = r["id"]
    flags = r["flags"]
    dlc = r["dlc"]
    blob = r["data"].tobytes()
    offsets = range(0, 8 * k, 8)
    ends = (np.arange(0, 8 * k, 8) + np.minimum(dlc, 8)).tolist()
    return list(
        map(
            can.Message,
            ts,
            (can_id & _ID_MASK).tolist(),
            (can_id & _FLAG_EXT != 0).tolist(),
            (flags & blf.REMOTE_FLAG != 0).tolist(),
            itertools.repeat(False),
            (r["channel"].astype(np.int64) - 1).tolist(),
            dlc.tolist(),
            map(blob.__getitem__, map(slice, offsets, ends)),
            itertools.repeat(False),
            (flags & blf.DIR == 0).tolist(),
        )
    )
