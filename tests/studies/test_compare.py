"""qsim.studies.compare and ``qsim compare``: run specs, saved results, the comparison rows and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import qsim
from cli_helpers import error_line, invoke
from qsim.core.audit import GROUPS
from qsim.core.errors import OptionError, QsimError
from qsim.io.output import write_timeseries
from qsim.io.resources import bundled_names
from qsim.studies import compare as cmp

VEHICLES = bundled_names("vehicles")


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    """US06 results of every bundled vehicle, saved as Parquet."""
    folder = tmp_path_factory.mktemp("results")
    out = {}
    for v in VEHICLES:
        out[v] = write_timeseries(qsim.simulate(v, "us06"), folder / f"{v}.parquet")
    return out


# ---------------------------------------------------------------- specs


def test_parse_spec():
    assert cmp.parse_spec("compact_bev:udds") == cmp.RunSpec("compact_bev", "udds", None)
    assert cmp.parse_spec("a:b:eco").strategy == "eco"
    for bad in ("compact_bev", "a::b", "a:b:c:d", ":udds"):
        with pytest.raises(OptionError):
            cmp.parse_spec(bad)


def test_strategy_is_refused_when_simulate_takes_none(monkeypatch):
    import qsim.core.simulation

    def without_strategy(vehicle, cycle, *, soc_init=None, trace_miss="flag"):
        raise AssertionError("not reached")

    monkeypatch.setattr(qsim.core.simulation, "simulate", without_strategy)
    assert not cmp.simulate_accepts_strategy()
    with pytest.raises(OptionError, match="no energy-management strategies"):
        cmp.run_options("eco")
    assert "strategy" not in cmp.run_options(None)


def test_strategy_is_passed_through_when_simulate_takes_one(monkeypatch):
    import qsim.core.simulation

    real = qsim.core.simulation.simulate
    seen = {}

    def fake(vehicle, cycle, *, soc_init=None, trace_miss="flag", strategy="default"):
        seen["strategy"] = strategy
        return real(vehicle, cycle, soc_init=soc_init, trace_miss=trace_miss)

    monkeypatch.setattr(qsim.core.simulation, "simulate", fake)
    data = cmp.run_spec(cmp.parse_spec("compact_bev:udds:eco"))
    assert seen["strategy"] == "eco" and data.strategy == "eco"
    assert data.label == "compact_bev:udds:eco"


# ---------------------------------------------------------------- results


def test_saved_result_reads_back_like_the_run(saved):
    run = cmp.run_spec(cmp.parse_spec("compact_bev:us06"))
    back = cmp.load_item(str(saved["compact_bev"]))
    assert back.origin == str(saved["compact_bev"])
    assert back.summary == json.loads(json.dumps(run.summary))
    assert set(back.columns) == set(run.columns)
    assert back.vehicle.sha256 == run.summary["vehicle_sha256"]  # reloaded from vehicle_source


def test_not_a_qsim_parquet_is_refused(tmp_path):
    p = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0, 2.0]}), p)
    with pytest.raises(QsimError, match="not a qsim result"):
        cmp.read_result(p)
    with pytest.raises(QsimError, match="CSV results cannot be read back"):
        cmp.read_result(tmp_path / "run.csv")


# ---------------------------------------------------------------- comparison


def test_rows_and_differences(saved):
    runs = [cmp.load_item(str(saved["compact_bev"])), cmp.load_item("bolt_ev_coastdown:us06"),
            cmp.load_item(str(saved["midsize_conventional"]))]
    c = cmp.compare(runs)
    rows = {r.key: r for r in c.rows}
    s0, s1, s2 = (r.summary for r in runs)
    assert rows["losses_j.aero"].values == (s0["losses_j"]["aero"], s1["losses_j"]["aero"], s2["losses_j"]["aero"])
    assert rows["losses_j.aero"].diffs[1] == pytest.approx(s1["losses_j"]["aero"] - s0["losses_j"]["aero"])
    assert rows["losses_j.aero"].diffs[0] is None
    # a line one powertrain lacks is None there, not zero
    assert rows["losses_j.engine"].values[0] is None and rows["losses_j.engine"].values[2] > 0
    assert rows["losses_j.motor"].values[2] is None
    # group rows are the sums of their lines
    for g, lines in GROUPS.items():
        if f"loss_groups_j.{g}" in rows:
            for i, s in enumerate((s0, s1, s2)):
                v = rows[f"loss_groups_j.{g}"].values[i]
                if v is not None:
                    assert v == pytest.approx(sum(s["losses_j"].get(k, 0.0) for k in lines))
    # fuel figures appear because one run burns fuel
    assert rows["fuel_l_per_100km"].values[2] == pytest.approx(s2["fuel_l_per_100km"])
    # relative differences are not computed against round-off (kinetic line from rest to rest)
    assert rows["losses_j.kinetic"].diffs_pct == (None, None, None)
    json.dumps(c.to_dict(), allow_nan=False)


def test_compare_needs_two():
    with pytest.raises(OptionError):
        cmp.compare([cmp.load_item("compact_bev:udds")])


# ---------------------------------------------------------------- CLI


def test_cli_table_and_json(saved):
    r = invoke("compare", "compact_bev:udds", str(saved["bolt_ev_coastdown"]))
    assert r.exit_code == 0, r.output
    assert "aerodynamic drag" in r.output and "Δ" in r.output
    r = invoke("compare", "compact_bev:udds", "midsize_conventional:udds", "--format", "json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert [run["label"] for run in doc["runs"]] == ["compact_bev:udds", "midsize_conventional:udds"]
    assert doc["reference"] == "compact_bev:udds"
    row = next(x for x in doc["rows"] if x["key"] == "losses_j.rolling")
    assert row["unit"] == "J" and row["diff"][1] == pytest.approx(row["values"][1] - row["values"][0])


def test_cli_errors(tmp_path, saved):
    assert "at least two" in error_line(invoke("compare", "compact_bev:udds"))
    assert "neither a saved result" in error_line(invoke("compare", "compact_bev:udds", "compact_bev"))
    assert "bundled vehicle" in error_line(invoke("compare", "compact_bev:udds", "nosuchcar:udds"))
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0]}), other)
    assert "not a qsim result" in error_line(invoke("compare", str(other), str(saved["compact_bev"])))
    # a strategy for a battery-electric car: refused by this module or by the core, one line either way
    assert "strateg" in error_line(invoke("compare", "compact_bev:udds", "compact_bev:udds:thermostat"))


@pytest.mark.skipif("series_hev" not in VEHICLES or not cmp.simulate_accepts_strategy(),
                    reason="no bundled series hybrid / no strategies in this qsim")
def test_compare_strategies_of_a_hybrid():
    r = invoke("compare", "series_hev:udds:thermostat", "series_hev:udds:power_follower", "--format", "json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert [run["strategy"] for run in doc["runs"]] == ["thermostat", "power_follower"]
    fuel = next(x for x in doc["rows"] if x["key"] == "sources_j.fuel")
    assert all(v > 0 for v in fuel["values"])
