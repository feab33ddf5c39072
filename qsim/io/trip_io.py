"""Reading recorded trips (GPX, CSV) into arrays and writing the cleaned trip as a qsim cycle CSV.

The numerical work is in :mod:`qsim.io.trip`; this module only maps external formats and names to
qsim's. See ``docs/trips.md`` for the accepted columns.
"""

from __future__ import annotations

import csv
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from qsim.core.errors import did_you_mean, read_input_bytes
from qsim.io.output import atomic_write
from qsim.io.trip import Trip, TripError, TripOptions, build_trip
from qsim.io.trip_signals import F64

# Accepted CSV header names per field (matched case-insensitively after trimming spaces).
CSV_COLUMNS: dict[str, tuple[str, ...]] = {
    "time": ("time_s", "t_s", "timestamp", "time", "datetime", "date_time"),
    "lat": ("lat", "latitude", "lat_deg"),
    "lon": ("lon", "lng", "long", "longitude", "lon_deg"),
    "alt": ("alt", "altitude", "ele", "elevation", "elevation_m", "alt_m", "altitude_m"),
    "speed_mps": ("speed_mps",),
    "speed_kmh": ("speed_kmh", "speed_kph"),
    "grade": ("grade",),
    "grade_pct": ("grade_pct",),
    "heading_rad": ("heading_rad",),
    "curvature_1pm": ("curvature_1pm",),
}
NUMERIC_TIME_COLUMNS = ("time_s", "t_s")  # these hold seconds; the other time names may hold ISO 8601
GPX_NAMESPACES = ("http://www.topografix.com/GPX/1/0", "http://www.topografix.com/GPX/1/1")

# The output's elevation column. qsim's cycle reader takes elevation_m as an alternative to grade and
# refuses a file with both, so the smoothed elevation is written under a name it keeps as an extra.
ELEVATION_COLUMN = "altitude_m"
OUTPUT_FORMATS = {
    "time_s": "%.10g", "speed_mps": "%.4f", "grade": "%.5f", "distance_m": "%.3f",
    ELEVATION_COLUMN: "%.3f", "heading_rad": "%.6f", "curvature_1pm": "%.7f",
}

Arrays = dict[str, F64]


# --------------------------------------------------------------------------------------------
# Helpers


def _read_bytes(path: Path) -> bytes:
    label = str(path)
    if not path.exists():
        raise TripError("no such file", file=label, fix="check the path")
    raw = read_input_bytes(path, TripError)  # (a regular file, of a size qsim reads)
    if not raw.strip():
        raise TripError("empty file", file=label, fix="give a GPX track or a CSV with a header row")
    return raw


def _epoch_s(text: str) -> float:
    """Seconds since 1970-01-01 UTC of an ISO 8601 time; a time without offset is taken as UTC."""
    stamp = datetime.fromisoformat(text.strip())
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=UTC)
    return stamp.timestamp()


def parse_column_map(text: str | None) -> dict[str, str]:
    """Parse ``time=Zeit,lat=Breite,…`` (the ``--columns`` option) into ``{field: header}``."""
    if not text:
        return {}
    mapping: dict[str, str] = {}
    for part in text.split(","):
        key, sep, header = part.partition("=")
        key, header = key.strip(), header.strip()
        if not sep or not key or not header:
            raise TripError(f"--columns: {part.strip()!r} is not field=header",
                            fix="write e.g. --columns time=Zeit,lat=Breite,lon=Laenge,alt=Hoehe")
        if key not in CSV_COLUMNS:
            hint = did_you_mean(key, CSV_COLUMNS)
            raise TripError(f"--columns: unknown field {key!r}",
                            fix=(hint + " " if hint else "") + "fields are " + ", ".join(CSV_COLUMNS))
        mapping[key] = header
    return mapping


# --------------------------------------------------------------------------------------------
# GPX


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _xml_root(path: Path, kind: str, root_name: str, source: str) -> ET.Element:
    """The root element of an XML track file of ``kind`` (GPX, TCX), or a :class:`TripError` naming
    what ``source`` should be when it is not XML or not that document."""
    label = str(path)
    try:
        root = ET.fromstring(_read_bytes(path))
    except ET.ParseError as exc:
        raise TripError(f"not a valid {kind} (XML) file: {exc}", file=label, fix=f"give {source}") from None
    if _local(root.tag) != root_name:
        raise TripError(f"not a {kind} document (root element <{_local(root.tag)}>)", file=label,
                        fix=f"give a {kind} file whose root element is <{root_name}>")
    return root


