"""Vector ASC text logs (``.asc``): python-can's ``ASCReader``'s frames, faster.

The header (date, ``base``, comments, ``internal events logged``) is read by python-can's
reader itself (``ASCReader._extract_header``, its one method for it, on the file's first
lines), so its state and the lines it takes are python-can's. A file in ``base dec``, or
whose header python-can refuses, is read by python-can's reader from the start
(``Unsupported``). Then one regular expression over a chunk of lines takes the classic
data frames as CANoe and python-can write them (``0.019968 1  64  Rx   d 4 64 00 00 00
Length = ...``); their frames are built column-wise with ``map``; a second one takes the
CAN FD and remote frames line by line. A line python-can skips (a comment, trigger block,
statistic, chip status) is skipped by its own test (``ASC_MESSAGE_REGEX``), and any other
line (an error frame, fewer data bytes than the DLC, a bad record) goes to python-can's
reader alone behind a header line that sets its state as the file's did (base hex,
timestamps relative as ``can.LogReader`` reads them): its frame or its error.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator
from typing import Any, TextIO

import can
from can.io.asc import ASC_MESSAGE_REGEX, ASCReader
from can.util import dlc2len

from vehicle_stack.io.readers.lines import (
    BadLine,
    LineSource,
    ReadError,
    Unsupported,
    chunks,
    python_can_line,
)

# timestamp, channel, id, extended, direction, DLC, the data bytes that follow, the rest;
# or any other line
_LINE = re.compile(
    r"^(?:[ \t]*(\d+\.\d+)[ \t]+(\d+)[ \t]+([0-9A-Fa-f]+)([xX]?)[ \t]+(Rx|Tx)[ \t]+d[ \t]+"
    r"([0-8])((?:[ \t]+[0-9A-Fa-f]{2})*)(?:[ \t].*)?|(.*))$",
    re.MULTILINE | re.ASCII,
)
# a CAN FD frame: timestamp, channel, direction, id, extended, (a symbolic name,) BRS,
# ESI, DLC, data length, and what follows (python-can needs a field after the length)
_FD_LINE = re.compile(
    r"[ \t]*(\d+\.\d+)[ \t]+CANFD[ \t]+(\d+)[ \t]+(Rx|Tx)[ \t]+([0-9A-Fa-f]+)([xX]?)[ \t]+"
    r"(?:[A-Za-z_]\w*[ \t]+)?([01])[ \t]+([01])[ \t]+([0-9A-Fa-f])[ \t]+(\d+)(?=[ \t]+\S)"
    r"((?:[ \t]+[0-9A-Fa-f]{2})*)(?:[ \t].*)?$",
    re.ASCII,
)
# a classic remote frame: timestamp, channel, id, extended, direction, the DLC if given
_REMOTE_LINE = re.compile(
    r"[ \t]*(\d+\.\d+)[ \t]+(\d+)[ \t]+([0-9A-Fa-f]+)([xX]?)[ \t]+(Rx|Tx)[ \t]+r"
    r"(?:[ \t]+(\d+))?(?:[ \t].*)?$",
    re.ASCII,
)
_HEAD = ["no internal events logged\n"]  # ends python-can's header with nothing else set
Row = tuple[str, str, str, str, str, str, str, str]


def records(text: TextIO) -> Iterator[can.Message | BadLine]:
    """The frames of the file in order, a BadLine where python-can's reader raises;
    Unsupported before any record for a file python-can's reader must read."""
    parts = chunks(text)
    rest: list[tuple[int, list[str]]] = []
    source: Any = LineSource(_header_lines(parts, rest))  # python-can reads any lines
    header = ASCReader(source)
    try:
        header._extract_header()
    except ReadError:
        raise
    except Exception as exc:  # a header python-can refuses: its reader says how
        raise Unsupported(str(exc)) from None
    if header.base != "hex":
        raise Unsupported(f"base {header.base}")
    for first, lines in itertools.chain(rest, parts):
        yield from _body(lines, first)


