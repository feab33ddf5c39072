"""Trip distances follow the WGS84 ellipsoid: a track along a geodesic comes out as long as the geodesic
(to 1e-6) at several latitudes and headings, where the sphere is off by up to ±0.5 %."""

from __future__ import annotations

import numpy as np
import pyproj  # (the test extra has it)
import pytest

from qsim.io import trip_signals
from qsim.io.trip import build_trip
from qsim.io.trip_signals import course_rad, geodesic_m, haversine_m

GEOD = pyproj.Geod(ellps="WGS84")


def test_published_lengths_of_a_degree():
    # one degree of latitude on WGS84 (e.g. the NGA/NIMA TR8350.2 tables): 110 574 m at the equator,
    # 111 132 m at 45°, 111 694 m at the pole; the mean-radius sphere gives 111 195 m everywhere
    assert geodesic_m(-0.5, 0.0, 0.5, 0.0) == pytest.approx(110_574.4, abs=1.0)
    assert geodesic_m(44.5, 0.0, 45.5, 0.0) == pytest.approx(111_132.0, abs=1.0)
    assert geodesic_m(89.0, 0.0, 90.0, 0.0) == pytest.approx(111_693.9, abs=1.0)
    # one degree of longitude at the equator: a·π/180 = 111 319.49 m
    assert geodesic_m(0.0, 10.0, 0.0, 11.0) == pytest.approx(6_378_137.0 * np.pi / 180, rel=1e-12)


@pytest.mark.parametrize("lat0", [0.0, 30.0, 48.137, 60.0, 75.0, -45.0])
@pytest.mark.parametrize("azimuth_deg", [0.0, 45.0, 90.0, 135.0, 250.0])
def test_trip_distance_is_the_geodesic_length(lat0, azimuth_deg):
    # 600 s at 15 m/s along one geodesic: fixes every second, 9 km
    n, speed = 601, 15.0
    lon, lat, _ = GEOD.fwd(np.full(n, 11.0), np.full(n, lat0), np.full(n, azimuth_deg), speed * np.arange(n))
    trip = build_trip(np.arange(n, dtype=float), lat_deg=lat, lon_deg=lon)
    length = speed * (n - 1)
    assert trip.distance_m[-1] == pytest.approx(length, rel=1e-6)
    # the sphere would not pass: its length differs by more than the tolerance (up to 0.5 %)
    sphere = float(np.sum(haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])))
    assert abs(sphere / length - 1) > 1e-5
    # the course along a meridian or the equator is known exactly (ENU yaw: counter-clockwise from east)
    if azimuth_deg == 0.0:
        np.testing.assert_allclose(course_rad(lat[:-1], lon[:-1], lat[1:], lon[1:]), np.pi / 2, atol=1e-9)


def test_without_pyproj_the_sphere_is_used_and_said(monkeypatch):
    monkeypatch.setattr(trip_signals, "_GEOD", None)
    n = 301
    lon, lat, _ = GEOD.fwd(np.full(n, 11.0), np.full(n, 48.0), np.full(n, 90.0), 10.0 * np.arange(n))
    trip = build_trip(np.arange(n, dtype=float), lat_deg=lat, lon_deg=lon)
    assert trip_signals.SPHERE_NOTE in trip.report.notes
    sphere = float(np.sum(haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])))
    assert trip.distance_m[-1] == pytest.approx(sphere, rel=1e-6)


def _tcx(t, lat, lon, ele) -> str:
    start = np.datetime64("2024-05-01T10:00:00")
    pts = "".join(
        f"<Trackpoint><Time>{start + np.timedelta64(int(t[i]), 's')}Z</Time><Position>"
        f"<LatitudeDegrees>{lat[i]:.9f}</LatitudeDegrees><LongitudeDegrees>{lon[i]:.9f}</LongitudeDegrees>"
        f"</Position><AltitudeMeters>{ele[i]:.2f}</AltitudeMeters><HeartRateBpm><Value>120</Value>"
        "</HeartRateBpm></Trackpoint>" for i in range(len(t)))
    hr_only = "<Trackpoint><Time>2024-05-01T10:00:00Z</Time><HeartRateBpm><Value>90</Value></HeartRateBpm></Trackpoint>"
    return ('<?xml version="1.0"?><TrainingCenterDatabase xmlns="http://www.garmin.com/xmlschemas/'
            'TrainingCenterDatabase/v2"><Activities><Activity Sport="Biking"><Id>2024-05-01T10:00:00Z</Id>'
            f'<Lap StartTime="2024-05-01T10:00:00Z"><Track>{hr_only}{pts}</Track></Lap></Activity></Activities>'
            "</TrainingCenterDatabase>")


