"""Sobol' and Morris indices from SALib's plans (sweep --design saltelli|morris): analytic cases and a sweep."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from qsim.cli.app import cli
from qsim.sweeps import salib
from qsim.sweeps.spec import SweepError, SweepSpec, parse_set, variant_table


def _score(design, n, f):
    x = salib.plan(design, n, 3, seed=1)
    return pd.Series(f(x), index=range(x.shape[0]))


def test_sobol_indices_of_a_linear_function():
    # y = 2·x0 + x1 (+ 0·x2), x uniform: Var = (4 + 1)/12, so S1 = ST = 0.8, 0.2, 0
    sweep = {"mode": "sample", "sampler": "saltelli", "samples": 1024, "seed": 1}
    got = salib.indices(sweep, ["a", "b", "c"], _score("saltelli", 1024, lambda x: 2 * x[:, 0] + x[:, 1]))
    for key, s in zip("abc", (0.8, 0.2, 0.0), strict=True):
        assert got[key]["sobol_s1"] == pytest.approx(s, abs=0.03) and got[key]["sobol_st"] == pytest.approx(s, abs=0.03)


def test_morris_of_a_linear_function():
    # elementary effects of y = 2·x0 + x1 are 2 and 1 per unit, whatever the point: μ* = 2, 1, 0 and σ = 0
    sweep = {"mode": "sample", "sampler": "morris", "samples": 10, "seed": 1}
    got = salib.indices(sweep, ["a", "b", "c"], _score("morris", 10, lambda x: 2 * x[:, 0] + x[:, 1]))
    assert [got[k]["morris_mu_star"] for k in "abc"] == pytest.approx([2.0, 1.0, 0.0], abs=1e-9)
    assert [got[k]["morris_sigma"] for k in "abc"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_plans_sizes_and_missing_variants():
    params = tuple(parse_set(s) for s in ("a.b=uniform(0,1)", "c.d=normal(5,1)"))
    spec = SweepSpec(vehicle="v", cycles=("udds",), params=params, mode="sample", samples=8, sampler="saltelli")
    assert spec.n_variants() == 8 * (2 + 2) and variant_table(spec)[1].shape == (32, 2)
    spec = SweepSpec(vehicle="v", cycles=("udds",), params=params, mode="sample", samples=5, sampler="morris")
    values, codes = variant_table(spec)
    assert codes.shape == (5 * 3, 2) and np.isfinite(values[1]).all()  # a normal key: finite strata middles
    with pytest.raises(SweepError, match="power of 2"):
        SweepSpec(vehicle="v", cycles=("udds",), params=params, mode="sample", samples=6, sampler="saltelli")
    sweep = {"mode": "sample", "sampler": "saltelli", "samples": 8, "seed": 0}
    partial = _score("saltelli", 8, lambda x: x[:, 0]).drop(index=[3])
    assert "1 of 40 variants have no objective" in salib.indices(sweep, ["a", "b", "c"], partial)["note"]


def test_cli_saltelli_sweep_ranks_mass_above_a_key_without_effect(tmp_path):
    out = tmp_path / "s.parquet"
    # the regeneration cap far above what the motor can do has no effect: its total index is ~0
    res = CliRunner().invoke(cli, ["sweep", "compact_bev", "nycc", "--set", "chassis.mass_kg=uniform(1300,1700)",
                                   "--set", "brakes.regen_max_power_w=uniform(1e6,2e6)", "--sample", "8",
                                   "--design", "saltelli", "-o", str(out), "--workers", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    a = json.loads(CliRunner().invoke(cli, ["sweep", "--summary", str(out), "--format", "json"]).stdout)
    assert a["n_done"] == 32 and a["global_sensitivity"] == "sobol_st"
    sens = {s["key"]: s for s in a["sensitivity"]}
    assert sens["chassis.mass_kg"]["sobol_st"] > 0.9 and abs(sens["brakes.regen_max_power_w"]["sobol_st"]) < 0.01
    res = CliRunner().invoke(cli, ["table", str(out)], env={"COLUMNS": "80"})
    assert res.exit_code == 0 and ("st:" in res.stdout or " st " in res.stdout.replace("│", " ")), res.stdout
