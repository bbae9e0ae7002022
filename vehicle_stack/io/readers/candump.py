"""candump ``-L`` text logs (``.log``): python-can's ``CanutilsLogReader``'s frames, faster.

One regular expression over a chunk of lines takes the lines of the form candump writes
(``(1600279140.020108) can0 2A0#480087182102F900``, optionally CAN FD ``##F``, a remote
frame ``#R`` with its DLC, a trailing `` R``/`` T``); their frames are built column-wise
with ``map`` (python-can splits and builds per line in Python). A chunk whose every line
has that form (a real log's) costs one ``findall``; in any other chunk each line is
matched alone, and a line of any other form (an error frame, a channel of digits, odd
spacing or hex, a bad record) goes to python-can's reader alone. The format has no state
between lines, so that line gives python-can's frame or its error, and an empty line
nothing, as in python-can.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from itertools import repeat
from typing import TextIO

import can
from can.io.canutils import CanutilsLogReader

from vehicle_stack.io.readers.lines import BadLine, chunks, python_can_line

# timestamp, channel (not all digits: python-can makes those an int), a standard id or an
# extended one without the error/RTR/EFF flag bits, FD flags, data or R and a DLC, direction
_LINE = re.compile(
    r"^\((\d+\.\d+)\) ([A-Za-z][\w.\-]*) ([0-9A-Fa-f]{3}|[01][0-9A-Fa-f]{7})#"
    r"(#[0-9])?([Rr][0-9]*|[0-9A-Fa-f]*)( [RrTt])?$",
    re.MULTILINE | re.ASCII,
)
Row = tuple[str, str, str, str, str, str]
_REMOTE = ("R", "r")


def records(text: TextIO) -> Iterator[can.Message | BadLine]:
    """The frames of the file in order, a BadLine where python-can's reader raises."""
    for first, lines in chunks(text):
        rows: list[Row] = _LINE.findall("".join(lines))
        if len(rows) == len(lines):  # each line matched (a line matches at most once)
            try:
                yield from _frames(rows)
                continue
            except ValueError:  # odd-length hex: not candump's form, and before any frame
                pass
        yield from _by_line(lines, first)


def _by_line(lines: list[str], first: int) -> Iterator[can.Message | BadLine]:
    """A chunk with lines of other forms: runs of candump lines, python-can on the others."""
    run: list[Row] = []
    for i, line in enumerate(lines):
        m = _LINE.match(line)
        if m is not None and (len(m.group(5)) % 2 == 0 or m.group(5)[:1] in _REMOTE):
            run.append(m.groups(""))  # type: ignore[arg-type]
            continue
        yield from _frames(run)
        run = []
        if line.strip():
            yield from python_can_line(CanutilsLogReader, [], line, first + i)
    yield from _frames(run)


def _frames(rows: list[Row]) -> Iterator[can.Message]:
    """The frames of rows of candump's form, built column by column with the values
    python-can's reader gives (``Message``'s positional arguments). ValueError, before any
    frame, where a row's data has an odd number of hex digits."""
    if not rows:
        return
    ts, channel, ids, fd, data, direction = zip(*rows, strict=True)
    remote = [d[:1] in _REMOTE for d in data]
    if any(remote):  # python-can: no data, the DLC after the R (0 without one)
        payload = [
            bytearray() if r else bytearray.fromhex(d) for r, d in zip(remote, data, strict=True)
        ]
        dlc = [
            int(d[1:] or "0") if r else len(p)
            for r, d, p in zip(remote, data, payload, strict=True)
        ]
    else:
        payload = list(map(bytearray.fromhex, data))
        dlc = list(map(len, payload))
    flags = [int(f[1]) if f else 0 for f in fd]
    yield from map(
        can.Message,
        map(float, ts),
        map(int, ids, repeat(16)),
        [len(i) > 3 for i in ids],
        remote,
        repeat(False),  # error
        channel,
        dlc,
        payload,
        [f != "" for f in fd],
        [d.lower() != " t" for d in direction],
        [bool(f & 1) for f in flags],  # bitrate switch
        [bool(f & 2) for f in flags],  # error state indicator
    )
