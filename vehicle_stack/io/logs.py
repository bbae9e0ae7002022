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
from vehicle_stack.io.readers import (
    BINARY_READERS,
    TEXT_READERS,
    BadLine,
    ReadError,
    TextRecords,
    Unsupported,
)

log = logging.getLogger(__name__)

LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc", ".mf4")


def log_stem(path: Path) -> Path:
    """``drive.log.gz`` -> ``drive``: where the manifest, map and route files sit beside it
    (the suffix in any case: ``x.MF4`` -> ``x``; a folder of a drive's files is its own stem)."""
    name = _unzipped(path.name)
    for suffix in LOG_SUFFIXES:
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
            break
    return path.with_name(name)


def _unzipped(name: str) -> str:
    return name[:-3] if name.lower().endswith(".gz") else name


def is_log_file(path: Path) -> bool:
    """A file name with a log suffix (any case, optionally .gz)."""
    return _unzipped(path.name).lower().endswith(LOG_SUFFIXES)


def check_writable(path: Path) -> None:
    """Before the work: the format of ``path`` is known and its writer can be loaded
    (``.mf4`` needs asammdf, an optional dependency of python-can)."""
    import importlib.util

    _check_suffix(path)
    if _base_suffix(path) == ".mf4" and importlib.util.find_spec("asammdf") is None:
        raise InputError(
            f"{path}: format needs an optional dependency: asammdf (pip install asammdf)"
        )


def _check_suffix(path: Path) -> None:
    if not is_log_file(path):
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
class LogPart:
    """One file of a log read so far: its frames and the first and last timestamps."""

    path: Path
    frames: int = 0
    first_t: float | None = None
    last_t: float | None = None


@dataclass
class LogFrames:
    """The frames of a log in file order, and the records skipped on the way.

    A log is one file, or a folder of one drive's files (a CANedge logger writes a drive
    as 10-minute ``.MF4`` files): its log files in name order, read as one log (the
    ``files`` of the folder; the frame count runs on across them). ``parts`` says, after
    the frames, how many came from each file and their first and last timestamps.

    A record the reader cannot parse is an InputError naming the file, the record number
    and (text logs) the line, unless ``skip_bad``: then it is counted in ``skipped`` and
    reading goes on. Text logs (``.log``, ``.asc``, ``.csv``, ``.trc``, also ``.gz``)
    resume at the next line: python-can's readers cannot resume mid-stream, so a fresh
    reader of the same class takes the rest of the lines behind the header lines of the
    first one (what set its number base, start time or columns). A binary log (``.blf``,
    ``.mf4``) has no line to resync on: its first bad record ends the file there, counted
    as one skipped record; a BLF shorter than its header's file size is such a record too
    (python-can's reader stops at the cut without a word).

    candump ``.log``, ``.asc`` and ``.blf`` (also ``.gz``) are read by the fast readers of
    ``io/readers/``: python-can's frames, and the same bad records at the same lines as
    python-can's readers resumed as above (tests/io/test_readers.py).
    """

    path: Path
    skip_bad: bool = False
    skipped: list[SkippedRecord] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)  # empty: ``path`` is the one file
    parts: list[LogPart] = field(default_factory=list)

    def __iter__(self) -> Iterator[can.Message]:
        self.skipped.clear()
        self.parts.clear()
        return self._checked(self._all_frames())

    def _all_frames(self) -> Iterator[can.Message]:
        n = 0  # frames before this file: a skipped record is numbered among the frames
        for path in self.files or [self.path]:
            part = LogPart(path)
            self.parts.append(part)
            text = _base_suffix(path) in TEXT_SUFFIXES
            frames = self._text_frames(path, n) if text else self._binary_frames(path, n)
            for frame in frames:
                if part.first_t is None:
                    part.first_t = frame.timestamp
                part.last_t = frame.timestamp
                part.frames += 1
                yield frame
            n += part.frames

    def _checked(self, frames: Iterator[can.Message]) -> Iterator[can.Message]:
        n = 0
        for frame in frames:
            n += 1
            yield frame
        if n == 0:
            raise InputError(f"{self.path}: no frames in log")

    def _bad(self, path: Path, n: int, line: int | None, exc: BaseException) -> None:
        where = f"record {n + 1}" + (f" (line {line})" if line is not None else "")
        if not self.skip_bad:
            raise InputError(f"{path}: {where}: unreadable: {exc}") from None
        self.skipped.append(SkippedRecord(n + 1, line, str(exc)))
        log.warning("%s: %s: unreadable, skipped: %s", path, where, exc)

    def _binary_frames(self, path: Path, n: int) -> Iterator[can.Message]:
        reader = _open_reader(path, str(path))
        fast = BINARY_READERS.get(_base_suffix(path))
        frames = reader if fast is None else fast(reader, lambda: _open_reader(path, str(path)))
        try:
            for frame in frames:
                n += 1
                yield frame
        except Exception as exc:  # the readers raise what their parsers raise
            self._bad(path, n, None, exc)
            return
        finally:
            reader.stop()
        missing = _missing_bytes(path, reader)
        if missing:  # python-can ends a truncated BLF quietly, as if it were complete
            self._bad(path, n, None, ValueError(f"truncated: {missing} bytes missing at the end"))

    def _text_frames(self, path: Path, n: int) -> Iterator[can.Message]:
        read = TEXT_READERS.get(_base_suffix(path))
        if read is not None:
            try:
                yield from self._fast_text_frames(path, n, read)
                return
            except Unsupported as exc:  # raised before the reader's first record
                log.debug("%s: python-can's reader reads it: %s", path, exc)
        yield from self._python_can_text_frames(path, n)

    def _fast_text_frames(self, path: Path, n: int, read: TextRecords) -> Iterator[can.Message]:
        """The frames of a fast reader (io/readers/): the same frames, the same bad
        records at the same lines as python-can's reader resumed after each."""
        with _open_text(path) as text:
            try:
                for record in read(text):
                    if isinstance(record, BadLine):
                        self._bad(path, n, record.line, record.error)
                    else:
                        n += 1
                        yield record
            except ReadError as exc:  # the file itself (a cut or bad .gz)
                self._bad(path, n, exc.line, exc.error)

    def _python_can_text_frames(self, path: Path, n: int) -> Iterator[can.Message]:
        text = _open_text(path)
        header: list[str] | None = None
        with text:
            lines = _Lines(text, [], 0)
            while True:
                try:
                    for frame in _open_reader(path, lines):
                        if header is None:  # the lines handed out before the frame's own
                            header = (lines.seen or [])[:-1]
                            lines.seen = None
                        n += 1
                        yield frame
                    return
                except Exception as exc:  # the readers raise what their parsers raise
                    if lines.read_error is not None:  # the file itself (a cut or bad .gz)
                        self._bad(path, n, lines.number + 1, lines.read_error)
                        return
                    self._bad(path, n, lines.number, exc)
                if header is not None:
                    lines = _Lines(text, header, lines.number)
                else:  # bad before the first frame: the lines before the bad one
                    lines = _Lines(text, (lines.seen or [])[:-1], lines.number)


