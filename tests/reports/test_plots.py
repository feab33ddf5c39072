"""qsim.reports.plots and ``qsim plot``: every kind renders for every bundled vehicle, without warnings."""

from __future__ import annotations

import json
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

pytest.importorskip("matplotlib")

import qsim
from cli_helpers import error_line, invoke
from qsim.core.errors import OptionError, QsimError
from qsim.io.output import write_timeseries
from qsim.io.resources import bundled_names
from qsim.reports import plots
from qsim.studies.compare import from_result, read_result

VEHICLES = bundled_names("vehicles")


def expected_kinds(vehicle: str) -> list[str]:
    """The kinds a vehicle's result should offer: soc with a battery, the maps with their machine."""
    veh = qsim.load_vehicle(vehicle)
    has = {"soc": veh.battery is not None, "engine_map": veh.engine is not None, "shift_map": veh.shift_map is not None,
           "motor_map": veh.motor is not None,
           "generator_map": getattr(veh, "generator", None) is not None}
    return [k for k in plots.KINDS if has.get(k, True)]


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("results")
    return {v: write_timeseries(qsim.simulate(v, "us06"), folder / f"{v}.parquet") for v in VEHICLES}


def render_strict(source, kind: str, fmt: str = "png") -> bytes:
    """Render with every warning turned into an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return plots.render(source, kind, fmt, dpi=60)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_every_kind_renders_for_every_vehicle(vehicle, saved):
    data = read_result(saved[vehicle])
    kinds = plots.available_kinds(data)
    assert kinds == expected_kinds(vehicle)
    for kind in kinds:
        png = render_strict(data, kind)
        assert png.startswith(b"\x89PNG") and len(png) > 5000, kind
        assert b"matplotlib" not in png.lower()  # no tool metadata


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_svg_from_an_in_memory_run(vehicle):
    result = qsim.simulate(vehicle, "udds")
    svg = render_strict(result, "losses", "svg")
    assert svg.lstrip().startswith(b"<?xml") and b"</svg>" in svg


def test_kinds_that_do_not_apply_are_refused(saved):
    bev = read_result(saved["compact_bev"])
    ice = read_result(saved["midsize_conventional"])
    with pytest.raises(OptionError, match="needs an engine; compact_bev has none"):
        plots.figure(bev, "engine_map")
    with pytest.raises(OptionError, match="needs a battery"):
        plots.figure(ice, "soc")
    with pytest.raises(OptionError, match="did you mean 'speed'"):
        plots.check_kind("sped")


def test_plot_result_all_writes_one_file_per_kind(tmp_path, saved):
    written = plots.plot_result(saved["midsize_conventional"], "all", tmp_path / "run.png", dpi=50)
    assert [p.name for p in written] == [f"run_{k}.png" for k in expected_kinds("midsize_conventional")]
    assert all(p.stat().st_size > 1000 for p in written)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left
    one = plots.plot_result(qsim.simulate("compact_bev", "udds"), "soc", tmp_path / "soc.svg")
    assert one == [tmp_path / "soc.svg"] and one[0].read_bytes().lstrip().startswith(b"<?xml")


def test_trace_misses_are_drawn(saved):
    data = read_result(saved["midsize_conventional"])
    assert data.summary["trace_miss_s"] > 0
    fig = plots.figure(data, "speed")
    labels = [h.get_label() for h in fig.axes[0].get_legend().legend_handles]
    assert any(lbl.startswith("trace missed") for lbl in labels)
    assert any(lbl.startswith("not achievable") for lbl in labels)


def _with_operating_line(path: Path, out: Path) -> Path:
    table = pq.read_table(path)
    meta = dict(table.schema.metadata)
    line = {"speed_radps": [100.0, 200.0, 300.0, 400.0], "torque_nm": [80.0, 110.0, 130.0, 140.0]}
    meta[b"operating_line_json"] = json.dumps(line).encode()
    pq.write_table(table.replace_schema_metadata(meta), out)
    return out


def test_engine_map_draws_an_operating_line_when_the_result_has_one(tmp_path, saved):
    data = read_result(_with_operating_line(saved["midsize_conventional"], tmp_path / "hev.parquet"))
    assert np.allclose(data.extra["operating_line"]["torque_nm"], [80, 110, 130, 140])
    render_strict(data, "engine_map")
    labels = [ln.get_label() for ln in plots.figure(data, "engine_map").axes[0].get_lines()]
    assert "optimal operating line" in labels
    plain = plots.figure(read_result(saved["midsize_conventional"]), "engine_map")
    assert "optimal operating line" not in [ln.get_label() for ln in plain.axes[0].get_lines()]
    # in memory: a hybrid's flows carry the genset's operating line (Flows.hybrid.operating_line)
    result = qsim.simulate("series_hev", "udds")
    hooked = from_result(result)
    np.testing.assert_array_equal(hooked.extra["operating_line"]["torque_nm"],
                                  result.vehicle.genset.line.engine_torque_nm)
    render_strict(hooked, "engine_map")


def test_map_plots_need_the_vehicle_file(tmp_path):
    src = Path(qsim.load_vehicle("compact_bev").source)
    mine = tmp_path / "my_bev.toml"
    text = src.read_text(encoding="utf-8").replace('name = "compact_bev"', 'name = "my_bev"')
    mine.write_text(text.replace('efficiency_map = "MC_AC75_eff"', 'efficiency_map = "MC_AC75_eff"  # copy'),
                    encoding="utf-8")
    saved = write_timeseries(qsim.simulate(mine, "udds"), tmp_path / "mine.parquet")
    mine.unlink()
    data = read_result(saved)
    with pytest.raises(QsimError, match="cannot find the vehicle file"):
        plots.figure(data, "motor_map")
    render_strict(data, "speed")  # the other kinds need no vehicle
    render_strict(data, "soc")


def test_missing_matplotlib_names_the_extra(monkeypatch, saved):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(QsimError) as err:
        plots.figure(read_result(saved["compact_bev"]), "speed")
    assert 'pip install "qsim-vehicle[plot]"' in err.value.message


def test_cli_plot(tmp_path, saved):
    r = invoke("plot", str(saved["compact_bev"]), "--kind", "motor_map", "-o", str(tmp_path / "m.png"))
    assert r.exit_code == 0, r.output
    assert (tmp_path / "m.png").read_bytes().startswith(b"\x89PNG")
    r = invoke("plot", str(saved["compact_bev"]), "--kind", "all", "-o", str(tmp_path / "all.svg"))
    assert r.exit_code == 0 and r.output.count("wrote ") == len(expected_kinds("compact_bev"))


def test_cli_plot_errors(tmp_path, saved):
    good = str(saved["compact_bev"])
    line = error_line(invoke("plot", good, "--kind", "sped", "-o", str(tmp_path / "a.png")))
    assert "unknown plot kind 'sped'" in line and "did you mean 'speed'" in line
    r = invoke("plot", good, "--kind", "speed", "-o", str(tmp_path / "no" / "such" / "a.png"))
    assert r.exit_code == 0 and (tmp_path / "no" / "such" / "a.png").is_file()  # the folder is made
    (tmp_path / "plain").write_text("a file, not a folder")
    line = error_line(invoke("plot", good, "--kind", "speed", "-o", str(tmp_path / "plain" / "a.png")))
    assert "cannot create the output folder" in line
    line = error_line(invoke("plot", good, "--kind", "speed", "-o", str(tmp_path / "a.jpg")))
    assert "unknown image format" in line
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0]}), other)
    line = error_line(invoke("plot", str(other), "--kind", "speed", "-o", str(tmp_path / "b.png")))
    assert "not a qsim result" in line
    garbage = tmp_path / "garbage.parquet"
    garbage.write_bytes(b"not parquet at all")
    assert "not a Parquet file" in error_line(invoke("plot", str(garbage), "--kind", "speed",
                                                     "-o", str(tmp_path / "c.png")))
    line = error_line(invoke("plot", str(saved["midsize_conventional"]), "--kind", "soc",
                             "-o", str(tmp_path / "d.png")))
    assert "needs a battery" in line
    # a folder we may not write to (not testable as root, who may write anywhere)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):
            line = error_line(invoke("plot", good, "--kind", "speed", "-o", str(ro / "x.png")))
            assert "cannot write here" in line
    finally:
        ro.chmod(0o700)
