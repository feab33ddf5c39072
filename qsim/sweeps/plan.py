"""How the vehicles of a sweep's variants are built: probe vehicles and composition.

Which variants share one pass is decided from the *built* vehicles, not from the TOML keys: a TOML
key often changes derived quantities (``battery.cells_parallel`` changes the pack mass, hence the
test mass and the driven-axle load; ``motor.peak_power_w`` changes the map's torque scale).

Building a variant's vehicle from its TOML dict costs about as much as evaluating it over a whole
cycle. :func:`make_plan` therefore builds, for a sweep whose keys take few distinct values (a grid),
one *probe* vehicle per distinct value of each key (the reference variant with that one key
changed) and composes each variant's leaves (:mod:`qsim.sweeps.stack`) from the probes: a leaf
changed by one key takes that key's probe value (exact); a numeric leaf changed by several keys is
composed additively, ``leaf = ref + Σ_k (probe_k - ref)`` (exact for sums such as the test mass).
Every variant's TOML dict is still checked against the schema (so invalid combinations are reported
exactly as ``load_vehicle`` would; the checks factorise over the file's sections,
:meth:`Plan.invalid`), and a sample of the variants (1 %, at least 16) is built from the file and
compared with the composed leaves (at most :data:`VERIFY_MAX`); any difference beyond round-off switches the sweep to building
every variant (``mode = "direct"``), which is also used for zipped and sampled sweeps, whose keys
take as many values as there are variants.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import QsimError
from qsim.io.vehicle import Vehicle, copy_tree, load_vehicle, set_dotted, validate_spec
from qsim.sweeps.design import Design
from qsim.sweeps.groups import Group, group_vehicles
from qsim.sweeps.stack import is_number, leaves, same, structure_key, unstackable, with_leaves

#: Relative tolerance of the check that composed leaves equal built ones (round-off only).
COMPOSE_RTOL = 1e-12
#: The most variants a plan builds from the file to verify the composition (1 % of a sweep up to
#: 200 000 variants; a composition error is systematic, a few thousand random variants find it).
VERIFY_MAX = 2000


def close(a: float, b: float, rtol: float = COMPOSE_RTOL) -> bool:
    if a == b:
        return True
    return bool(np.isfinite(a) and np.isfinite(b) and abs(a - b) <= rtol * max(abs(a), abs(b)))


def overrides_raw(raw: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``raw`` with dotted-key overrides set; only the tables along the keys' paths are copied."""
    out = dict(raw)
    for key in overrides:
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                break
            nxt = dict(nxt)
            node[part] = nxt
            node = nxt
    for key, value in overrides.items():
        set_dotted(out, key, copy_tree(value))
    return out


def validate(base: Vehicle, overrides: dict[str, Any]) -> None:
    """Check ``overrides`` against the vehicle schema (raises :class:`VehicleError` like ``load_vehicle``)."""
    try:
        raw = overrides_raw(base.raw, overrides)
        validate_spec(raw, base.source)
    except QsimError as exc:
        raise exc.with_file(base.source) from None