def read_gpx(path: str | Path) -> tuple[Arrays, list[str]]:
    """Track points of a GPX 1.0 or 1.1 file (any namespace or none), all tracks and segments in order.

    Returns arrays ``time_s`` (s since 1970 UTC), ``lat_deg``, ``lon_deg`` and, if any point has
    ``<ele>``, ``elevation_m`` (NaN where a point lacks it), plus notes for the report. Segment
    boundaries are not treated specially: a real interruption shows up as a time gap.
    """
    path = Path(path)
    label = str(path)
    root = _xml_root(path, "GPX", "gpx", "a GPX track exported by a GPS logger or app")
    times, lats, lons, eles = [], [], [], []
    n_seg = 0
    for el in (e for e in root.iter() if _local(e.tag) in ("trkpt", "trkseg")):
        if _local(el.tag) == "trkseg":
            n_seg += 1
            continue
        try:  # (both or neither: the arrays keep one entry per point)
            lat, lon = float(el.get("lat", "nan")), float(el.get("lon", "nan"))
        except ValueError:
            lat = lon = math.nan
        lats.append(lat)
        lons.append(lon)
        time_text = ele_text = None
        for child in el:
            name = _local(child.tag)
            if name == "time":
                time_text = (child.text or "").strip()
            elif name == "ele":
                ele_text = (child.text or "").strip()
        try:
            times.append(_epoch_s(time_text) if time_text else math.nan)
        except ValueError:
            raise TripError(f"track point {len(lats)}: <time> {time_text!r} is not an ISO 8601 time",
                            file=label, fix="write times like 2024-05-01T10:00:00Z") from None
        try:
            eles.append(float(ele_text) if ele_text else math.nan)
        except ValueError:
            eles.append(math.nan)
    if not lats:
        routes = any(_local(e.tag) in ("rtept", "wpt") for e in root.iter())
        raise TripError("no track points (<trkpt>)", file=label,
                        fix="a route or waypoints have no times; export the recorded track"
                        if routes else "give a GPX file with a recorded track")
    if all(math.isnan(x) for x in times):
        raise TripError("the track points have no <time>", file=label,
                        fix="export the track with time stamps (a planned route has none)")
    data: Arrays = {"time_s": np.array(times), "lat_deg": np.array(lats), "lon_deg": np.array(lons)}
    if not all(math.isnan(x) for x in eles):
        data["elevation_m"] = np.array(eles)
    notes = [f"GPX: {len(lats)} track points in {n_seg} segment(s)"]
    return data, notes


def read_tcx(path: str | Path) -> tuple[Arrays, list[str]]:
    """Track points of a Garmin Training Center (TCX) file: every ``<Trackpoint>`` of every lap, with
    ``<Time>``, ``<Position>`` (``<LatitudeDegrees>``, ``<LongitudeDegrees>``) and ``<AltitudeMeters>``.

    Returns the arrays of :func:`read_gpx`. A point without a position (a heart-rate-only sample, as
    watches write) is dropped and counted in the notes.
    """
    path = Path(path)
    label = str(path)
    root = _xml_root(path, "TCX", "TrainingCenterDatabase", "a TCX activity exported by a GPS watch or app")
    times, lats, lons, eles = [], [], [], []
    n_no_position = 0
    for point in (e for e in root.iter() if _local(e.tag) == "Trackpoint"):
        fields = {_local(c.tag): c for c in point.iter()}
        if "LatitudeDegrees" not in fields or "LongitudeDegrees" not in fields:
            n_no_position += 1
            continue
        time_text = (fields["Time"].text or "").strip() if "Time" in fields else ""
        try:
            times.append(_epoch_s(time_text) if time_text else math.nan)
        except ValueError:
            raise TripError(f"track point {len(times) + n_no_position + 1}: <Time> {time_text!r} is not an ISO "
                            "8601 time", file=label, fix="write times like 2024-05-01T10:00:00Z") from None
        values = []
        for name in ("LatitudeDegrees", "LongitudeDegrees", "AltitudeMeters"):
            try:
                values.append(float((fields[name].text or "").strip()) if name in fields else math.nan)
            except ValueError:
                values.append(math.nan)
        lats.append(values[0])
        lons.append(values[1])
        eles.append(values[2])
    if not lats:
        raise TripError("no track points with a position (<Trackpoint> with <Position>)", file=label,
                        fix="give a TCX activity recorded with GPS")
    if all(math.isnan(x) for x in times):
        raise TripError("the track points have no <Time>", file=label, fix="export the activity with time stamps")
    data: Arrays = {"time_s": np.array(times), "lat_deg": np.array(lats), "lon_deg": np.array(lons)}
    if not all(math.isnan(x) for x in eles):
        data["elevation_m"] = np.array(eles)
    notes = [f"TCX: {len(lats)} track points"]
    if n_no_position:
        notes.append(f"TCX: {n_no_position} track point(s) without a position dropped")
    return data, notes


