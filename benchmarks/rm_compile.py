"""CPU time and counted work of reward-machine compilation on sequences of n steps, and the
ratio per doubling of n (about 2 for near-linear, 4 for quadratic).

    python benchmarks/rm_compile.py                      # n = 12 24 48 96, every shape
    python benchmarks/rm_compile.py --tree /tmp/before   # the same with another tree's dirl_cli
    python benchmarks/rm_compile.py --shapes seq --n 12 24 48 96 --repeats 5

CPU seconds are ``time.process_time()`` around ``compile_machine`` alone, the best of
``--repeats`` runs. Work is the compiler's own count (the unit of its ``MAX_WORK`` budget).
The spec parser's nesting limit (100 levels) caps a sequence at 99 steps.
"""

from __future__ import annotations

import argparse
import sys
import time
from importlib.machinery import PathFinder
from pathlib import Path

SHAPES = {
    "seq": lambda n: "; ".join(f"achieve r{i % 3}" for i in range(n)),
    "seq-distinct": lambda n: "; ".join(f"achieve r{i}" for i in range(n)),
    "seq-each-ensuring": lambda n: "; ".join(f"(achieve r{i % 3} ensuring s)" for i in range(n)),
    "seq-ensuring": lambda n: (
        "(" + "; ".join(f"achieve r{i % 3}" for i in range(n)) + ") ensuring s"
    ),
}


class _TreeFinder:
    """Imports ``dirl_cli`` from ``root``, ahead of an editable install's own finder."""

    def __init__(self, root: Path):
        self.root = str(root)

    def find_spec(self, name, path=None, target=None):
        if name == "dirl_cli":
            return PathFinder.find_spec(name, [self.root])
        if name.startswith("dirl_cli."):
            return PathFinder.find_spec(name, path)
        return None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--tree",
        type=Path,
        default=Path(__file__).resolve().parents[1],
        help="folder holding the dirl_cli package to measure (default: this one)",
    )
    ap.add_argument("--shapes", nargs="+", choices=sorted(SHAPES), default=list(SHAPES))
    ap.add_argument("--n", type=int, nargs="+", default=[12, 24, 48, 96])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    sys.meta_path.insert(0, _TreeFinder(args.tree.resolve()))
    from dirl_cli.rm import build
    from dirl_cli.spec import parse_spec

    where = Path(build.__file__).resolve()
    if not where.is_relative_to(args.tree.resolve()):
        sys.exit(f"rm_compile.py: dirl_cli was imported from {where}, not from --tree {args.tree}")
    print(f"tree: {args.tree}  ({where})")
    print("| shape | n | states | work | CPU s | ratio per doubling |")
    print("|---|---|---|---|---|---|")
    for shape in args.shapes:
        prev = None
        for n in args.n:
            machine, work, best = _measure(build, parse_spec(SHAPES[shape](n)), args.repeats)
            ratio = "" if prev is None or prev[0] * 2 != n else f"{best / prev[1]:.1f}"
            print(
                f"| {shape} | {n} | {machine.n_states} | {work:,} | {best:.4f} | {ratio} |",
                flush=True,
            )
            prev = (n, best)


def _measure(build, spec, repeats: int):
    """(machine, counted work, best CPU seconds of ``repeats`` compilations)."""
    budgets = []

    class Counting(build._Budget):
        def __init__(self):
            super().__init__()
            budgets.append(self)

    real, build._Budget = build._Budget, Counting
    try:
        best = float("inf")
        for _ in range(repeats):
            t0 = time.process_time()
            machine = build.compile_machine(spec)
            best = min(best, time.process_time() - t0)
    finally:
        build._Budget = real
    return machine, budgets[-1].work, best


if __name__ == "__main__":
    main()