def _header_lines(parts: Iterator[tuple[int, list[str]]], rest: list[Any]) -> Iterator[str]:
    """The file's lines one by one for python-can's header reader; ``rest`` gets the
    (first line number, lines) of the chunk behind the last line it took."""
    for first, lines in parts:
        for i, line in enumerate(lines):
            rest[:] = [(first + i + 1, lines[i + 1 :])]
            yield line


def _body(lines: list[str], first: int) -> Iterator[can.Message | BadLine]:
    """A chunk of lines after the header: runs of classic frames, python-can on the rest."""
    run: list[Row] = []
    payloads: list[bytearray] = []
    for i, row in enumerate(_LINE.findall("".join(lines))[: len(lines)]):
        if row[0]:
            payload = _payload(row[6], int(row[5]))
            if payload is not None:
                run.append(row)
                payloads.append(payload)
                continue
        yield from _frames(run, payloads)
        run, payloads = [], []
        frame = _fd_frame(lines[i]) or _remote_frame(lines[i])
        if frame is not None:
            yield frame
        elif ASC_MESSAGE_REGEX.match(lines[i].strip()):  # python-can skips the others
            yield from python_can_line(ASCReader, _HEAD, lines[i], first + i)
    yield from _frames(run, payloads)


def _fd_frame(line: str) -> can.Message | None:
    """A CAN FD frame as python-can reads it (a data length of 0: a remote frame), or None
    for another line or one where python-can warns (the DLC does not give the length)."""
    m = _FD_LINE.match(line)
    if m is None:
        return None
    ts, channel, direction, can_id, ext, brs, esi, dlc_str, length_str, data = m.groups()
    dlc, length = int(dlc_str, 16), int(length_str)
    payload = _payload(data, length)
    if payload is None or (length and dlc2len(dlc) != length):
        return None
    return can.Message(
        *(float(ts), int(can_id, 16), ext != "", length == 0, False, int(channel) - 1),
        *(dlc if length == 0 else length, payload, True, direction == "Rx"),
        *(brs == "1", esi == "1"),
    )


def _remote_frame(line: str) -> can.Message | None:
    """A classic remote frame as python-can reads it (its DLC in hex, 0 without one), or
    None for another line."""
    m = _REMOTE_LINE.match(line)
    if m is None:
        return None
    ts, channel, can_id, ext, direction, dlc = m.groups()
    return can.Message(
        *(float(ts), int(can_id, 16), ext != "", True, False, int(channel) - 1),
        *(int(dlc, 16) if dlc else 0, None, False, direction == "Rx"),
    )


def _payload(data: str, dlc: int) -> bytearray | None:
    """The first ``dlc`` bytes of the data as python-can takes them (``split()[:dlc]``),
    or None when there are fewer (python-can parses what follows, or raises)."""
    try:
        payload = bytearray.fromhex(data[: 3 * dlc])  # the bytes as one space apart
    except ValueError:
        payload = bytearray()
    if len(payload) == dlc:
        return payload
    tokens = data.split()[:dlc]
    return bytearray.fromhex(" ".join(tokens)) if len(tokens) == dlc else None


def _frames(rows: list[Row], payloads: list[bytearray]) -> Iterator[can.Message]:
    """The frames of rows of the classic form, built column by column with the values
    python-can's reader gives (``Message``'s positional arguments)."""
    if not rows:
        return
    ts, channel, ids, ext, direction, dlc, _, _ = zip(*rows, strict=True)
    yield from map(
        can.Message,
        map(float, ts),
        [int(i, 16) for i in ids],
        [x != "" for x in ext],
        [False] * len(rows),  # remote
        [False] * len(rows),  # error
        [int(c) - 1 for c in channel],
        map(int, dlc),
        payloads,
        [False] * len(rows),  # FD
        [d == "Rx" for d in direction],
    )