def _open_text(path: Path) -> TextIO:
    opener: Any = gzip.open if path.name.lower().endswith(".gz") else open
    try:
        text: TextIO = opener(path, "rt", encoding="utf-8", errors="surrogateescape")
    except OSError as exc:
        raise InputError(f"{path}: cannot open log: {exc.strerror or exc}") from None
    return text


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
    if not isinstance(reader, can.BLFReader) or path.name.lower().endswith(".gz"):
        return 0
    return max(int(reader.file_size) - path.stat().st_size, 0)


def _base_suffix(path: Path) -> str:
    return Path(_unzipped(path.name)).suffix.lower()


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
        message = str(exc)
        _release(exc)
    raise InputError(f"{path}: cannot open log: {message}") from None


def _release(exc: BaseException) -> None:
    """Free what a failed reader left half built, now and quietly: asammdf's ``MDF4`` of a
    file it cannot parse raises AttributeError in its ``__del__`` (whenever the traceback
    that holds it goes), which Python prints as "Exception ignored in" after the one-line
    error. The traceback's frames are cleared and collected here under a hook that logs it."""
    import gc
    import sys
    import traceback

    def hook(unraisable: Any) -> None:
        log.debug("reader cleanup: %s", unraisable.exc_value)

    previous, sys.unraisablehook = sys.unraisablehook, hook
    try:
        traceback.clear_frames(exc.__traceback__)
        exc.__traceback__ = None
        gc.collect()
    finally:
        sys.unraisablehook = previous


def read_log(path: Path, skip_bad: bool = False) -> LogFrames:
    """The frames of a log (see LogFrames): a file, or a folder of one drive's log files
    (read in name order as one log); each file is checked before this returns."""
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and is_log_file(p))
        if not files:
            raise InputError(
                f"{path}: a folder without log files ({', '.join(LOG_SUFFIXES)}, any case)"
            )
        for f in files:
            _check_file(f)
        return LogFrames(path, skip_bad, files=files)
    _check_suffix(path)
    _check_file(path)
    return LogFrames(path, skip_bad)


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty log")
