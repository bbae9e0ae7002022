"""Recorded GPS tracks (GPX, or CSV with latitude, longitude and altitude): the builder's
input (:mod:`vehicle_stack.maps.builder`)."""

from __future__ import annotations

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

    GPX (1.0 or 1.1, any namespace): all ``trkpt`` of all ``trk``/``trkseg`` in file order;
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


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _load_gpx(path: Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except ET.ParseError as exc:
        line = exc.position[0]
        raise InputError(f"{path}:{line}: not a valid GPX/XML file ({exc})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if _local(root.tag) != "gpx":
        raise InputError(f"{path}: not a GPX file (root element <{_local(root.tag)}>)")
    points = [el for el in root.iter() if _local(el.tag) == "trkpt"]
    kind = "trkpt"
    if not points:
        points = [el for el in root.iter() if _local(el.tag) == "rtept"]
        kind = "rtept"
    lat = np.empty(len(points))
    lon = np.empty(len(points))
    alt = np.full(len(points), np.nan)
    for i, pt in enumerate(points):
        try:
            lat[i] = float(pt.attrib["lat"])
            lon[i] = float(pt.attrib["lon"])
        except (KeyError, ValueError):
            raise InputError(
                f"{path}: {kind} #{i + 1} has a missing or bad lat/lon attribute ({pt.attrib!r})"
            ) from None
        for child in pt:
            if _local(child.tag) == "ele":
                text = (child.text or "").strip()
                if text:
                    try:
                        alt[i] = float(text)
                    except ValueError:
                        raise InputError(
                            f"{path}: {kind} #{i + 1} has a bad <ele> value {text!r}"
                        ) from None
                break
    return lat, lon, alt
