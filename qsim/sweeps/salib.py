"""Global sensitivity indices of a sampled sweep with SALib (optional: the ``qsim-vehicle[salib]`` extra).

Sobol' and Morris indices need their own sampling plans, so they come from sweeps made for them
(``qsim sweep --sample N --design saltelli|morris``), never from an arbitrary grid:

* ``saltelli``: Saltelli's extension of the Sobol' sequence (SALib ``sample.sobol``, first and total
  order, ``calc_second_order=False``): ``N·(k + 2)`` variants for ``k`` keys, ``N`` a power of 2;
  ``analyze.sobol`` gives each key's first-order index S1 (the share of the objective's variance it
  explains alone) and total index ST (with all its interactions), with 95 % confidence half-widths
  (Saltelli et al. 2010, *Comput. Phys. Commun.* 181).
* ``morris``: ``N`` one-at-a-time trajectories on a 4-level grid (SALib ``sample.morris``):
  ``N·(k + 1)`` variants; ``analyze.morris`` gives μ* (mean absolute elementary effect: how much the
  key moves the objective) and σ (its spread: non-linearity or interactions) (Morris 1991;
  Campolongo et al. 2007).

The plans live on the unit cube of probabilities; each key's values are its distribution's quantiles
(for ``morris`` the middles of 4 equal strata, so a normal distribution gets finite values), and the
elementary effects are per unit of probability. Indices need every variant's objective: a sweep with
failed variants gets none (and says why).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qsim.core.errors import QsimError

FIX = "pip install 'qsim-vehicle[salib]' (SALib) for the saltelli and morris designs"
MORRIS_LEVELS = 4


def _salib(module: str):
    try:
        import importlib

        return importlib.import_module(f"SALib.{module}")
    except ImportError:
        raise QsimError("the saltelli and morris designs need SALib", fix=FIX) from None


def _problem(d: int) -> dict[str, Any]:
    return {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}


def plan(design: str, n: int, d: int, seed: int) -> np.ndarray:
    """The unit-cube points of SALib's plan ``design`` (module docstring), seeded."""
    if design == "saltelli":
        return np.asarray(_salib("sample.sobol").sample(_problem(d), n, calc_second_order=False, seed=seed))
    return np.asarray(_salib("sample.morris").sample(_problem(d), n, num_levels=MORRIS_LEVELS, seed=seed))


def indices(sweep: dict[str, Any], keys: list[str], score_by_variant: Any) -> dict[str, Any] | None:
    """Per key the Sobol' (``sobol_s1``, ``sobol_st`` and their ``_conf``) or Morris (``morris_mu_star``,
    ``morris_sigma``, ``morris_mu_star_conf``) indices of the objective, or ``{"note": …}`` where they
    cannot be computed; None for a sweep of another design."""
    design = sweep.get("sampler")
    if sweep.get("mode") != "sample" or design not in ("saltelli", "morris"):
        return None
    n, seed, d = int(sweep["samples"]), int(sweep.get("seed") or 0), len(keys)
    x = plan(design, n, d, seed)
    y = score_by_variant.reindex(range(x.shape[0])).to_numpy(dtype=float)
    if np.isnan(y).any():
        return {"note": f"{int(np.isnan(y).sum())} of {y.size} variants have no objective (failed or missing): "
                        f"{design} indices need all of them"}
    problem = {"num_vars": d, "names": keys, "bounds": [[0.0, 1.0]] * d}
    import warnings

    with warnings.catch_warnings():  # (SALib's analysers warn on a constant objective; the note says it)
        warnings.simplefilter("ignore")
        if np.ptp(y) == 0:
            return {"note": f"the objective is the same in every variant: no {design} indices"}
        if design == "saltelli":
            si = _salib("analyze.sobol").analyze(problem, y, calc_second_order=False, seed=seed)
            cols = {"sobol_s1": "S1", "sobol_s1_conf": "S1_conf", "sobol_st": "ST", "sobol_st_conf": "ST_conf"}
        else:
            si = _salib("analyze.morris").analyze(problem, x, y, num_levels=MORRIS_LEVELS, seed=seed)
            cols = {"morris_mu_star": "mu_star", "morris_sigma": "sigma", "morris_mu_star_conf": "mu_star_conf"}
    return {k: {c: float(np.asarray(si[s])[j]) for c, s in cols.items()} for j, k in enumerate(keys)}
