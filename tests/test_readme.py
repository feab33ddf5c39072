"""The README's example numbers are what the commands print: each quoted figure is parsed out of the
README and compared with a fresh run (to the digits the README gives), so a physics change that moves
them fails here until the README is updated."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import cli

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
NAMES = {"thermostat": "thermostat", "power follower": "power_follower", "ECMS": "ecms", "DP": "dp"}


def _quoted(text: str) -> dict[str, str]:
    return {NAMES[m.group(1)]: m.group(2) for m in re.finditer(r"(thermostat|power follower|ECMS|DP) (\d+\.\d+)", text)}


def _paragraph() -> str:
    start = README.index("UDDS, corrected L/100 km as `qsim run series_hev udds --strategy S` prints them")
    return README[start:README.index("ECMS beats the", start)]


def test_hybrid_strategy_figures_are_what_qsim_run_prints():
    para = _paragraph()
    cli_part, iterated_part = para.split("with the rule strategies' initial SOC iterated")
    quoted = _quoted(cli_part)
    assert set(quoted) == {"thermostat", "power_follower", "ecms", "dp"}
    for strategy, text in quoted.items():
        res = CliRunner().invoke(cli, ["run", "series_hev", "udds", "--strategy", strategy, "--format", "json"])
        assert res.exit_code == 0, res.output
        value = json.loads(res.stdout)["fuel_cs_corrected_l_per_100km"]
        digits = len(text.split(".")[1])
        assert f"{value:.{digits}f}" == text, f"README says {strategy} {text}, qsim run prints {value:.4f}"
    iterated = _quoted(iterated_part)
    assert set(iterated) == {"thermostat", "power_follower"}
    for strategy, text in iterated.items():
        veh = qsim.load_vehicle("series_hev", overrides={"control.strategy": strategy, "control.soc_iteration": True})
        value = qsim.simulate(veh, "udds").summary()["fuel_cs_corrected_l_per_100km"]
        assert f"{value:.2f}" == text, f"README says {strategy} {text} (SOC iterated), the run gives {value:.4f}"


def test_cs_factor_quoted_in_the_readme():
    m = re.search(r"\(`cs_factor`, (\d+\.\d+) here\)", README)
    assert m, "the README no longer quotes the cs_factor"
    s = qsim.simulate("series_hev", "udds").summary()
    assert f"{s['cs_factor']:.2f}" == m.group(1)


@pytest.mark.parametrize("line", ["qsim run compact_bev udds", "qsim cycles",
                                  "qsim estimate compact_bev tsdc_trip_42648", "qsim perf midsize_conventional",
                                  "qsim powernet midsize_conventional_powernet udds"])
def test_readme_example_commands_run(line):
    assert f"{line}" in README
    res = CliRunner().invoke(cli, line.split()[1:])
    assert res.exit_code == 0, res.output
