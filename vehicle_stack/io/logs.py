"""CAN log files: python-can's readers and writers, with errors that name the file."""

from __future__ import annotations

import gzip
import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import can
from can.io.generic import MessageReader
from can.io.player import MESSAGE_READERS

from vehicle_stack.errors import InputError

log = logging.getLogger(__name__)

LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc", ".mf4")


def log_stem(path: Path) -> Path:
    """``drive.log.gz`` -> ``drive``: where the manifest, map and route files sit beside it."""
    name = path.name
    if name.endswith(".gz"):
        name = name[:-3]
    for suffix in LOG_SUFFIXES:
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return path.with_name(name)


def check_writable(path: Path) -> None:
    """Before the work: the format of ``path`` is known and its writer can be loaded
    (``.mf4`` needs asammdf, an optional dependency of python-can)."""
    import importlib.util

    _check_suffix(path)
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    if name.endswith(".mf4") and importlib.util.find_spec("asammdf") is None:
        raise InputError(
            f"{path}: format needs an optional dependency: asammdf (pip install asammdf)"
        )


def _check_suffix(path: Path) -> None:
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    if not name.endswith(LOG_SUFFIXES):
        raise InputError(
            f"{path}: unknown log format (use one of {', '.join(LOG_SUFFIXES)}, optionally .gz)"
        )


