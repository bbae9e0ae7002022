"""Recorded GPS tracks (GPX, or CSV with latitude, longitude and altitude): the builder's
input (:mod:`vehicle_stack.maps.builder`)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, FloatArray, PathLike, read_table

_LAT_NAMES = ("lat", "latitude", "lat_deg")
_LON_NAMES = ("lon", "lng", "long", "longitude", "lon_deg")
_ALT_NAMES = ("ele", "alt", "altitude", "ele_m", "elevation", "altitude_m", "alt_m")


def load_track(path: PathLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Read latitude, longitude (degrees) and altitude (m) of a GPX or CSV track.

    GPX (1.0 or 1.1, read by gpxpy: time zones and extensions are understood, and not
    used): all ``trkpt`` of all ``trk``/``trkseg`` in file order;
    when the file has no track point, the ``rtept`` of its routes (a file with both is taken to
    hold a recorded track plus a planned route of the same trip, so only the track is used).
    Waypoints are ignored.  A point without ``<ele>`` gets NaN altitude
    (``map_from_track`` drops it).

    CSV: columns found by header name, case-insensitive: ``lat``/``latitude``,
    ``lon``/``lng``/``longitude`` and ``ele``/``alt``/``altitude``/``ele_m`` (or
    ``elevation``/``altitude_m``/``alt_m``).  Empty fields read as NaN.

    Files ending in anything but ``.gpx``/``.csv`` are sniffed (``<`` first means GPX).
    """
    p = Path(path)
    if is_gpx(p):
        lat, lon, alt = _load_gpx(p)
    else:
        table = read_table(p, MAP_WORDING)
        lat = table.column(table.find(_LAT_NAMES, "latitude"), allow_blank=True)
        lon = table.column(table.find(_LON_NAMES, "longitude"), allow_blank=True)
        alt = table.column(table.find(_ALT_NAMES, "altitude"), allow_blank=True)
    if len(lat) == 0:
        raise InputError(f"{path}: no track points")
    if not np.any(np.isfinite(alt)):
        raise InputError(f"{path}: no track point has an elevation")
    return lat, lon, alt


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


def _load_gpx(path: Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    """gpxpy reads the file (GPX 1.0 and 1.1, time zones, extensions); its errors become
    one line naming the file."""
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
    points: list[gpxpy.gpx.GPXTrackPoint | gpxpy.gpx.GPXRoutePoint]
    points = [p for t in gpx.tracks for seg in t.segments for p in seg.points]
    if not points:
        points = [p for r in gpx.routes for p in r.points]
    lat = np.array([p.latitude for p in points], dtype=float)
    lon = np.array([p.longitude for p in points], dtype=float)
    alt = np.array([np.nan if p.elevation is None else p.elevation for p in points], dtype=float)
    return lat, lon, alt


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
