"""``qsim trip``: turn recorded trips (GPX, CSV) into qsim cycles. Thin: the work is in qsim.io.trip(_io)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import click

from qsim.cli.common import error_lines
from qsim.core.errors import QsimError
from qsim.io.trip import Trip, TripOptions
from qsim.io.trip_io import import_trip, parse_column_map, write_trip_csv

_DEFAULTS = TripOptions()
_SHOWN = 5  # times listed per kind of cleaning; the rest are counted


def _times(times: tuple[float, ...]) -> str:
    shown = ", ".join(f"{t:g}" for t in times[:_SHOWN])
    more = f", … (+{len(times) - _SHOWN})" if len(times) > _SHOWN else ""
    return f"t = {shown}{more} s"


def summary_lines(trip: Trip, options: TripOptions) -> list[str]:
    """The cleaning report as short lines of text."""
    r = trip.report
    lines = [f"{r.n_points} points read ({'logged speed' if r.source == 'speed' else 'speed from GPS'})"]
    if r.n_invalid:
        lines.append(f"dropped {r.n_invalid} point(s) without time or valid fix")
    if r.n_duplicates:
        lines.append(f"dropped {r.n_duplicates} duplicate timestamp(s): {_times(r.duplicate_times_s)}")
    if r.n_jumps:
        what = "GPS jump(s)" if r.source == "positions" else "implausible speed sample(s)"
        lines.append(f"removed {r.n_jumps} {what} (> {options.max_speed_mps:g} m/s): {_times(r.jump_times_s)}")
    for g in r.gaps:
        across = f", {g.distance_m:.0f} m straight across" if g.distance_m is not None else ""
        lines.append(f"gap of {g.duration_s:g} s from t = {g.start_s:g} s to {g.end_s:g} s "
                     f"(point {g.point}{across}): not interpolated")
    if r.gaps:
        lines.append(f"resampled within {r.n_segments} valid segment(s)"
                     + (f"; {r.n_short_segments} too short, dropped" if r.n_short_segments else ""))
    if r.n_grade_clipped:
        lines.append(f"grade clipped to ±{options.max_grade:g} at {r.n_grade_clipped} sample(s)")
    if r.n_curvature_clipped:
        lines.append(f"curvature clipped to ±{options.max_curvature_1pm:g} 1/m at {r.n_curvature_clipped}"
                     " sample(s)")
    lines.extend(r.notes)
    km = trip.distance_m[-1] / 1000.0
    lines.append(f"{r.n_samples} samples at 1 Hz, {trip.duration_s / 60.0:.1f} min, {km:.2f} km")
    return lines


@click.group(name="trip")
def trip() -> None:
    """Recorded trips: turn GPS tracks and logger files into qsim cycles."""


@trip.command(name="import")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Cycle CSV to write (replaced atomically).")
@click.option("--columns", metavar="FIELD=NAME,…", default=None,
              help="Map CSV headers to fields time, lat, lon, alt, speed_mps, speed_kmh, grade, "
                   "heading_rad, curvature_1pm.")
@click.option("--smooth-s", type=float, default=_DEFAULTS.smooth_s, show_default=True,
              help="Centered moving-average window for GPS speed and heading [s].")
@click.option("--grade-window-m", type=float, default=_DEFAULTS.grade_window_m, show_default=True,
              help="Distance window of the elevation smoothing for grade [m].")
@click.option("--max-grade", type=float, default=_DEFAULTS.max_grade, show_default=True,
              help="Clip |grade| (rise over run) to this.")
@click.option("--max-speed-mps", type=float, default=_DEFAULTS.max_speed_mps, show_default=True,
              help="Fixes implying a faster speed are GPS jumps [m/s].")
@click.option("--gap-s", type=float, default=_DEFAULTS.gap_s, show_default=True,
              help="Longer steps between fixes split the trip [s].")
def import_command(file: Path, output: Path, columns: str | None, smooth_s: float,
                   grade_window_m: float, max_grade: float, max_speed_mps: float, gap_s: float) -> None:
    """Convert a recorded trip FILE (.gpx, .tcx, .fit or .csv) into a 1 Hz qsim cycle CSV.

    Speed, distance, grade (from altitude) and heading/curvature come from the GPS fixes; a CSV
    with time_s and speed_mps or speed_kmh (a data logger's file) passes its speed through.
    Duplicate timestamps, GPS jumps and gaps are removed or split and reported. See docs/trips.md.

    \b
    Example:
      qsim trip import ride.gpx -o ride.csv
      qsim trip import log.csv -o ride.csv --columns time=Zeit,lat=Breite,lon=Laenge,alt=Hoehe
    """
    with error_lines():  # also when the group is used on its own
        if output.resolve() == file.resolve():
            raise QsimError("output would overwrite the input", file=str(output),
                            fix="give another -o file")
        options = TripOptions(smooth_s=smooth_s, grade_window_m=grade_window_m, max_grade=max_grade,
                              max_speed_mps=max_speed_mps, gap_s=gap_s)
        result = import_trip(file, columns=parse_column_map(columns), **asdict(options))
        write_trip_csv(result, output)
    from qsim.reports.render import console

    out = console(highlight=False)  # (lines wrap at the terminal's width, at spaces)
    for line in [*summary_lines(result, options), f"wrote {output}"]:
        out.print(line, markup=False)