# --------------------------------------------------------------------------------------------
# CSV


def _find_columns(header: list[str], columns: Mapping[str, str], label: str) -> dict[str, int]:
    """Column index per field: explicit ``columns`` first, then the accepted names."""
    norm = [h.strip().lower() for h in header]
    found: dict[str, int] = {}
    for key, name in columns.items():
        if name.strip().lower() not in norm:
            raise TripError(f"--columns {key}={name}: no such column", file=label,
                            fix="the header is " + ",".join(h.strip() for h in header))
        found[key] = norm.index(name.strip().lower())
    for key, names in CSV_COLUMNS.items():
        if key in found:
            continue
        hits = [j for j, h in enumerate(norm) if h in names and j not in found.values()]
        if len(hits) > 1:
            both = " and ".join(repr(header[j].strip()) for j in hits)
            raise TripError(f"columns {both} both look like {key}", file=label,
                            fix=f"choose one with --columns {key}=NAME")
        if hits:
            found[key] = hits[0]
    if "speed_mps" in found and "speed_kmh" in found:
        raise TripError("two speed columns", file=label,
                        fix="choose one with --columns speed_mps=NAME or --columns speed_kmh=NAME")
    return found


def _numbers(rows: list[tuple[int, list[str]]], j: int, name: str, label: str) -> F64:
    out = np.empty(len(rows))
    for k, (line, r) in enumerate(rows):
        text = r[j].strip()
        try:
            out[k] = float(text) if text else math.nan
        except ValueError:
            raise TripError(f"line {line}, column {name}: {text!r} is not a number", file=label,
                            fix="give plain decimal numbers, or map the right column with --columns") from None
    return out


def _times(rows: list[tuple[int, list[str]]], j: int, name: str, label: str) -> F64:
    """Seconds from a time column: numbers are seconds; otherwise every value must be ISO 8601."""
    if name.strip().lower() in NUMERIC_TIME_COLUMNS:
        return _numbers(rows, j, name, label)
    texts = [r[j].strip() for _, r in rows]
    try:
        return np.array([float(x) if x else math.nan for x in texts])
    except ValueError:
        pass
    out = np.empty(len(rows))
    for k, text in enumerate(texts):
        try:
            out[k] = _epoch_s(text) if text else math.nan
        except ValueError:
            raise TripError(f"line {rows[k][0]}, column {name}: {text!r} is neither seconds nor an ISO 8601"
                            " time", file=label, fix="write times like 2024-05-01T10:00:00Z") from None
    return out


