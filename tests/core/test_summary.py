"""qsim.core.summary: one builder for a single run's totals and a sweep's columns.

A single run's summary is the builder run on Python numbers (``n`` None) and a sweep's columns the
same code on ``(n,)`` arrays; the comparisons here are exact (``==``): a single run's summary equals
its columns with ``n = 1``, not just to round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import qsim
from qsim.core.audit import GROUPS, SINKS, SOURCES
from qsim.core.summary import EXTRA, TOTALS, col, column_names, columns, single
from qsim.io.resources import bundled_names
from qsim.powertrains import registry

VEHICLES = bundled_names("vehicles")


def _columns(r: qsim.Result) -> dict[str, np.ndarray]:
    return columns(r.flows, r.audit, r.vehicle, r.cycle, 1)


@pytest.mark.parametrize("name", VEHICLES)
def test_the_summary_is_the_columns_of_one_variant(name):
    r = qsim.simulate(name, "us06")
    cols, s = _columns(r), r.summary()
    assert sorted(cols) == sorted(column_names()) and all(v.shape == (1,) for v in cols.values())
    for k in TOTALS:
        v = cols[k][0]
        assert (s[k] is None and math.isnan(v)) or s[k] == v, k
    assert s["trace_miss_limit"] == cols["trace_miss_limit"][0]
    e = r.audit.energy_j
    assert s["losses_j"] == {k: float(e[k]) for k in SINKS if k in e}  # only the lines the run has
    assert all(math.isnan(cols[f"loss_{k}_j"][0]) for k in SINKS if k not in e)
    assert list(s["loss_groups_j"]) == list(GROUPS)
    assert s["sources_j"] == {k: float(e[k]) for k in SOURCES if k in e}
    assert type(s["trace_miss_intervals"]) is int and all(type(s[k]) is float for k in ("fuel_j", "traction_j"))


def test_none_where_a_single_run_has_no_value():
    s = qsim.simulate("midsize_conventional", "udds").summary()
    assert s["soc_start"] is None and s["soc_end"] is None
    assert s["trace_miss_worst_time_s"] is None and s["trace_miss_limit"] is None and s["trace_miss_s"] == 0.0


def test_single_maps_nan_to_none_only_for_the_optional_totals():
    r = qsim.simulate("compact_bev", "udds")
    cols = columns(r.flows, r.audit, r.vehicle, r.cycle, None)
    cols["soc_end"] = math.nan
    cols["fuel_j"] = math.nan
    s = single(cols, r.audit)
    assert s["soc_end"] is None and math.isnan(s["fuel_j"])


def test_the_hybrid_columns_are_the_single_runs_cs_corrected_fuel():
    r = qsim.simulate("series_hev", "udds")
    cols, s = _columns(r), r.summary()
    for c in EXTRA:
        assert cols[c][0] == s[c], c
    bev = _columns(qsim.simulate("compact_bev", "udds"))
    assert all(math.isnan(bev[c][0]) for c in EXTRA)
    assert registry.get("bev").columns is None  # (the other powertrains add no columns)


def test_col_broadcasts_a_scalar_and_rejects_a_wrong_length():
    assert col(2.0, 3).tolist() == [2.0, 2.0, 2.0]
    assert col(np.ones((3, 1)), 3).shape == (3,)
    with pytest.raises(ValueError, match="expected 3 values per variant"):
        col(np.ones(2), 3)
