"""The wheel carries the bundled data: a non-editable install finds it through importlib.resources.

Builds the wheel, installs it into an empty folder, and runs qsim from there in a subprocess whose
working directory is outside the source tree (so the checkout cannot be imported by accident).
"""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_installed_wheel_finds_bundled_data(tmp_path):
    wheels = tmp_path / "wheels"
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next(wheels.glob("qsim-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    code = (
        "import json, qsim\n"
        "from qsim.io.resources import data_dir, bundled_names\n"
        "r = qsim.simulate(qsim.load_vehicle('compact_bev'), qsim.load_cycle('udds'))\n"
        "print(json.dumps({'file': qsim.__file__, 'cycles': str(data_dir('cycles')),\n"
        "  'n_cycles': len(bundled_names('cycles')), 'n_vehicles': len(bundled_names('vehicles')),\n"
        "  'distance_m': r.summary()['distance_m']}))\n"
    )
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True, capture_output=True,
                         text=True)
    info = json.loads(out.stdout)
    assert info["file"].startswith(str(site)), "qsim was imported from the source tree, not the wheel"
    assert info["cycles"].startswith(str(site)), "bundled cycles not found inside the installed package"
    assert info["n_cycles"] == len(list((ROOT / "cycles").glob("*.csv")))
    assert info["n_vehicles"] == len(list((ROOT / "vehicles").glob("*.toml")))
    # UDDS is 11.99 km (EPA schedule), read from the installed copy
    assert abs(info["distance_m"] - 11990.2) < 1.0
