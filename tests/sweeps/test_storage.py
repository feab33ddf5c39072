"""The output location (a folder or an fsspec URL) and the map files shipped with a sweep's plan."""

from __future__ import annotations

import hashlib
import shutil
import tomllib
from pathlib import Path

import pytest

import qsim
from qsim.sweeps.files import collect
from qsim.sweeps.storage import Location, StorageError

SRC = Path(qsim.__file__).resolve().parents[1]


@pytest.mark.parametrize("as_url", [False, True])
def test_a_location_writes_atomically_and_lists_below_it(tmp_path, as_url):
    if as_url:
        pytest.importorskip("fsspec")
    root = tmp_path / "out"
    loc = Location(root.as_uri() if as_url else str(root))
    assert not loc.exists()
    loc.makedirs("cycle=udds")
    loc.write("cycle=udds/a.parquet", lambda fh: fh.write(b"abc"))
    loc.write("_sweep.json", lambda fh: fh.write(b"{}"))
    assert loc.exists() and loc.exists("_sweep.json") and loc.read_text("_sweep.json") == "{}"
    assert sorted(loc.list_files()) == ["_sweep.json", "cycle=udds/a.parquet"]
    assert (root / "cycle=udds" / "a.parquet").read_bytes() == b"abc"

    def half(fh):  # a write that fails half-way leaves neither the file nor its temporary
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        loc.write("cycle=udds/b.parquet", half)
    assert sorted(loc.list_files()) == ["_sweep.json", "cycle=udds/a.parquet"]


def test_a_url_of_a_filesystem_without_its_package_is_one_error():
    pytest.importorskip("fsspec")
    with pytest.raises(StorageError, match=r"cannot open the output URL \(Protocol not known: nosuchfs\)"):
        Location("nosuchfs://bucket/x").exists()
    try:
        import gcsfs  # noqa: F401
    except ImportError:
        with pytest.raises(StorageError, match=r"gs:// needs gcsfs, which is not installed"):
            Location("gs://bucket/x").exists()


def test_the_plan_ships_the_vehicle_maps_and_those_the_set_values_name(tmp_path):
    raw = tomllib.loads((SRC / "vehicles" / "compact_bev.toml").read_text())
    name = raw["motor"]["efficiency_map"]
    shutil.copy(SRC / "maps" / f"{name}.csv", tmp_path / "a.csv")
    (tmp_path / "b.csv").write_bytes((SRC / "maps" / f"{name}.csv").read_bytes() + b"\n")
    bundle = collect(raw, str(tmp_path / "car.toml"), ["motor.efficiency_map", "chassis.mass_kg"],
                     [["a.csv", "b.csv", "missing.csv"], [1300, 1400]])
    shas = {hashlib.sha256(p.read_bytes()).hexdigest() for p in (tmp_path / "a.csv", tmp_path / "b.csv")}
    assert shas <= set(bundle.blobs)  # by content
    assert bundle.refs[str(tmp_path / "a.csv")] != bundle.refs[str(tmp_path / "b.csv")]
    assert f"maps:{name}" in bundle.refs  # a bundled map, by its name
    assert not any("missing" in r for r in bundle.refs)  # (the variant that names it records its error)
