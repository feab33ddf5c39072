"""Reading a Garmin FIT activity (``.fit``) with fitdecode (optional: the ``qsim-vehicle[fit]`` extra).

Every ``record`` message with a position becomes a track point: ``timestamp``, ``position_lat`` /
``position_long`` (semicircles: degrees = s·180/2³¹, a resolution of ~9 mm) and ``enhanced_altitude``
(or ``altitude``), m. Records without a position (indoor, heart rate only) are dropped and counted.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from qsim.io.trip import TripError

SEMICIRCLE_DEG = 180.0 / 2**31


def read_fit(path: str | Path) -> tuple[dict[str, np.ndarray], list[str]]:
    """Track points of a FIT activity: the arrays of :func:`qsim.io.trip_io.read_gpx` and notes."""
    label = str(path)
    try:
        import fitdecode
    except ImportError:
        raise TripError("reading FIT files needs fitdecode", file=label,
                        fix="pip install 'qsim-vehicle[fit]', or export the activity as GPX or TCX") from None
    times, lats, lons, eles = [], [], [], []
    n_no_position = 0
    try:
        with fitdecode.FitReader(label, check_crc=fitdecode.CrcCheck.RAISE) as reader:
            for frame in reader:
                if not isinstance(frame, fitdecode.FitDataMessage) or frame.name != "record":
                    continue
                fields = {f.name: f.value for f in frame.fields}
                lat, lon, stamp = fields.get("position_lat"), fields.get("position_long"), fields.get("timestamp")
                if lat is None or lon is None:
                    n_no_position += 1
                    continue
                alt = fields.get("enhanced_altitude", fields.get("altitude"))
                times.append(stamp.timestamp() if stamp is not None else math.nan)
                lats.append(lat * SEMICIRCLE_DEG)
                lons.append(lon * SEMICIRCLE_DEG)
                eles.append(float(alt) if alt is not None else math.nan)
    except OSError as exc:
        raise TripError(f"cannot read file: {exc.strerror}", file=label, fix="check the path") from None
    except fitdecode.FitError as exc:
        raise TripError(f"not a valid FIT file ({exc})", file=label,
                        fix="give a .fit activity from a GPS watch or bike computer") from None
    if not lats:
        raise TripError("no records with a position", file=label, fix="give a FIT activity recorded with GPS")
    if all(math.isnan(x) for x in times):
        raise TripError("the records have no timestamp", file=label, fix="give a recorded FIT activity")
    data = {"time_s": np.array(times), "lat_deg": np.array(lats), "lon_deg": np.array(lons)}
    if not all(math.isnan(x) for x in eles):
        data["elevation_m"] = np.array(eles)
    notes = [f"FIT: {len(lats)} records with a position"]
    if n_no_position:
        notes.append(f"FIT: {n_no_position} record(s) without a position dropped")
    return data, notes
