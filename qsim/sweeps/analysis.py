"""Reading a sweep's dataset back: the best variants and simple sensitivities."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.errors import did_you_mean
from qsim.sweeps import salib
from qsim.sweeps.dataset import read_results
from qsim.sweeps.spec import SweepError


def default_objective(df) -> str:
    """``fuel_cs_corrected_l_per_100km`` for hybrids (fuel and a battery), ``electric_wh_per_km``
    for battery-electric variants, else ``fuel_l_per_100km``."""
    import numpy as np

    def some(col: str) -> bool:
        c = df.get(col)
        return c is not None and bool(np.nanmax(np.abs(c.to_numpy(dtype=float)), initial=0.0) > 0)

    if some("fuel_cs_corrected_l_per_100km"):
        return "fuel_cs_corrected_l_per_100km"
    if some("battery_j") and not some("fuel_j"):
        return "electric_wh_per_km"
    return "fuel_l_per_100km"


def analyse(path: str | Path, objective: str | None = None, top: int = 10, maximize: bool = False,
            cycle: str | None = None) -> dict[str, Any]:
    """Best variants by ``objective`` (mean over the cycles) and per-parameter sensitivities.

    Sensitivities, per varied key, from the variants that ran on every cycle:

    * ``spearman``: rank correlation of the key's value with the objective (−1…1);
    * ``effect``: range of the objective's mean over the key's values (numeric keys with more than
      12 values are cut into 5 quantile bins) — "how much this key moves the objective";
    * ``elasticity``: ``b·x̄/ȳ`` of a least-squares fit ``y = b₀ + Σ bₖ·xₖ`` over the numeric keys
      (the relative change of the objective per relative change of the key, near the mean);
    * for a sweep sampled with ``--design saltelli`` or ``morris``: Sobol' or Morris indices
      (:mod:`qsim.sweeps.salib`), which then order the list (``global_sensitivity`` names the index,
      or says why there is none).
    """
    import pandas as pd

    table, manifest = read_results(path)
    df = table.to_pandas()
    keys = list(manifest.get("keys", []))
    n_variants = int(manifest.get("n_variants", df["variant"].nunique()))
    if cycle is not None:
        names = sorted(df["cycle"].unique())
        if cycle not in names:
            hint = did_you_mean(cycle, names)
            raise SweepError(f"no cycle {cycle!r} in the results", file=str(path),
                             fix=(hint + " " if hint else "") + f"cycles: {', '.join(names)}")
        df = df[df["cycle"] == cycle]
    objective = objective or default_objective(df)
    numeric_cols = [c for c in df.columns if c not in ("variant", "cycle", "error", *keys)
                    and pd.api.types.is_numeric_dtype(df[c])]
    if objective not in numeric_cols:
        hint = did_you_mean(objective, numeric_cols)
        raise SweepError(f"unknown objective {objective!r}", file=str(path),
                         fix=hint or f"choose one of {', '.join(numeric_cols[:12])}, …")
    failed = df[df["error"].notna()]
    ok = df[df["error"].isna()]
    cycles = sorted(df["cycle"].unique())
    wide = ok.pivot_table(index="variant", columns="cycle", values=objective, aggfunc="first")
    wide = wide.dropna()  # variants that ran on every cycle
    score = wide.mean(axis=1)
    miss = ok.groupby("variant")["trace_miss_s"].sum()
    params = ok.drop_duplicates("variant").set_index("variant")[keys] if keys else pd.DataFrame(index=score.index)
    order = score.sort_values(ascending=not maximize)
    best = []
    for v in order.index[:top]:
        row = {"variant": int(v), **{k: _py(params.at[v, k]) for k in keys}, objective: float(score[v])}
        if len(cycles) > 1:
            row.update({f"{objective}[{c}]": float(wide.at[v, c]) for c in wide.columns})
        row["trace_miss_s"] = float(miss.get(v, 0.0))
        best.append(row)
    sens = []
    joined = params.loc[score.index].assign(_y=score) if keys else None
    numeric_keys = [k for k in keys if joined is not None and pd.api.types.is_numeric_dtype(joined[k])
                    and not pd.api.types.is_bool_dtype(joined[k])]
    elasticity: dict[str, float] = {}
    if numeric_keys and len(joined) > len(numeric_keys) + 1:
        x = joined[numeric_keys].to_numpy(dtype=float)
        y = joined["_y"].to_numpy(dtype=float)
        a = np.column_stack([np.ones(len(x)), x])
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        ym = float(np.mean(y))
        for k, b, xm in zip(numeric_keys, coef[1:], x.mean(axis=0)):
            elasticity[k] = float(b * xm / ym) if ym != 0 else float("nan")
    for k in keys:
        if joined is None or joined[k].nunique() < 2:
            sens.append({"key": k, "values": int(joined[k].nunique()) if joined is not None else 0,
                         "spearman": None, "effect": 0.0, "elasticity": elasticity.get(k)})
            continue
        col = joined[k]
        if k in numeric_keys and col.nunique() > 12:
            bins = pd.qcut(col.astype(float), 5, duplicates="drop")
            means = joined.groupby(bins, observed=True)["_y"].mean()
        else:
            means = joined.groupby(col)["_y"].mean()
        rho = None
        if k in numeric_keys:
            rho = float(col.astype(float).rank().corr(joined["_y"].rank()))
        sens.append({"key": k, "values": int(col.nunique()), "spearman": rho,
                     "effect": float(means.max() - means.min()), "elasticity": elasticity.get(k)})
    glob = salib.indices(manifest.get("sweep", {}), keys, score) if keys else None
    note = None
    if glob is not None and "note" in glob:
        note = glob["note"]
    elif glob is not None:
        for entry in sens:
            entry.update(glob[entry["key"]])
    rank = "sobol_st" if glob and "note" not in glob and manifest["sweep"].get("sampler") == "saltelli" else (
        "morris_mu_star" if glob and "note" not in glob else "effect")
    sens.sort(key=lambda s: -abs(s[rank]))
    return {"global_sensitivity": note or (rank if rank != "effect" else None),"path": str(path), "objective": objective, "maximize": maximize, "cycles": cycles,
            "n_variants": n_variants, "n_rows": len(df), "n_done": int(df["variant"].nunique()),
            "n_failed": int(failed["variant"].nunique()), "best": best, "sensitivity": sens,
            "errors": failed.drop_duplicates("error")["error"].head(5).tolist()}


def _py(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v