def test_tcx_track_reads_like_the_geodesic(tmp_path):
    from click.testing import CliRunner

    from qsim.cli.app import cli
    from qsim.core.cycle import read_cycle_csv
    from qsim.io.trip_io import import_trip

    n, speed = 301, 8.0
    lon, lat, _ = GEOD.fwd(np.full(n, 7.0), np.full(n, 46.0), np.full(n, 30.0), speed * np.arange(n))
    ele = 400.0 + 0.04 * speed * np.arange(n)  # a 4 % climb
    path = tmp_path / "ride.tcx"
    path.write_text(_tcx(np.arange(n), lat, lon, ele))
    trip = import_trip(path)
    assert trip.distance_m[-1] == pytest.approx(speed * (n - 1), rel=1e-6)
    np.testing.assert_allclose(trip.grade[50:-50], 0.04, atol=1e-4)
    assert "TCX: 301 track points" in trip.report.notes
    assert any("1 track point(s) without a position dropped" in x for x in trip.report.notes)
    out = tmp_path / "ride.csv"
    res = CliRunner().invoke(cli, ["trip", "import", str(path), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert read_cycle_csv(out).distance_m == pytest.approx(speed * (n - 1), rel=1e-4)


def test_bad_tcx_is_one_error(tmp_path):
    from qsim.io.trip import TripError
    from qsim.io.trip_io import import_trip

    path = tmp_path / "x.tcx"
    path.write_text("<gpx></gpx>")
    with pytest.raises(TripError, match="not a TCX document"):
        import_trip(path)


def test_the_sphere_error_quoted_in_docs_trips():
    # 100 m steps from every latitude (−89…89°) in every heading: the sphere's relative error
    lat, az = np.meshgrid(np.linspace(-89, 89, 179), np.linspace(0, 180, 37))
    lat, az = lat.ravel(), az.ravel()
    lon2, lat2, _ = GEOD.fwd(np.zeros_like(lat), lat, az, np.full(lat.size, 100.0))
    err = haversine_m(lat, 0.0, lat2, lon2) / 100.0 - 1.0
    assert 100 * err.min() == pytest.approx(-0.45, abs=0.005) and 100 * err.max() == pytest.approx(0.56, abs=0.005)
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "trips.md").read_text(encoding="utf-8")
    assert "−0.45 % to +0.56 %" in doc


def _write_fit(path, t, lat, lon, ele) -> None:
    """A FIT activity written with fit-tool (a test dependency): file id, then one record per fix."""
    import datetime

    from fit_tool.fit_file_builder import FitFileBuilder
    from fit_tool.profile.messages.file_id_message import FileIdMessage
    from fit_tool.profile.messages.record_message import RecordMessage
    from fit_tool.profile.profile_type import FileType, Manufacturer

    t0 = round(datetime.datetime(2024, 5, 1, 10, tzinfo=datetime.UTC).timestamp() * 1000)
    builder = FitFileBuilder(auto_define=True, min_string_size=50)
    fid = FileIdMessage()
    fid.type, fid.manufacturer, fid.product, fid.serial_number = FileType.ACTIVITY, Manufacturer.DEVELOPMENT.value, 0, 1
    fid.time_created = t0
    builder.add(fid)
    indoor = RecordMessage()  # a record without a position (heart rate only)
    indoor.timestamp = t0
    builder.add(indoor)
    for i in range(len(t)):
        r = RecordMessage()
        r.timestamp, r.position_lat, r.position_long, r.altitude = t0 + int(t[i] * 1000), lat[i], lon[i], ele[i]
        builder.add(r)
    builder.build().to_file(str(path))


def test_fit_activity_reads_like_the_geodesic(tmp_path):
    from qsim.io.trip_io import import_trip

    n, speed = 301, 8.0
    lon, lat, _ = GEOD.fwd(np.full(n, 7.0), np.full(n, 46.0), np.full(n, 120.0), speed * np.arange(n))
    ele = 400.0 + 0.03 * speed * np.arange(n)
    path = tmp_path / "ride.fit"
    _write_fit(path, np.arange(n, dtype=float), lat, lon, ele)
    trip = import_trip(path)
    # FIT stores positions in semicircles (~9 mm): the length agrees to 1e-5 (2.4 m of 2.4 km → 2.4 cm)
    assert trip.distance_m[-1] == pytest.approx(speed * (n - 1), rel=1e-5)
    np.testing.assert_allclose(trip.grade[50:-50], 0.03, atol=2e-4)
    assert "FIT: 301 records with a position" in trip.report.notes
    assert "FIT: 1 record(s) without a position dropped" in trip.report.notes
    bad = tmp_path / "bad.fit"
    bad.write_bytes(b"\x0e\x10not a fit file at all")
    from qsim.io.trip import TripError

    with pytest.raises(TripError, match="not a valid FIT file"):
        import_trip(bad)
