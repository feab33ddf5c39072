"""Compiled solvers (numba, qsim-vehicle[fast]) and the choice between them and the array passes."""
