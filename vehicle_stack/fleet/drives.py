"""Finding drives: a folder or glob of logs (each with its manifest, as ``replay`` finds
them), or a CSV listing them (``log`` and optionally ``profile``, ``map``, ``route``,
``plan``, ``reference``, ``config``, one row a drive)."""

from __future__ import annotations

import csv
import glob
import json
from dataclasses import dataclass
from pathlib import Path

from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import LOG_SUFFIXES, log_stem

CSV_COLUMNS = ("log", "profile", "map", "route", "plan", "reference", "config")


@dataclass(frozen=True)
class Drive:
    """One drive of a fleet: its log, its name (unique in the fleet) and any inputs given
    explicitly (None: from the log's manifest, as ``replay`` takes them)."""

    name: str
    log: Path
    profile: str | None = None
    map: Path | None = None
    route: Path | None = None
    plan: Path | None = None
    reference: Path | None = None
    config: Path | None = None


def _is_log(path: Path) -> bool:
    name = path.name.lower().removesuffix(".gz")
    return path.is_file() and name.endswith(LOG_SUFFIXES)


def side_files(folder: Path) -> set[Path]:
    """Files that a manifest in ``folder`` names other than its log (maps, routes, plans):
    they may have a log's suffix (``.csv``) but are not drives."""
    named: set[Path] = set()
    for manifest in folder.glob("*.manifest.json"):
        try:
            data = json.loads(manifest.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # replay reports an unreadable manifest on its drive's row
        if not isinstance(data, dict):
            continue
        for key, value in data.items():
            if key != "log" and isinstance(value, str):
                named.add((folder / value).resolve())
    return named


def _from_paths(paths: list[Path]) -> list[Path]:
    folders = {p.parent for p in paths}
    excluded = set().union(*(side_files(f) for f in folders)) if folders else set()
    return sorted(p for p in paths if _is_log(p) and p.resolve() not in excluded)


def _is_drive_list(path: Path) -> bool:
    """A CSV whose header has a ``log`` column lists drives (a CSV log has none)."""
    if path.suffix.lower() != ".csv" or not path.is_file():
        return False
    with path.open(newline="") as f:
        header = next(csv.reader(f), [])
    return "log" in [h.strip() for h in header]


def _read_drive_list(path: Path) -> list[Drive]:
    base = path.parent
    drives: list[Drive] = []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        unknown = sorted(set(reader.fieldnames or ()) - set(CSV_COLUMNS))
        if unknown:
            raise InputError(f"{path}: unknown columns {', '.join(unknown)}")
        for line, row in enumerate(reader, start=2):

            def cell(key: str, row: dict[str, str] = row) -> str | None:
                value = (row.get(key) or "").strip()
                return value or None

            def file(key: str) -> Path | None:
                value = cell(key)
                return base / value if value is not None else None

            log = file("log")
            if log is None:
                raise InputError(f"{path}:{line}: empty log")
            drives.append(
                Drive(
                    name=log_stem(log).name,
                    log=log,
                    profile=cell("profile"),
                    map=file("map"),
                    route=file("route"),
                    plan=file("plan"),
                    reference=file("reference"),
                    config=file("config"),
                )
            )
    return drives


def unique_names(drives: list[Drive]) -> list[Drive]:
    """Names made unique in order (``x``, ``x-2``, ...): each names ``DIR/drives/NAME``."""
    seen: dict[str, int] = {}
    out = []
    for d in drives:
        n = seen.get(d.name, 0) + 1
        seen[d.name] = n
        out.append(d if n == 1 else Drive(**{**d.__dict__, "name": f"{d.name}-{n}"}))
    return out


def find_drives(spec: str) -> list[Drive]:
    """The drives of a folder, a glob or a CSV list; InputError when there are none."""
    path = Path(spec)
    if path.is_dir():
        logs = _from_paths(list(path.iterdir()))
        drives = [Drive(name=log_stem(p).name, log=p) for p in logs]
    elif _is_drive_list(path):
        drives = _read_drive_list(path)
    elif path.is_file():
        drives = [Drive(name=log_stem(path).name, log=path)]
    else:
        logs = _from_paths([Path(p) for p in glob.glob(spec)])
        drives = [Drive(name=log_stem(p).name, log=p) for p in logs]
    if not drives:
        raise InputError(f"{spec}: no drives (a folder, a glob of logs or a CSV with a log column)")
    return unique_names(drives)