def write_log(path: Path, frames: Iterable[can.Message]) -> int:
    """Write frames in the format the extension names; returns the count."""
    _check_suffix(path)
    n = 0
    try:
        with can.Logger(str(path)) as writer:
            for frame in frames:
                if type(frame.timestamp) is not float:  # numpy scalars: CSV writes their repr
                    frame.timestamp = float(frame.timestamp)
                writer.on_message_received(frame)
                n += 1
    except (ImportError, NotImplementedError) as exc:
        raise InputError(f"{path}: format needs an optional dependency: {exc}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return n


TEXT_SUFFIXES = (".log", ".asc", ".csv", ".trc")


@dataclass
class SkippedRecord:
    """A record ``--skip-bad`` went past: where it was and why python-can refused it."""

    record: int  # 1-based number the record would have had among the frames
    line: int | None  # 1-based line of a text log; None in a binary log
    reason: str


@dataclass
class LogFrames:
    """The frames of a log in file order, and the records skipped on the way.

    A record the reader cannot parse is an InputError naming the file, the record number
    and (text logs) the line, unless ``skip_bad``: then it is counted in ``skipped`` and
    reading goes on. Text logs (``.log``, ``.asc``, ``.csv``, ``.trc``, also ``.gz``)
    resume at the next line: python-can's readers cannot resume mid-stream, so a fresh
    reader of the same class takes the rest of the lines behind the header lines of the
    first one (what set its number base, start time or columns). A binary log (``.blf``,
    ``.mf4``) has no line to resync on: its first bad record ends the file there, counted
    as one skipped record; a BLF shorter than its header's file size is such a record too
    (python-can's reader stops at the cut without a word).
    """

    path: Path
    skip_bad: bool = False
    skipped: list[SkippedRecord] = field(default_factory=list)

    def __iter__(self) -> Iterator[can.Message]:
        self.skipped.clear()
        if _base_suffix(self.path) in TEXT_SUFFIXES:
            return self._checked(self._text_frames())
        return self._checked(self._binary_frames())

    def _checked(self, frames: Iterator[can.Message]) -> Iterator[can.Message]:
        n = 0
        for frame in frames:
            n += 1
            yield frame
        if n == 0:
            raise InputError(f"{self.path}: no frames in log")

    def _bad(self, n: int, line: int | None, exc: BaseException) -> None:
        where = f"record {n + 1}" + (f" (line {line})" if line is not None else "")
        if not self.skip_bad:
            raise InputError(f"{self.path}: {where}: unreadable: {exc}") from None
        self.skipped.append(SkippedRecord(n + 1, line, str(exc)))
        log.warning("%s: %s: unreadable, skipped: %s", self.path, where, exc)

    def _binary_frames(self) -> Iterator[can.Message]:
        n = 0
        reader = _open_reader(self.path, str(self.path))
        try:
            for frame in reader:
                n += 1
                yield frame
        except Exception as exc:  # the readers raise what their parsers raise
            self._bad(n, None, exc)
            return
        finally:
            reader.stop()
        missing = _missing_bytes(self.path, reader)
        if missing:  # python-can ends a truncated BLF quietly, as if it were complete
            self._bad(n, None, ValueError(f"truncated: {missing} bytes missing at the end"))

    def _text_frames(self) -> Iterator[can.Message]:
        opener = gzip.open if self.path.name.endswith(".gz") else open
        try:
            text = opener(self.path, "rt", encoding="utf-8", errors="surrogateescape")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot open log: {exc.strerror or exc}") from None
        n = 0
        header: list[str] | None = None
        with text:
            lines = _Lines(text, [], 0)
            while True:
                try:
                    for frame in _open_reader(self.path, lines):
                        if header is None:  # the lines handed out before the frame's own
                            header = (lines.seen or [])[:-1]
                            lines.seen = None
                        n += 1
                        yield frame
                    return
                except Exception as exc:  # the readers raise what their parsers raise
                    if lines.read_error is not None:  # the file itself (a cut or bad .gz)
                        self._bad(n, lines.number + 1, lines.read_error)
                        return
                    self._bad(n, lines.number, exc)
                if header is not None:
                    lines = _Lines(text, header, lines.number)
                else:  # bad before the first frame: the lines before the bad one
                    lines = _Lines(text, (lines.seen or [])[:-1], lines.number)


class _Lines:
    """Lines of an open text log handed to a python-can reader and counted: first the
    ``prefix`` (a header replayed to a fresh reader), then the file's next lines.

    ``seen`` keeps what was handed out until the caller sets it to None at the first frame.
    """

    def __init__(self, text: TextIO, prefix: list[str], start: int) -> None:
        self._text = text
        self._prefix = list(prefix)
        self.start = start
        self.number = start  # the file line number of the last line handed out
        self.seen: list[str] | None = []
        self.read_error: Exception | None = None
        self.closed = False

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        if self._prefix:
            line = self._prefix.pop(0)
        else:
            try:
                line = next(self._text)
            except StopIteration:
                raise
            except Exception as exc:  # the file, not a record: remembered for the caller
                self.read_error = exc
                raise
            self.number += 1
        if self.seen is not None and len(self.seen) < 10_000:  # a header is short
            self.seen.append(line)
        return line

    def close(self) -> None:
        self.closed = True  # the file itself is closed by its owner


def _missing_bytes(path: Path, reader: MessageReader) -> int:
    """How much shorter a BLF is than its header says (0 when not a BLF, compressed with
    gzip, or its writer never finished the header)."""
    if not isinstance(reader, can.BLFReader) or path.name.endswith(".gz"):
        return 0
    return max(int(reader.file_size) - path.stat().st_size, 0)


def _base_suffix(path: Path) -> str:
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    return Path(name).suffix.lower()


def _open_reader(path: Path, source: str | _Lines) -> MessageReader:
    """python-can's reader for the log's format, on the file or on counted lines."""
    try:
        if isinstance(source, str):
            return can.LogReader(source)
        lines: Any = source  # the text readers take any iterable of lines as their file
        return MESSAGE_READERS[_base_suffix(path)](lines)
    except (ImportError, NotImplementedError) as exc:
        raise InputError(f"{path}: format needs an optional dependency: {exc}") from None
    except Exception as exc:  # the readers raise what their parsers raise
        raise InputError(f"{path}: cannot open log: {exc}") from None


def read_log(path: Path, skip_bad: bool = False) -> LogFrames:
    """The frames of a log (see LogFrames); the file is checked before this returns."""
    _check_suffix(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty log")
    return LogFrames(path, skip_bad)