def read_trip_csv(path: str | Path, columns: Mapping[str, str] | None = None) -> tuple[Arrays, list[str]]:
    """Read a trip CSV (comma, semicolon or tab separated; ``#`` lines are comments).

    Needs a time column and latitude/longitude or a speed (see :data:`CSV_COLUMNS`; ``columns`` maps
    fields to other header names). Returns the arrays for :func:`qsim.io.trip.build_trip` (empty cells
    are NaN) and notes for the report.
    """
    path = Path(path)
    label = str(path)
    raw = _read_bytes(path)
    if b"\x00" in raw:
        raise TripError("not a text CSV file (binary data)", file=label,
                        fix="give a CSV with a header row such as time_s,lat,lon,alt")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TripError("not a UTF-8 text file", file=label, fix="save the trip as a UTF-8 CSV") from None
    lines = [(k + 1, line) for k, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise TripError("no header row", file=label, fix="give a header row such as time_s,lat,lon,alt")
    head = lines[0][1]
    delimiter = next((d for d in (",", ";", "\t") if d in head), ",")
    try:
        parsed = list(zip((number for number, _ in lines),
                          csv.reader((line for _, line in lines), delimiter=delimiter)))
    except csv.Error as exc:
        raise TripError(f"not a readable CSV file: {exc}", file=label, fix="give a plain CSV file") from None
    header = parsed[0][1]
    rows = parsed[1:]
    if delimiter != ",":  # a ;- or tab-separated export may write decimal commas (0,5): read them as points
        rows = [(line, [c.replace(",", ".") for c in r]) for line, r in rows]
    found = _find_columns(header, columns or {}, label)
    if "grade" in found and "grade_pct" in found:
        raise TripError("two grade columns (grade, grade_pct)", file=label, fix="keep one of them")
    if "time" not in found:
        raise TripError("no time column", file=label,
                        fix="name it one of " + ", ".join(CSV_COLUMNS["time"])
                        + " or map it with --columns time=NAME")
    has_lat, has_lon = "lat" in found, "lon" in found
    has_speed = "speed_mps" in found or "speed_kmh" in found
    if has_lat != has_lon:
        missing = "longitude" if has_lat else "latitude"
        raise TripError(f"no {missing} column", file=label,
                        fix="name it one of " + ", ".join(CSV_COLUMNS["lon" if has_lat else "lat"])
                        + " or map it with --columns")
    if not has_lat and not has_speed:
        raise TripError("no coordinate or speed columns", file=label,
                        fix="give lat/lon (" + ", ".join(CSV_COLUMNS["lat"] + CSV_COLUMNS["lon"]) +
                        ") or speed_mps/speed_kmh, or map them with --columns")
    ncol = len(header)
    for line, r in rows:
        if len(r) != ncol:
            raise TripError(f"line {line}: {len(r)} values for {ncol} columns", file=label,
                            fix="give one value per column on every row")
    names = {key: header[j].strip() for key, j in found.items()}
    data: Arrays = {"time_s": _times(rows, found["time"], names["time"], label)}
    notes: list[str] = []
    fields = {"lat": "lat_deg", "lon": "lon_deg", "alt": "elevation_m", "speed_mps": "speed_mps",
              "grade": "grade", "heading_rad": "heading_rad", "curvature_1pm": "curvature_1pm"}
    for key, out in fields.items():
        if key in found:
            if has_lat and key in ("heading_rad", "curvature_1pm"):
                notes.append(f"column {names[key]} ignored: heading and curvature come from the positions")
                continue
            data[out] = _numbers(rows, found[key], names[key], label)
    if "speed_kmh" in found:
        data["speed_mps"] = _numbers(rows, found["speed_kmh"], names["speed_kmh"], label) / 3.6
    if "grade_pct" in found:
        data["grade"] = _numbers(rows, found["grade_pct"], names["grade_pct"], label) / 100.0
    unused = [h.strip() for j, h in enumerate(header) if j not in found.values() and h.strip()]
    if unused:
        notes.append("column" + ("s " if len(unused) > 1 else " ") + ", ".join(unused) + " not used "
                     "(not a field qsim reads; --columns maps a field to another name)")
    return data, notes


# --------------------------------------------------------------------------------------------
# Import and export


def import_trip(path: str | Path, columns: Mapping[str, str] | None = None, **options: float) -> Trip:
    """Read a ``.gpx``, ``.tcx``, ``.fit`` or ``.csv`` trip and clean it (``options`` are :class:`qsim.io.trip.TripOptions`)."""
    path = Path(path)
    label = str(path)
    opts = TripOptions(**options)
    suffix = path.suffix.lower()
    if suffix in (".gpx", ".tcx"):
        if columns:
            raise TripError("--columns applies to CSV files only", file=label,
                            fix=f"leave it out for {suffix[1:].upper()}")
        data, notes = read_gpx(path) if suffix == ".gpx" else read_tcx(path)
    elif suffix == ".fit":
        if columns:
            raise TripError("--columns applies to CSV files only", file=label, fix="leave it out for FIT")
        from qsim.io.trip_fit import read_fit

        data, notes = read_fit(path)
    elif suffix == ".csv":
        data, notes = read_trip_csv(path, columns)
    else:
        raise TripError(f"unknown trip format {suffix or '(no extension)'!r}", file=label,
                        fix="give a .gpx, .tcx, .fit or .csv file")
    try:
        trip = build_trip(data["time_s"], **{k: v for k, v in data.items() if k != "time_s"}, options=opts)
    except TripError as exc:
        raise exc.with_file(label) from None
    return replace(trip, report=replace(trip.report, notes=tuple(notes) + trip.report.notes))


def trip_columns(trip: Trip) -> dict[str, F64]:
    """The output columns of ``trip`` in file order; channels the trip lacks are left out."""
    cols = {"time_s": trip.time_s, "speed_mps": trip.speed_mps, "grade": trip.grade,
            "distance_m": trip.distance_m, ELEVATION_COLUMN: trip.elevation_m,
            "heading_rad": trip.heading_rad, "curvature_1pm": trip.curvature_1pm}
    return {k: v for k, v in cols.items() if v is not None}


def write_trip_csv(trip: Trip, path: str | Path) -> None:
    """Write the trip as a qsim cycle CSV, atomically (temporary file in the same folder, then replace)."""
    cols = trip_columns(trip)
    table = np.column_stack(list(cols.values()))

    def write(f) -> None:
        np.savetxt(f, table, fmt=[OUTPUT_FORMATS[k] for k in cols], delimiter=",", header=",".join(cols),
                   comments="")

    atomic_write(path, write, mode="w")
