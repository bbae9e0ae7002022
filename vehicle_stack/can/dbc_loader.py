"""Loading real-world DBCs: cantools first, and a repair of opendbc's known quirks.

Many opendbc files use constructs that opendbc's own parser accepts and cantools does not
(see dbc/opendbc/README.md). The repairs below are made on the text before cantools parses
it, each one logged with its line; what cannot be repaired is an InputError naming the
file and the line cantools stopped at.

1. ``CM_ 145 "...";``: a message comment without ``BO_`` -> ``CM_ BO_ 145 "...";``
2. ``CM_ SG_ 304 "...";``: a signal comment without a signal name -> dropped
3. ``BO_`` ids above 0x7FF without the extended flag -> flagged extended (as opendbc does)
4. ``VAL_`` for a signal the message does not have -> dropped
5. numbers without a leading zero ``(.25,`` -> ``(0.25,``
Strict mode (no overlapping signals) is tried first; a file whose only fault is an
overlap (alias or multiplexed signals written as plain ones) loads non-strict, logged.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import cantools
import cantools.database

from vehicle_stack.errors import InputError

log = logging.getLogger(__name__)

_CM_BARE_ID = re.compile(r"^CM_ (\d+) (\".*)$")
_CM_SG_NO_NAME = re.compile(r"^CM_ SG_ \d+ \"")
_BO = re.compile(r"^BO_ (\d+) (\w+)")
_SG = re.compile(r"^\s*SG_ (\w+)")
_VAL = re.compile(r"^VAL_ (\d+) (\w+) ")
_BARE_DECIMAL = re.compile(r"([(,|\[ ])\.(\d)")


def repair_dbc_text(text: str, name: str) -> tuple[str, list[str]]:
    """The repaired text and one note per repair (``name:line: what``)."""
    lines = text.splitlines()
    notes: list[str] = []
    signals: dict[int, set[str]] = {}
    current: int | None = None
    for line in lines:
        if m := _BO.match(line):
            current = int(m.group(1))
            signals[current] = set()
        elif (m := _SG.match(line)) and current is not None:
            signals[current].add(m.group(1))
    out = []
    for no, line in enumerate(lines, start=1):
        where = f"{name}:{no}"
        if m := _CM_BARE_ID.match(line):
            line = f"CM_ BO_ {m.group(1)} {m.group(2)}"
            notes.append(f"{where}: message comment without BO_: added")
        elif _CM_SG_NO_NAME.match(line):
            notes.append(f"{where}: signal comment without a signal name: dropped")
            continue
        elif (m := _BO.match(line)) and int(m.group(1)) > 0x7FF and int(m.group(1)) < 0x80000000:
            fid = int(m.group(1))
            line = line.replace(f"BO_ {fid} ", f"BO_ {fid | 0x80000000} ", 1)
            notes.append(f"{where}: id 0x{fid:X} above 11 bits: marked extended")
        elif (m := _VAL.match(line)) and m.group(2) not in signals.get(int(m.group(1)), set()):
            notes.append(f"{where}: VAL_ for unknown signal {m.group(2)}: dropped")
            continue
        if _BARE_DECIMAL.search(line):
            line = _BARE_DECIMAL.sub(r"\g<1>0.\g<2>", line)
            notes.append(f"{where}: number without a leading zero: fixed")
        out.append(line)
    return "\n".join(out) + "\n", notes


def load_dbc(path: Path) -> cantools.database.can.Database:
    """A CAN database from a DBC file: as is if cantools takes it, else repaired."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InputError(f"{path}: no such DBC file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return _parse(text, strict=True)
    except Exception as first:  # cantools raises several parser error types
        repaired, notes = repair_dbc_text(text, str(path))
        for note in notes:
            log.info("DBC repair: %s", note)
        for strict in (True, False):
            try:
                db = _parse(repaired, strict=strict)
            except Exception as exc:
                last = exc
                continue
            if not strict:
                log.info("DBC %s: loaded non-strict (%s)", path, first)
            return db
        raise InputError(f"{path}: cannot load DBC: {_one_line(last)}") from None


def _parse(text: str, strict: bool) -> cantools.database.can.Database:
    db = cantools.database.load_string(text, database_format="dbc", strict=strict)
    if not isinstance(db, cantools.database.can.Database):
        raise TypeError("not a CAN database")
    return db


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())
