"""CAN log files: python-can's readers and writers, with errors that name the file."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import can

from vehicle_stack.errors import InputError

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


def read_log(path: Path, skip_bad: bool = False) -> Iterator[can.Message]:
    """Frames of a log in file order; the file is checked before this returns.

    A record the reader cannot parse is an InputError naming the file and the record
    number, unless ``skip_bad``: then the reader's own parse errors end the file there
    (python-can readers cannot resume mid-stream) and the count of good frames stands.
    """
    _check_suffix(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty log")
    return _frames(path, skip_bad)


def _frames(path: Path, skip_bad: bool) -> Iterator[can.Message]:
    n = 0
    try:
        reader = can.LogReader(str(path))
    except (ImportError, NotImplementedError) as exc:
        raise InputError(f"{path}: format needs an optional dependency: {exc}") from None
    except Exception as exc:  # the readers raise what their parsers raise
        raise InputError(f"{path}: cannot open log: {exc}") from None
    try:
        for frame in reader:
            n += 1
            yield frame
    except Exception as exc:
        if not skip_bad:
            raise InputError(f"{path}: record {n + 1}: unreadable: {exc}") from None
    finally:
        reader.stop()
    if n == 0:
        raise InputError(f"{path}: no frames in log")
