"""Count the gymnasium envs one dirl command builds (``gymnasium.make`` calls) and its wall.

    python benchmarks/env_builds.py train TASK --out RUN --quiet

Runs ``dirl ARGS`` in this process with ``gymnasium.make`` counted; prints the count and
the wall time on stderr. docs/benchmarks.md ("Your own world") has the numbers.
"""

from __future__ import annotations

import sys
import time

import gymnasium

calls = 0
_make = gymnasium.make


def _counting(*args, **kwargs):
    global calls
    calls += 1
    return _make(*args, **kwargs)


gymnasium.make = _counting

if __name__ == "__main__":
    from dirl_cli.cli import app

    t = time.perf_counter()
    try:
        app(sys.argv[1:])
    except SystemExit:
        pass
    print(f"gymnasium.make calls: {calls}; wall {time.perf_counter() - t:.1f} s", file=sys.stderr)