@dataclass
class Plan:
    """How the vehicles of a sweep's variants are built (see the module docstring).

    ``values[k]`` are the distinct values of key ``k``; a variant is a row of ``codes`` (one value
    index per key). In ``"table"`` mode ``probes[k][j]`` holds the leaves that change when key
    ``k`` takes value ``j`` in the reference variant ``ref`` (or the error text of that build).
    """

    base: Vehicle
    keys: tuple[str, ...]
    values: list[list[Any]]
    mode: str  # "table" | "direct"
    reason: str = ""
    ref: tuple[int, ...] = ()
    ref_vehicle: Vehicle | None = None
    ref_leaves: dict[str, Any] = field(default_factory=dict)
    probes: list[dict[int, dict[str, Any] | str]] = field(default_factory=list)
    touched_by: dict[str, tuple[int, ...]] = field(default_factory=dict)  # leaf → keys that change it
    verified: int = 0  # variants built from the file to check the composition
    # per leaf, its value (one key touches it) or its deltas (several keys) by value index of each
    # key: built once (the verification composes one variant at a time)
    _tables: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def overrides(self, code: Sequence[int]) -> dict[str, Any]:
        return {k: self.values[i][int(c)] for i, (k, c) in enumerate(zip(self.keys, code))}

    # ---------------------------------------------------------------- building
    def build(self, codes: NDArray[np.integer]) -> tuple[list[Group], dict[int, str]]:
        """Groups for the variants ``codes`` (rows) and the errors of those that cannot be built,
        both by row position."""
        codes = np.asarray(codes)
        if self.mode == "direct" or not self.keys:
            return self._build_direct(codes, range(len(codes)))
        return self._build_table(codes)

    def _build_direct(self, codes, rows) -> tuple[list[Group], dict[int, str]]:
        built, index, errors = [], [], {}
        for r in rows:
            try:
                built.append(load_vehicle(self.base, self.overrides(codes[r])))
                index.append(r)
            except QsimError as exc:
                errors[r] = exc.message
        return group_vehicles(built, index), errors

    def _build_table(self, codes) -> tuple[list[Group], dict[int, str]]:
        errors = self.invalid(codes)
        direct: list[int] = []
        ok: list[int] = []
        # a variant with a value whose probe failed in the reference context is built from the file
        failed = np.zeros(len(codes), dtype=bool)
        for k, table in enumerate(self.probes):
            bad = [j for j, p in table.items() if isinstance(p, str) and j != self.ref[k]]
            if bad:
                failed |= np.isin(codes[:, k], bad)
        for r in range(len(codes)):
            if r not in errors:
                (direct if failed[r] else ok).append(r)
        groups: list[Group] = []
        if ok:
            groups.extend(self._compose(codes[ok], ok))
        if direct:
            more, errs = self._build_direct(codes, direct)
            groups.extend(more)
            errors.update(errs)
        return groups, errors

    def invalid(self, codes: NDArray[np.integer]) -> dict[int, str]:
        """The schema errors of the variants ``codes`` (by row), exactly as validating each one's TOML
        would give them, with one validation per distinct combination of each *section's* values.

        Validation factorises over the vehicle file's sections: every schema check reads one section,
        except the file-level ones (``schema.VehicleSpec._components``), which couple only the
        sections in :data:`COUPLED_SECTIONS`; those are validated together. A variant is valid if
        the reference variant (which built) with each section group's values of the variant put in is;
        any other variant is validated whole, for its exact error. Keys outside a section
        (``powertrain`` …) are validated per variant.
        """
        groups = section_groups(self.keys)
        if groups is None:
            rows = range(len(codes))
        else:
            bad = np.zeros(len(codes), dtype=bool)
            for cols in groups:
                sub = codes[:, cols]
                combos, where = np.unique(sub, axis=0, return_inverse=True)
                fails = np.zeros(len(combos), dtype=bool)
                for m, combo in enumerate(combos):
                    code = list(self.ref)
                    for c, v in zip(cols, combo):
                        code[c] = int(v)
                    try:
                        validate(self.base, self.overrides(code))
                    except QsimError:
                        fails[m] = True
                bad |= fails[np.ravel(where)]
            rows = np.flatnonzero(bad).tolist()
        errors: dict[int, str] = {}
        for r in rows:
            try:
                validate(self.base, self.overrides(codes[r]))
            except QsimError as exc:
                errors[r] = exc.message
        return errors

    def _leaf_values(self, path: str, codes: NDArray[np.integer]) -> list[Any]:
        """Composed values of one leaf for the variants ``codes``."""
        keys = self.touched_by.get(path, ())
        ref = self.ref_leaves[path]
        if not keys:
            return [ref] * len(codes)
        tables = self._tables.get(path)
        if tables is None:
            tables = self._tables[path] = self._leaf_tables(path, keys, ref)
        if len(keys) == 1:
            table = tables[0]
            return [table[int(c)] for c in codes[:, keys[0]]]
        total = np.full(len(codes), float(ref))
        for k, deltas in zip(keys, tables):
            total += np.array([deltas[int(c)] for c in codes[:, k]])
        return list(total)

    def _leaf_tables(self, path: str, keys: tuple[int, ...], ref: Any) -> list[dict[int, Any]]:
        """For :meth:`_leaf_values`: the leaf's value by value index of its one key, or its change
        from the reference by value index of each of its keys."""
        if len(keys) == 1:
            k = keys[0]
            table = {j: (p.get(path, ref) if isinstance(p, dict) else ref) for j, p in self.probes[k].items()}
            table[self.ref[k]] = ref
            return [table]
        out = []
        for k in keys:
            deltas = {j: float(p.get(path, ref)) - float(ref) for j, p in self.probes[k].items() if isinstance(p, dict)}
            deltas[self.ref[k]] = 0.0
            out.append(deltas)
        return out

    def _compose(self, codes: NDArray[np.integer], index: list[int]) -> list[Group]:
        varying = list(self.touched_by)
        values = {p: self._leaf_values(p, codes) for p in varying}
        declared = unstackable(self.ref_vehicle)
        numeric = [p for p in varying if p not in declared and all(is_number(x) for x in values[p])]
        structural = [p for p in varying if p not in numeric]
        if not structural:  # (every varying leaf stacks: one group, the lists as they are)
            return [Group(template=self.ref_vehicle, index=list(index), leaves={p: list(values[p]) for p in numeric})]
        groups: dict[tuple, Group] = {}
        for r in range(len(codes)):
            lv = {p: values[p][r] for p in structural}
            key = structure_key(lv, structural)
            g = groups.get(key)
            if g is None:
                g = groups[key] = Group(template=with_leaves(self.ref_vehicle, lv) if lv else self.ref_vehicle,
                                        index=[], leaves={p: [] for p in numeric})
            g.index.append(index[r])
            for p in numeric:
                g.leaves[p].append(values[p][r])
        return list(groups.values())

    def composed_leaves(self, code: Sequence[int]) -> dict[str, Any]:
        """The leaves :meth:`build` would give variant ``code`` (for the verification)."""
        codes = np.asarray([code])
        out = dict(self.ref_leaves)
        for p in self.touched_by:
            out[p] = self._leaf_values(p, codes)[0]
        return out


