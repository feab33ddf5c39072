"""Fuzz test (issue 20): hostile vehicle files, maps, cycles, trips, sweep specs and baselines
through the installed ``qsim``, each judged by :func:`fuzzing.judge` — exit 0 with finite,
physically consistent JSON, or one ``Error:`` line; never a traceback, a hang or a signal.

Hypothesis draws each case's generator seed (the case itself is built by :mod:`fuzzing`, shared
with ``scripts/fuzz.py``, the longer campaign). Bounded to about a minute in all: a few examples
per family, each a subprocess with a 30 s timeout.
"""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

import fuzzing
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

EXAMPLES = {"vehicle": 12, "map": 8, "cycle": 12, "trip": 8, "sweep": 6, "baseline": 8}


@pytest.mark.parametrize("family", list(fuzzing.FAMILIES))
def test_fuzz(family):
    @settings(max_examples=EXAMPLES[family], deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(seed=st.integers(min_value=0, max_value=2 ** 32 - 1))
    def one(seed):
        with tempfile.TemporaryDirectory() as tmp:
            case = fuzzing.FAMILIES[family](random.Random(seed), Path(tmp))
            out = fuzzing.run_case(case)
            assert out.problem is None, (f"{family} seed {seed}: {out.problem}\nqsim {' '.join(case.args)}\n"
                                         f"stderr: {out.stderr[-2000:]}")

    one()


def test_the_judge_catches_what_it_must(tmp_path):
    """The judge itself, on made-up exits (so that a judge that passed everything would fail here)."""
    case = fuzzing.Case("vehicle", [], tmp_path)
    good = '{"balance_residual_j": 1e-12, "throughput_j": 1e6, "soc_end": 0.5, "losses_j": {"motor": 3.0}}'
    assert fuzzing.judge(case, 0, good, "") is None
    assert fuzzing.judge(case, 0, good, "Warning: misses the trace\n") is None
    assert fuzzing.judge(case, 1, "", "Error: x.toml: bad (fix)\n") is None
    assert fuzzing.judge(case, 2, "", "Usage: qsim run [OPTIONS]\nTry 'qsim run -h' for help.\n\nError: No such option\n") is None
    assert fuzzing.judge(case, 1, "", "Traceback (most recent call last):\n  File x\nValueError: y\n").startswith("traceback")
    assert fuzzing.judge(case, -9, "", "").startswith("signal")
    assert fuzzing.judge(case, 1, "", "RuntimeWarning: overflow\nError: x\n").startswith("message")
    assert fuzzing.judge(case, 1, "", "Error: internal error: TypeError: z\n").startswith("internal")
    assert fuzzing.judge(case, 0, good.replace("1e-12", "5.0"), "").startswith("misleading")
    assert fuzzing.judge(case, 0, good.replace("0.5", "-0.14"), "").startswith("misleading")
    assert fuzzing.judge(case, 0, good.replace('"motor": 3.0', '"motor": -5.8e6'), "").startswith("misleading")
    assert fuzzing.judge(case, 0, good.replace("1e6", "null"), "").startswith("misleading")
    assert fuzzing.judge(case, 0, "Infinity", "").startswith("misleading")
    assert fuzzing.judge(case, 0, good, "some stray output\n").startswith("message")
