"""The Rint current (:func:`qsim.battery.current.rint_current_a`): one definition in the package, and
hand-computed cases.

A pack of E = 400 V behind R = 0.1 Ω: the terminal power P = E·I − R·I² is delivered at the root
nearest zero of R·I² − E·I + P = 0. The references below are worked out by hand (and checked
to 30 digits with ``decimal``), not with the function under test.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest

import qsim
from qsim.battery.current import rint_current_a
from qsim.battery.rint import quadratic_current_a

E, R = 400.0, 0.1
PACKAGE = Path(qsim.__file__).parent
HOME = "battery/current.py"


def _cancelling(e, r, p):
    """The textbook form (E − √(E² − 4RP)) / 2R, for comparison only."""
    return (e - math.sqrt(e * e - 4.0 * r * p)) / (2.0 * r)


def _is_square(node: ast.AST) -> bool:
    return (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult)
            and ast.dump(node.left) == ast.dump(node.right))


def _has_four(node: ast.AST) -> bool:
    # a literal 4, or a 4P computed beforehand (a name with "four" in it)
    return any((isinstance(n, ast.Constant) and n.value in (4, 4.0)) or (isinstance(n, ast.Name) and "four" in n.id)
               for n in ast.walk(node))


def test_the_rint_current_is_defined_once_in_the_package():
    # the discriminant E·E − (… 4 …) as an expression, and the root's "E ± √" (either form) or an
    # in-place square root (the form array code retyping it in buffers takes), anywhere in qsim:
    # only in qsim/battery/current.py
    discriminants, roots = [], []
    plus_minus_sqrt = re.compile(r"[+-]\s*(np\.|math\.)?sqrt\(|sqrt\(\w+, out=")
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        src = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub) and _is_square(node.left) \
                    and _has_four(node.right):
                discriminants.append(f"{rel}:{node.lineno}")
        roots += [f"{rel}:{i}" for i, line in enumerate(src.splitlines(), 1) if plus_minus_sqrt.search(line)]
    assert len(discriminants) == 1 and discriminants[0].startswith(HOME + ":"), discriminants
    assert len(roots) == 1 and roots[0].startswith(HOME + ":"), roots


def test_ten_kilowatts_from_a_400_volt_pack():
    # E² − 4RP = 160 000 − 4·0.1·10 000 = 156 000 V² (exact in floating point too);
    # √156 000 = 394.968 353 162 ..., I = (400 − 394.968 353 162 99) / 0.2 = 25.158 234 186 850 098 A
    cur, disc = rint_current_a(E, R, 10e3)
    assert disc == 156_000.0
    assert cur == pytest.approx(25.158234186850098256, rel=1e-15)
    assert E * cur - R * cur * cur == pytest.approx(10e3, rel=1e-14)  # the terminal power it delivers
    # charging, P = −10 kW: E² − 4RP = 164 000, I = −20 000 / (400 + 404.969 134 626 33) = −24.845 673 131 658 69 A
    cur, disc = rint_current_a(E, R, -10e3)
    assert disc == 164_000.0
    assert cur == pytest.approx(-24.845673131658693325, rel=1e-15)


def test_a_milliwatt_keeps_every_digit_where_the_textbook_form_loses_half():
    # I = P/E·(1 + RP/E² + 2(RP/E²)² + …), RP/E² = 6.25e-10: I = 2.500 000 001 562 5e-6 A
    # (P/E = 2.5e-6 A itself is 6e-10 off)
    p = 1e-3
    x = R * p / E**2
    exact = p / E * (1.0 + x + 2.0 * x * x)
    cur, disc = rint_current_a(E, R, p)
    assert disc > 0.0
    assert abs(cur - exact) <= 1e-15 * exact
    assert abs(cur - p / E) == pytest.approx(6.25e-10 * p / E, rel=1e-6)
    assert abs(_cancelling(E, R, p) - exact) > 1e-10 * exact  # E − √(E² − 4RP) cancels: ~3e-9 off
    # and at P = 0 exactly zero, of either sign of zero
    assert rint_current_a(E, R, 0.0)[0] == 0.0


def test_beyond_the_maximum_power_no_current_delivers_it():
    # the most the pack can deliver: E²/4R = 160 000 / 0.4 = 400 kW, at I = E/2R = 2000 A
    cur, disc = rint_current_a(E, R, 400e3)
    assert disc == 0.0 and cur == 2000.0
    # 500 kW: E² − 4RP = 160 000 − 200 000 = −40 000 < 0, not deliverable; the raw current is 2P/E
    cur, disc = rint_current_a(E, R, 500e3)
    assert disc == -40_000.0 and cur == 2500.0
    # the battery's convention around it: the current of maximum power, flagged infeasible
    cur, infeasible = quadratic_current_a(np.array([E, E]), np.array([R, R]), np.array([10e3, 500e3]))
    assert infeasible.tolist() == [False, True]
    assert cur[1] == 2000.0 and cur[0] == rint_current_a(E, R, 10e3)[0]


def test_arrays_and_scalars_give_the_same_numbers():
    rng = np.random.default_rng(7)
    e = rng.uniform(10.0, 800.0, (50, 1))
    r = rng.uniform(0.001, 0.5, (50, 1))
    p = np.linspace(-200e3, 200e3, 41)
    cur, disc = rint_current_a(e, r, p)  # broadcast (50, 1) × (41,)
    assert cur.shape == disc.shape == (50, 41)
    for i in (0, 17, 49):
        for j in (0, 20, 33, 40):
            c, d = rint_current_a(float(e[i, 0]), float(r[i, 0]), float(p[j]))
            assert c == cur[i, j] and d == disc[i, j]


def test_the_energy_lines_of_one_interval_by_hand():
    from qsim.battery.current import rint_lines, rint_unserved

    # 400 V behind 0.1 Ω, 25 A for 1 s: 10 kW chemical, 62.5 W I²R, 9 937.5 W at the terminals
    assert rint_lines(400.0, 0.1, 25.0, 1.0, 1.0, False, 0.98) == (10e3, 62.5, 9937.5, 0.0, 10e3, 397.5)
    # charging at 25 A with η_c = 0.98: 2 % of the charge is lost (200 W), 9.8 kW stored
    chem, internal, terminal, coulombic, stored, v = rint_lines(400.0, 0.1, -25.0, 1.0, 0.98, True, 0.98)
    assert (chem, internal, terminal, v) == (-10e3, 62.5, -10062.5, 402.5)
    assert abs(coulombic - 200.0) < 1e-9 and abs(stored + 9800.0) < 1e-9
    assert chem == pytest.approx(stored - coulombic)  # charging: OCV·I = stored − the Coulombic loss
    assert rint_unserved(60e3, 40e3, True) == 20e3 and rint_unserved(60e3, 40e3, False) == 0.0