#: Sections of the vehicle file that a file-level schema check reads together
#: (``schema.VehicleSpec._components``: the series hybrid's SOC thresholds lie inside the battery's
#: window; ``chassis.mass_kg`` may be left out for a coast-down ``road_load.test_mass_kg``). Every
#: other check reads one section (``tests/sweeps/test_sweep_variants.py`` keeps this list honest).
COUPLED_SECTIONS = (frozenset({"battery", "control"}), frozenset({"chassis", "road_load"}))


def section_groups(keys: Sequence[str]) -> list[list[int]] | None:
    """Key indices grouped by the vehicle-file section they lie in (coupled sections together), or
    None when a key lies outside every section (a file-level key such as ``powertrain``)."""
    by_section: dict[str, list[int]] = {}
    for i, key in enumerate(keys):
        head, dot, _ = key.partition(".")
        if not dot:
            return None
        section = next((min(c) for c in COUPLED_SECTIONS if head in c), head)
        by_section.setdefault(section, []).append(i)
    return list(by_section.values())


def _diff(ref: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    return {p: v for p, v in other.items() if p not in ref or not same(ref[p], v)}


def make_plan(base: Vehicle, keys: Sequence[str], values: Sequence[Sequence[Any]], codes: NDArray[np.integer] | Design,
              direct: bool = False, seed: int = 0) -> Plan:
    """Decide how the variants ``codes`` of ``base`` are built (see the module docstring)."""
    keys = tuple(keys)
    values = [list(v) for v in values]
    if isinstance(codes, Design):  # (a sweep's design: its variants' codes are made row by row)
        design = codes

        def row(r: int) -> NDArray[np.integer]:
            return design.rows([r])[0]
    else:
        given = np.asarray(codes)

        def row(r: int) -> NDArray[np.integer]:
            return given[r]
    n = len(codes)
    plan = Plan(base=base, keys=keys, values=values, mode="direct")
    if not keys or n == 0:
        plan.reason = "no parameters varied"
        return plan
    if direct:
        plan.reason = "requested"
        return plan
    n_probes = sum(len(v) - 1 for v in values)
    n_check = min(n, max(16, min(n // 100, VERIFY_MAX)))
    if n_probes + n_check > n // 2:
        plan.reason = f"{n_probes} probes and {n_check} checks for {n} variants: building each is cheaper"
        return plan
    # reference: the first variant that builds
    ref = None
    for r in range(min(n, 16)):
        try:
            ref_vehicle = load_vehicle(base, plan.overrides(row(r)))
            ref = tuple(int(c) for c in row(r))
            break
        except QsimError:
            continue
    if ref is None:
        plan.reason = "none of the first variants builds"
        return plan
    plan.ref, plan.ref_vehicle, plan.ref_leaves = ref, ref_vehicle, leaves(ref_vehicle)
    probes: list[dict[int, dict[str, Any] | str]] = []
    touched: dict[str, list[int]] = {}
    for k, key in enumerate(keys):
        table: dict[int, dict[str, Any] | str] = {}
        for j in range(len(values[k])):
            if j == ref[k]:
                continue
            code = list(ref)
            code[k] = j
            try:
                d = _diff(plan.ref_leaves, leaves(load_vehicle(base, plan.overrides(code))))
            except QsimError as exc:
                table[j] = exc.message
                continue
            table[j] = d
            for p in d:
                if k not in touched.setdefault(p, []):
                    touched[p].append(k)
        probes.append(table)
    plan.probes = probes
    plan.touched_by = {p: tuple(ks) for p, ks in touched.items()}
    for p, ks in plan.touched_by.items():
        if p not in plan.ref_leaves:
            plan.mode, plan.reason = "direct", f"leaf {p} appears only in some variants"
            return plan
        numeric = is_number(plan.ref_leaves[p]) and all(
            is_number(t[p]) for k in ks for t in probes[k].values() if isinstance(t, dict) and p in t)
        if len(ks) > 1 and not numeric:
            plan.mode, plan.reason = "direct", f"{p} depends on {', '.join(keys[k] for k in ks)} together"
            return plan
    # verification: the last variant and a seeded sample, built from the file
    rng = np.random.default_rng(seed)
    rows = sorted({n - 1, *rng.choice(n, size=min(n, n_check), replace=False).tolist()})
    for r in rows:
        code = row(r)
        try:
            validate(base, plan.overrides(code))
        except QsimError:
            continue
        if any(isinstance(probes[k].get(int(c)), str) for k, c in enumerate(code) if int(c) != ref[k]):
            continue  # built from the file anyway
        try:
            built = leaves(load_vehicle(base, plan.overrides(code)))
        except QsimError:
            plan.mode, plan.reason = "direct", f"variant {r} fails to build but composes"
            return plan
        composed = plan.composed_leaves(code)
        for p, v in built.items():
            c = composed.get(p)
            ok = close(float(v), float(c)) if is_number(v) and is_number(c) else same(v, c)
            if not ok:
                plan.mode, plan.reason = "direct", f"composed {p} differs from the built one (variant {r})"
                return plan
        plan.verified += 1
    plan.mode = "table"
    plan.reason = f"{n_probes} probes, {plan.verified} variants verified"
    return plan
