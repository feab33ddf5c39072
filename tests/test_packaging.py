"""The wheel carries the bundled data: a non-editable install finds it through importlib.resources.

Builds the wheel, installs it into an empty folder, and runs qsim from there in a subprocess whose
working directory is outside the source tree (so the checkout cannot be imported by accident).
"""

import json
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_installed_wheel_finds_bundled_data(tmp_path):
    wheels = tmp_path / "wheels"
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next(wheels.glob("qsim_vehicle-*.whl"))  # the distribution name (qsim on the index is another project)
    with zipfile.ZipFile(wheel) as z:
        meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode()
        entry_points = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/entry_points.txt"))).decode()
    assert "\nName: qsim-vehicle\n" in meta
    assert "qsim = qsim.cli.app:main" in entry_points  # the command keeps its name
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


def test_distribution_name_is_used_everywhere():
    """pyproject, ``qsim --version``, the README's install lines and CI snippets name ``qsim-vehicle``."""
    from click.testing import CliRunner

    from qsim._version import DIST_NAME
    from qsim.cli.app import cli

    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["name"] == DIST_NAME == "qsim-vehicle"
    out = CliRunner().invoke(cli, ["--version"]).output
    assert out.strip() == f"qsim {qsim_version()} (distribution qsim-vehicle)"
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text()
        assert "pip install qsim\n" not in text and "pip install qsim " not in text, doc
        assert "'qsim[" not in text and '"qsim[' not in text and "`qsim[" not in text, doc
    readme = (ROOT / "README.md").read_text()
    assert "pip install qsim-vehicle" in readme and f"`{out.strip()}`" in readme  # the README quotes the output


def qsim_version() -> str:
    from qsim._version import __version__

    return __version__
