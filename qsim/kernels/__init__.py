"""Compiled solvers (numba, qsim[fast]) and the choice between them and the array passes."""
