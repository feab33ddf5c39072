"""The longer fuzz campaign of issue 20: hostile inputs through the installed ``qsim`` for N minutes.

    python scripts/fuzz.py --minutes 10            # every family in turn, seeds 0, 1, 2, …
    python scripts/fuzz.py --minutes 2 --family cycle --seed 1000

The cases and the judge are the suite's (``tests/fuzzing.py``); each case runs in a subprocess with
a 30 s timeout. Prints the counts per input family (cases, ok, error lines, tracebacks, hangs,
signals, misleading successes, other message faults) and every failing case with its seed and
command line, and exits 1 if any failed.
"""

from __future__ import annotations

import argparse
import collections
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import fuzzing

KINDS = ("traceback", "hang", "signal", "misleading", "internal", "message")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--family", choices=list(fuzzing.FAMILIES), action="append")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    args = ap.parse_args(argv)
    families = args.family or list(fuzzing.FAMILIES)
    end = time.monotonic() + 60.0 * args.minutes
    counts: dict[str, collections.Counter] = {f: collections.Counter() for f in families}
    failures = []
    seed = args.seed
    while time.monotonic() < end:
        for family in families:
            if time.monotonic() >= end:
                break
            with tempfile.TemporaryDirectory() as tmp:
                case = fuzzing.FAMILIES[family](random.Random(seed), Path(tmp))
                out = fuzzing.run_case(case)
            c = counts[family]
            c["cases"] += 1
            c[out.kind] += 1
            if out.kind == "ok":
                c["exit 0" if out.returncode == 0 else "error line" if out.returncode in (1, 2) else "exit 3/4"] += 1
            else:
                failures.append((family, seed, out.problem, " ".join(case.args)))
        seed += 1
    cols = ["cases", "exit 0", "error line", "exit 3/4", *KINDS]
    print(f"{'family':<10}" + "".join(f"{c:>12}" for c in cols))
    for f in families:
        print(f"{f:<10}" + "".join(f"{counts[f][c]:>12}" for c in cols))
    total = sum((counts[f] for f in families), collections.Counter())
    print(f"{'all':<10}" + "".join(f"{total[c]:>12}" for c in cols))
    print(f"seeds {args.seed} … {seed - 1}, {args.minutes:g} min")
    for family, s, problem, cmd in failures:
        print(f"FAIL {family} seed {s}: {problem}\n     qsim {cmd[:300]}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
