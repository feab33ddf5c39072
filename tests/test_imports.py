"""What `qsim run` loads (issue 2 §9: pandas takes ~0.5 s and scipy.interpolate ~0.8 s to import, so
the run path must do without them; they load only for a feature that needs them, e.g. Parquet
output). Each case runs the CLI in a fresh interpreter and lists the modules it ended with."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

PROBE = """
import json, sys
from qsim.cli.app import main
sys.argv = ["qsim", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    code = exc.code
else:
    code = 0
print(json.dumps({"code": code, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


def loaded(*args: str) -> set[str]:
    res = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=120,
                         check=False)
    info = json.loads(res.stderr.strip().splitlines()[-1])
    assert info["code"] in (0, None), res.stderr
    return set(info["modules"])


@pytest.mark.parametrize("vehicle", ["compact_bev", "midsize_conventional"])
@pytest.mark.parametrize("fmt", ["table", "json"])
def test_a_run_imports_neither_pandas_nor_scipy(vehicle, fmt):
    mods = loaded("run", vehicle, "udds", "--format", fmt)
    assert "qsim.core.chain" in mods  # (the probe did run the chain)
    assert not {m for m in mods if m.split(".")[0] in ("pandas", "scipy")}


def test_a_battery_electric_run_does_not_load_the_engine_stages():
    mods = loaded("run", "compact_bev", "udds", "--format", "json")
    assert "qsim.battery.rint" in mods
    assert "qsim.powertrains.bev" in mods  # (the registry loaded the vehicle's powertrain, and only it)
    assert not {"qsim.stages.engine", "qsim.stages.clutch", "qsim.powertrains.conventional", "qsim.powertrains.power_net",
                "qsim.powertrains.series_hev", "qsim.stages.genset"} & mods


def test_parquet_output_may_load_pandas_or_pyarrow(tmp_path):
    # the feature that needs a heavy library loads it (so the first tests would notice a run path
    # that reaches the output code by accident)
    out = tmp_path / "ts.parquet"
    mods = loaded("run", "compact_bev", "udds", "--format", "json", "--output", str(out))
    assert out.exists()
    assert "pyarrow" in mods or "pandas" in mods
