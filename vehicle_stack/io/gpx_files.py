"""GPX files: their points, read by gpxpy (GPX 1.0 and 1.1, time zones, extensions), with
every error one line naming the file (and the point gpxpy refused). The readers of tracks
(``maps/tracks.py``) and of position references (``io/reference_files.py``) share it."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    import gpxpy.gpx


def is_gpx(path: Path) -> bool:
    """GPX by its name (``.gpx``, ``.xml``; ``.csv`` is not), else when its first character,
    after a byte-order mark and white space, is ``<``."""
    suffix = path.suffix.lower()
    if suffix in (".gpx", ".xml"):
        return True
    if suffix == ".csv":
        return False
    try:
        with path.open("rb") as f:
            head = f.read(256).lstrip(b"\xef\xbb\xbf \t\r\n")
    except OSError:
        return False  # read_table reports the error
    return head.startswith(b"<")


def read_gpx_points(
    path: Path,
) -> list[gpxpy.gpx.GPXTrackPoint] | list[gpxpy.gpx.GPXRoutePoint]:
    """All ``trkpt`` of all ``trk``/``trkseg`` in file order; when there is none, the
    ``rtept`` of its routes (a file with both holds a recorded track plus a planned route of
    the same trip: only the track is used). Waypoints are ignored."""
    import gpxpy
    import gpxpy.gpx

    root = _root_tag(path)
    if root != "gpx":
        raise InputError(f"{path}: not a GPX file (root element <{root}>)")
    try:
        gpx = gpxpy.parse(path.read_bytes())
    except gpxpy.gpx.GPXXMLSyntaxException as exc:
        found = re.search(r"line (\d+)", str(exc))
        line = f":{found.group(1)}" if found else ""
        raise InputError(f"{path}{line}: not a valid GPX/XML file ({exc})") from None
    except gpxpy.gpx.GPXException as exc:
        problem = _bad_point(path) or f"{_gpx_problem(str(exc))} ({exc})"
        raise InputError(f"{path}: {problem}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 GPX file ({exc.reason})") from None
    track = [p for t in gpx.tracks for seg in t.segments for p in seg.points]
    if track:
        return track
    return [p for r in gpx.routes for p in r.points]


def _root_tag(path: Path) -> str:
    """The root element's local name, read up to its start tag (gpxpy does not check it)."""
    try:
        for _event, el in ET.iterparse(path, events=("start",)):
            return el.tag.rsplit("}", 1)[-1]
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except ET.ParseError as exc:
        line = exc.position[0]
        raise InputError(f"{path}:{line}: not a valid GPX/XML file ({exc})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    raise InputError(f"{path}: not a GPX file (no root element)")


def _bad_point(path: Path) -> str | None:
    """Which point gpxpy refused, and why (gpxpy's message names neither): the first
    ``trkpt``/``rtept`` with a missing or bad lat/lon or a bad ``<ele>``, numbered in the
    file's order of its kind; None when no such point is found."""
    counts = {"trkpt": 0, "rtept": 0}
    try:
        for el in ET.parse(path).getroot().iter():
            kind = el.tag.rsplit("}", 1)[-1]
            if kind not in counts:
                continue
            counts[kind] += 1
            i = counts[kind]
            try:
                float(el.attrib["lat"])
                float(el.attrib["lon"])
            except (KeyError, ValueError):
                return f"{kind} #{i} has a missing or bad lat/lon attribute ({el.attrib!r})"
            for child in el:
                if child.tag.rsplit("}", 1)[-1] == "ele":
                    text = (child.text or "").strip()
                    try:
                        float(text or "nan")
                    except ValueError:
                        return f"{kind} #{i} has a bad <ele> value {text!r}"
    except (ET.ParseError, OSError):
        return None
    return None


def _gpx_problem(message: str) -> str:
    """What gpxpy's error is about, in the reader's words (gpxpy does not say which point)."""
    if "<ele>" in message:
        return "a point has a bad <ele> value"
    if "itude" in message or "<None>" in message:
        return "a trkpt or rtept has a missing or bad lat/lon attribute"
    return "not a valid GPX file"
