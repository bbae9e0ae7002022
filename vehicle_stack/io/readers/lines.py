"""What the fast text readers share: the file's lines in chunks, the records they yield,
and python-can's own reader on a line the fast parse does not take."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any, TextIO

import can
from can.io.generic import MessageReader

CHUNK_LINES = 1024  # measured: 64 Ki lines a chunk read 40 % slower (the GC over the rows)


@dataclass
class BadLine:
    """A line python-can's reader raised on: its 1-based line number and the error."""

    line: int
    error: Exception


class Unsupported(Exception):
    """A fast reader does not take this file (raised before its first record): python-can's
    reader reads it from the start instead."""


class ReadError(Exception):
    """The file itself failed (a cut or bad ``.gz``) after the records before it."""

    def __init__(self, line: int, error: Exception) -> None:
        super().__init__(str(error))
        self.line = line  # 1-based number the line after the last one read would have
        self.error = error


def chunks(text: TextIO, size: int = CHUNK_LINES) -> Iterator[tuple[int, list[str]]]:
    """(1-based number of the first line, lines) of ``size`` lines each, as iterating the
    file gives them; a read error raises ReadError after the lines read before it
    (``list.extend`` keeps what the iterator gave before it raised)."""
    first = 1
    while True:
        lines: list[str] = []
        try:
            lines.extend(itertools.islice(text, size))
        except Exception as exc:  # the file, not a record
            if lines:
                yield first, lines
            raise ReadError(first + len(lines), exc) from None
        if not lines:
            return
        yield first, lines
        first += len(lines)


class LineSource:
    """Lines handed to a python-can text reader as its file (it closes its file at the end)."""

    def __init__(self, lines: Iterable[str]) -> None:
        self._lines = iter(lines)

    def __iter__(self) -> Iterator[str]:
        return self._lines

    def close(self) -> None:
        """Nothing to close: the lines are the caller's."""


def python_can_line(
    reader: type[MessageReader], head: list[str], line: str, number: int, **kwargs: Any
) -> Iterator[can.Message | BadLine]:
    """python-can's ``reader`` on one line (behind ``head``, the lines that give it the
    state the file's header gave): its frames, or a BadLine where it raises."""
    source: Any = LineSource([*head, line])
    try:
        frames = list(reader(source, **kwargs))
    except Exception as exc:  # the readers raise what their parsers raise
        yield BadLine(number, exc)
        return
    yield from frames
