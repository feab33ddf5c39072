"""The package's shape (STYLE.md 15–19): no import circles, powertrains only through the registry,
files small enough to read, every registered powertrain complete. Reads the source with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import qsim
from qsim.io.resources import bundled_names
from qsim.powertrains import registry
from qsim.strategies.names import NAMES as STRATEGY_NAMES

PKG = Path(qsim.__file__).resolve().parent
MAX_LINES = 500


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PKG.rglob("*.py")):
        parts = list(f.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Every qsim module ``name`` imports: top-level, inside functions and under TYPE_CHECKING alike."""
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):  # a package's own __init__ is no use of it
                found.add(t)
    return found


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root, uses in graph.items():
        if root in index:
            continue
        work = [(root, iter(sorted(uses)))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_circle_finder_finds_a_circle():
    # (the check below must be able to fail)
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_in_the_package():
    graph = {name: _imports(name, path) & set(MODULES) for name, path in MODULES.items()}
    assert "qsim.core.chain" in graph and "qsim.powertrains.registry" in graph["qsim.core.chain"]
    assert _circles(graph) == []


def test_every_file_is_under_the_line_limit():
    long = {str(p.relative_to(PKG.parent)): n for p in MODULES.values()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) >= MAX_LINES}
    assert long == {}


def _compares_powertrain_names(tree: ast.AST) -> list[int]:
    """Lines comparing with a powertrain's name (``x == "bev"``, ``x in ("bev", ...)``) or comparing
    anything's ``.powertrain`` or ``["powertrain"]``."""
    names = set(registry.NAMES)

    def is_name(node: ast.AST) -> bool:
        if isinstance(node, ast.Constant):
            return node.value in names
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return any(is_name(e) for e in node.elts)
        return False

    def is_powertrain(node: ast.AST) -> bool:
        return ((isinstance(node, ast.Attribute) and node.attr == "powertrain")
                or (isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant)
                    and node.slice.value == "powertrain"))

    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(is_name(o) or is_powertrain(o) for o in operands):
                lines.append(node.lineno)
        elif isinstance(node, ast.Dict) and any(k is not None and is_name(k) for k in node.keys):
            lines.append(node.lineno)  # a table keyed by powertrain name is a comparison too
    return lines


def test_the_powertrain_name_finder_finds_comparisons():
    src = ('a = v.powertrain == "bev"\nb = "series_hev" in x\nc = s["powertrain"] != y\n'
           'd = {"conventional": 1}\ne = v.kind == "map"\n')
    assert _compares_powertrain_names(ast.parse(src)) == [1, 2, 3, 4]


def test_no_powertrain_name_is_compared_outside_the_registry():
    allowed = {PKG / "powertrains" / "registry.py"}
    found = {str(p.relative_to(PKG.parent)): lines for p in MODULES.values() if p not in allowed
             and (lines := _compares_powertrain_names(ast.parse(p.read_text(encoding="utf-8"))))}
    assert found == {}


@pytest.mark.parametrize("name", registry.NAMES)
def test_every_registered_powertrain_declares_itself(name):
    pt = registry.get(name)
    assert pt.name == name and pt.evaluate is not None
    assert set(pt.requires) <= set(registry.SECTIONS) and set(pt.allows) <= set(registry.SECTIONS)
    assert not set(pt.requires) & set(pt.allows)
    assert set(pt.strategies) <= set(STRATEGY_NAMES)


def test_an_unknown_powertrain_is_answered_with_the_known_names():
    with pytest.raises(qsim.QsimError, match="unknown powertrain 'bevv'; did you mean 'bev'"):
        registry.get("bevv")


@pytest.mark.parametrize("vehicle", bundled_names("vehicles"))
def test_a_run_has_only_the_audit_lines_and_stages_its_powertrain_declares(vehicle):
    import importlib

    from qsim.core.audit import SINKS, SOURCES

    veh = qsim.load_vehicle(vehicle)
    pt = registry.of(veh)
    assert set(pt.audit_lines) <= set(SINKS) | set(SOURCES)
    for stage in pt.stages:
        importlib.import_module(f"qsim.stages.{stage}")
    for cycle in ("udds", "us06"):
        lines = set(qsim.simulate(veh, cycle).flows.power_w)
        assert lines <= set(pt.audit_lines), lines - set(pt.audit_lines)
