"""The package version (its own module, so that modules needing it do not import the package)."""

__version__ = "0.1.0"

# The distribution name on the package index (`pip install qsim-vehicle`): `qsim` there is another project
# (a quantum-circuit simulator). The import name and the command stay `qsim`.
DIST_NAME = "qsim-vehicle"
