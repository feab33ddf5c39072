"""Routes given by distance (circuits, hill climbs): reading, validation, laps and the step grid.

A route is a table over the distance travelled along the road, ``distance_m`` (strictly
increasing; shifted to start at 0), with the road's height as ``elevation_m`` or its grade as
``grade`` (rise over run, tan θ) or ``grade_pct``; optional ``wind_mps`` (head wind positive),
``curvature_1pm`` (positive in left turns) and ``speed_mps`` (a prescribed speed, for backward
runs). Without a grade column the route is flat.

Between two points the road is straight in height: elevation is linear in distance, so each
section ``k`` has one grade ``sin θₖ = Δhₖ/Δsₖ`` (the distance is along the road, as in
:func:`qsim.core.cycle.discretise`). A grade column is turned into elevation by
``Δhₖ = Δsₖ·sin(atan(ḡₖ))`` with ``ḡₖ`` the mean of the two points' grades. Wind and curvature
are averaged over each section in the same way (section values, "optional wind per section").

A route driven for several **laps** must be a closed circuit: it has to end at the height it
starts (within 0.5 m or 0.1 % of its length), or every lap would climb. A point-to-point route is
driven once.

Errors are :class:`RouteError` (a :class:`qsim.core.errors.QsimError`): one line naming the file, the
line and column, and the fix.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Cycle
from qsim.core.errors import QsimError, did_you_mean
from qsim.io.csv_table import read_csv_table
from qsim.io.resources import data_dir

F64 = NDArray[np.float64]

GRADE_COLUMNS = ("grade", "grade_pct", "elevation_m")
OPTIONAL_COLUMNS = ("wind_mps", "curvature_1pm", "speed_mps")
KNOWN = ("distance_m", *GRADE_COLUMNS, *OPTIONAL_COLUMNS)
MAX_GRADE = 0.5  # rise over run; steeper is taken as an input mistake (percent given as a fraction)
CIRCUIT_FOLDER = "circuits"  # bundled circuits: cycles/circuits/<name>.csv


class RouteError(QsimError):
    """A route file or name is invalid."""


@dataclass(frozen=True)
class Route:
    """A validated route (one lap); arrays have one value per point, sections lie between points."""

    name: str
    distance_m: F64  # along the road, from 0
    elevation_m: F64
    wind_mps: F64 | None = None
    curvature_1pm: F64 | None = None
    speed_mps: F64 | None = None
    laps: int = 1
    source: str = ""
    sha256: str = ""

    @property
    def lap_length_m(self) -> float:
        return float(self.distance_m[-1])

    @property
    def length_m(self) -> float:
        return self.lap_length_m * self.laps

    @property
    def section_grade_rad(self) -> F64:
        """Grade angle of each section, ``asin(Δh/Δs)``."""
        return np.arcsin(np.diff(self.elevation_m) / np.diff(self.distance_m))

    def climb_m(self) -> float:
        """Total height climbed in one lap (sum of the rises)."""
        return float(np.sum(np.maximum(np.diff(self.elevation_m), 0.0)))

    def with_laps(self, laps: int) -> Route:
        return _check_laps(Route(self.name, self.distance_m, self.elevation_m, self.wind_mps, self.curvature_1pm,
                                 self.speed_mps, laps, self.source, self.sha256))

    def stats(self) -> dict[str, float | int | str]:
        return {"name": self.name, "lap_length_m": self.lap_length_m, "laps": self.laps,
                "climb_per_lap_m": self.climb_m(),
                "max_grade": float(np.max(np.tan(np.abs(self.section_grade_rad)))),
                "elevation_range_m": float(np.ptp(self.elevation_m))}


def _section_mean(x: F64 | None) -> F64 | None:
    return None if x is None else 0.5 * (x[1:] + x[:-1])


@dataclass(frozen=True)
class Grid:
    """The route over all laps cut into steps of at most ``max_step_m`` (each section subdivided
    evenly, so every route point is a step boundary and each step has one section's values)."""

    edges_m: F64  # (M + 1,) step boundaries over all laps
    grade_rad: F64  # (M,) per step
    wind_mps: F64  # (M,)
    curvature_1pm: F64  # (M,)
    steps_per_lap: int
    laps: int

    @property
    def step_m(self) -> F64:
        return np.diff(self.edges_m)


def grid(route: Route, max_step_m: float = 2.0) -> Grid:
    """Step grid for a forward run (see :class:`Grid`)."""
    if not max_step_m > 0:
        raise RouteError(f"step must be > 0 m (got {max_step_m})", fix="give a positive step")
    ds = np.diff(route.distance_m)
    n_sub = np.maximum(1, np.ceil(ds / max_step_m - 1e-9)).astype(int)
    sec = np.repeat(np.arange(ds.size), n_sub)
    frac = np.concatenate([np.arange(k) / k for k in n_sub])
    lap_edges = np.append(route.distance_m[:-1][sec] + frac * ds[sec], route.distance_m[-1])
    theta = route.section_grade_rad[sec]
    zeros = np.zeros(sec.size)
    wind = _section_mean(route.wind_mps)
    curv = _section_mean(route.curvature_1pm)
    laps = route.laps
    m = sec.size
    edges = np.concatenate([lap_edges[:-1] + k * route.lap_length_m for k in range(laps)]
                           + [[laps * route.lap_length_m]])
    return Grid(edges_m=edges, grade_rad=np.tile(theta, laps),
                wind_mps=np.tile(wind[sec] if wind is not None else zeros, laps),
                curvature_1pm=np.tile(curv[sec] if curv is not None else zeros, laps),
                steps_per_lap=m, laps=laps)


def to_cycle(route: Route, speed_mps: float | F64 | None = None) -> Cycle:
    """The route as a cycle for a backward (speed-prescribed) run, over all laps.

    Samples lie at the route points; the speed is ``speed_mps`` (a constant, or one value per
    point) or the route's own ``speed_mps`` column. The time between two points is
    ``Δt = 2Δs/(vₖ + vₖ₊₁)``, so the cycle's trapezoid distance is the route's distance exactly, and
    the cycle carries the elevation (so its grades are the route's sections) plus wind and
    curvature (``curvature_1pm`` in ``extra``).
    """
    laps = route.laps
    s = np.concatenate([route.distance_m[:-1] + k * route.lap_length_m for k in range(laps)]
                       + [[laps * route.lap_length_m]])

    def tile(x: F64 | None) -> F64 | None:
        return None if x is None else np.append(np.tile(x[:-1], laps), x[-1])

    if speed_mps is None:
        if route.speed_mps is None:
            raise RouteError("no speed for a backward run", file=route.source or route.name,
                             fix="give a speed (e.g. --speed-kmh) or a speed_mps column in the route")
        v = tile(route.speed_mps)
    else:
        v = np.broadcast_to(np.asarray(speed_mps, dtype=float), route.distance_m.shape)
        v = tile(np.asarray(v))
    pair = v[1:] + v[:-1]
    if np.any(pair <= 0):
        k = int(np.flatnonzero(pair <= 0)[0])
        raise RouteError(f"speed is 0 at both ends of the section at distance_m = {s[k]:g}",
                         file=route.source or route.name, fix="the vehicle must move on every section")
    t = np.concatenate(([0.0], np.cumsum(2.0 * np.diff(s) / pair)))
    elev = tile(route.elevation_m)
    extra = {}
    if route.curvature_1pm is not None:
        extra["curvature_1pm"] = tile(route.curvature_1pm)
    return Cycle(name=f"{route.name}@route", time_s=t, speed_mps=np.asarray(v, dtype=float), elevation_m=elev,
                 wind_mps=tile(route.wind_mps), source=route.source, sha256=route.sha256, extra=extra)


# ------------------------------------------------------------------------------------ reading


def read_route_csv(path: str | Path, name: str | None = None, laps: int = 1) -> Route:
    """Read and validate a route CSV (module docstring)."""
    path = Path(path)
    label = str(path)
    table = read_csv_table(path, RouteError, "distance_m,elevation_m")
    header, n_rows, cols, raw = table.header, table.n_rows, table.columns, table.raw
    if "distance_m" not in cols:
        if "distance_km" in cols:
            raise RouteError("distance is given in km (distance_km)", file=label,
                             fix="give distance_m in metres (multiply by 1000)")
        hint = did_you_mean("distance_m", header)
        raise RouteError("no distance_m column", file=label,
                         fix=(hint + " " if hint else "") + f"a route needs distance_m; the header is {','.join(header)}")
    unknown = [h for h in header if h not in KNOWN]
    if unknown:
        hint = did_you_mean(unknown[0], KNOWN)
        raise RouteError(f"unknown column {unknown[0]!r}", file=label,
                         fix=hint or f"known columns: {', '.join(KNOWN)}")
    grade_cols = [c for c in GRADE_COLUMNS if c in cols]
    if len(grade_cols) > 1:
        raise RouteError(f"two grade columns ({', '.join(grade_cols)})", file=label,
                         fix="keep one of grade, grade_pct, elevation_m")
    if n_rows < 2:
        raise RouteError(f"{n_rows} data row(s); a route needs at least two", file=label,
                         fix="add rows: N points make N-1 sections")
    column = table.numbers

    s = column("distance_m")
    bad = np.flatnonzero(np.diff(s) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise table.fail(k, "distance_m", f"{s[k]:g} does not increase (previous {s[k - 1]:g})",
                         "sort the rows by distance and remove repeated points")
    s = s - s[0]
    if grade_cols and grade_cols[0] == "elevation_m":
        elev = column("elevation_m")
        g = np.diff(elev) / np.diff(s)
        steep = np.flatnonzero(np.abs(g) > MAX_GRADE)
        if steep.size:
            k = int(steep[0]) + 1
            raise table.fail(k, None, f"the rise from the previous point is {100 * g[k - 1]:.0f} % of the "
                             f"distance (more than {100 * MAX_GRADE:.0f} %)",
                             "check the units: elevation_m and distance_m are both in metres")
        elev = elev - elev[0]
    elif grade_cols:
        gc = grade_cols[0]
        g = column(gc) / (100.0 if gc == "grade_pct" else 1.0)
        steep = np.flatnonzero(np.abs(g) > MAX_GRADE)
        if steep.size:
            k = int(steep[0])
            fix = ("grade is rise over run (0.05 = 5 %); give percent in a grade_pct column" if gc == "grade"
                   else "give the grade in percent (5 = 5 %)")
            raise table.fail(k, gc, f"grade {g[k]:g} is steeper than {MAX_GRADE:g}", fix)
        gm = 0.5 * (g[1:] + g[:-1])
        elev = np.concatenate(([0.0], np.cumsum(np.diff(s) * np.sin(np.arctan(gm)))))
    else:
        elev = np.zeros_like(s)
    opt = {c: (column(c) if c in cols else None) for c in OPTIONAL_COLUMNS}
    if opt["speed_mps"] is not None and np.any(opt["speed_mps"] < 0):
        k = int(np.flatnonzero(opt["speed_mps"] < 0)[0])
        raise table.fail(k, "speed_mps", "negative speed", "speeds must be >= 0")
    route = Route(name=name or path.stem, distance_m=s, elevation_m=elev, wind_mps=opt["wind_mps"],
                  curvature_1pm=opt["curvature_1pm"], speed_mps=opt["speed_mps"], laps=1, source=label,
                  sha256=hashlib.sha256(raw).hexdigest())
    return route.with_laps(laps)


def _check_laps(route: Route) -> Route:
    if not isinstance(route.laps, (int, np.integer)) or route.laps < 1:
        raise RouteError(f"laps must be a whole number >= 1 (got {route.laps!r})", file=route.source or route.name,
                         fix="give --laps 1 or more")
    if route.laps > 1:
        gap = float(route.elevation_m[-1] - route.elevation_m[0])
        if abs(gap) > max(0.5, 1e-3 * route.lap_length_m):
            raise RouteError(f"the circuit does not close: a lap ends {gap:+.1f} m from its start height",
                             file=route.source or route.name,
                             fix="a lap must end at the height it starts; drive a point-to-point route with laps = 1")
    return route


def bundled_circuits() -> list[str]:
    folder = data_dir("cycles") / CIRCUIT_FOLDER
    return sorted(p.stem for p in folder.glob("*.csv")) if folder.is_dir() else []


def load_route(name_or_path: str | Path | Route, laps: int | None = None) -> Route:
    """A route from a path or a bundled circuit name (``cycles/circuits/<name>.csv``)."""
    if isinstance(name_or_path, Route):
        return name_or_path if laps is None else name_or_path.with_laps(laps)
    text = str(name_or_path)
    p = Path(text).expanduser()
    if p.is_file():
        return read_route_csv(p, laps=laps or 1)
    bundled = data_dir("cycles") / CIRCUIT_FOLDER / f"{text}.csv"
    if "/" not in text and "\\" not in text and bundled.is_file():
        return read_route_csv(bundled, name=text, laps=laps or 1)
    names = bundled_circuits()
    hint = did_you_mean(text, names)
    raise RouteError(f"no such file or bundled circuit '{text}'", file=text,
                     fix=(hint + " " if hint else "") + f"give a path to a route CSV or one of: {', '.join(names)}")
