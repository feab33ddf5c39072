"""qsim.cli.common: the one JSON policy (NaN/inf -> null), the Error: line and its exit codes, the
strategy names offered by `qsim run --strategy`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import click
import numpy as np
import pytest
from click.testing import CliRunner

from qsim.cli.app import cli
from qsim.cli.common import EXIT_ERROR, EXIT_INTERRUPTED, reports_errors, to_json
from qsim.core.errors import QsimError
from qsim.strategies.registry import NAMES


def test_json_writes_nan_and_inf_as_null_and_numpy_as_python():
    doc = {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": (np.float64("nan"), np.float64(2.5)),
           "d": np.int64(3), "e": np.array([1.0, np.nan]), "f": np.bool_(True), "g": None, "h": "x"}
    text = to_json(doc)
    assert json.loads(text) == {"a": None, "b": [1.0, None, None], "c": [None, 2.5], "d": 3,
                                "e": [1.0, None], "f": True, "g": None, "h": "x"}
    assert "NaN" not in text and "Infinity" not in text


def test_json_of_plain_values_is_json_dumps_indented_by_two():
    doc = {"x": [1, 2.5, "×"], "y": {"z": None, "w": False}}
    assert to_json(doc) == json.dumps(doc, indent=2)


@pytest.mark.parametrize("raised, code, line", [
    (QsimError("no such thing", fix="give another"), EXIT_ERROR, "Error: no such thing (give another)\n"),
    (KeyboardInterrupt(), EXIT_INTERRUPTED, "Error: stopped here\n"),
])
def test_reports_errors_prints_one_line_and_exits(raised, code, line):
    @click.command()
    @reports_errors("stopped here")
    def cmd():
        raise raised

    res = CliRunner().invoke(cmd, [])
    assert (res.exit_code, res.stdout, res.stderr) == (code, "", line)


def test_run_offers_the_registry_strategies():
    res = CliRunner().invoke(cli, ["run", "--help"])
    assert f"--strategy [{'|'.join(NAMES)}]" in res.stdout
    res = CliRunner().invoke(cli, ["run", "series_hev", "udds", "--strategy", "nope"])
    assert res.exit_code == 2 and "is not one of 'thermostat', 'power_follower', 'ecms', 'dp'" in res.stderr


def test_the_strategy_option_does_not_load_the_registry():
    code = "import sys; import qsim.cli.app; print('qsim.strategies.registry' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
