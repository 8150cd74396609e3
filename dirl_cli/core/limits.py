"""Upper bounds of the size settings, derived from what one machine can hold.

dirl allocates arrays whose size is a product of settings; each bound keeps one such array
within :data:`ARRAY_BUDGET` (or says why it is a time bound). The numbers, with their
derivation, are in the error message a file exceeding them gets.
"""

from __future__ import annotations

from itertools import pairwise

GIB = 1024**3
ARRAY_BUDGET = 2 * GIB
"""Largest single array a setting may ask for (a quarter of an 8 GiB laptop)."""
STATES_PER_COORD = ARRAY_BUDGET // (8 * 64)
"""Stored float64 states (rollout states, eval trajectories), per observation coordinate,
such that a 64-coordinate observation fits :data:`ARRAY_BUDGET`: 4,194,304."""

MAX_WIDTH = 4096
WIDTH_WHY = "a 4096 x 4096 float64 layer is 128 MiB, and ARS keeps 2 x directions copies"
MAX_LAYERS = 16
MAX_STEPS = 100_000
STEPS_WHY = "an episode's states are kept in memory; 100,000 steps is 100x the longest task"
MAX_DIRECTIONS = 10_000
MAX_ROLLOUTS = 1_000_000
ROLLOUTS_WHY = "rollouts are simulated together; 1,000,000 is 2,000x the default"
MAX_EPISODES = 10**9
EPISODES_WHY = "a time bound: 10^9 episodes take years at 10^5 steps/s"
MAX_BUFFER = 10_000_000
BUFFER_WHY = "10 M transitions of a 25-dim Fetch observation are 2.2 GB of float32"
MAX_BATCH = 1_000_000
MAX_SEED = 2**63 - 1
MAX_PROCESSES = 1024
"""Processes one command starts at once (`--workers`, `--jobs`)."""

SPEC_MAX_CHARS = 128 * 1024
"""Longest specification or predicate text, comments included (the shipped specs are under
200 characters)."""
SPEC_MAX_TOKENS = 50_000
"""Names, numbers and symbols of one specification text: a time bound, lark parses about
25,000 a second; 10,000 nodes of `reach(2, 0) &` are 70,000 characters but 40,000 tokens."""
SPEC_MAX_NODES = 10_000
"""Nodes of one predicate or specification, every alias expanded."""
SPEC_MAX_DEPTH = 100
"""Nesting depth of a predicate or specification, every alias expanded: every pass over the
AST (printing, semantics, graph and reward-machine building) recurses on it."""


def gib(nbytes: float) -> str:
    return f"{nbytes / GIB:.1f} GiB"


def mlp_weights(hidden: tuple[int, ...], io: int = 64) -> int:
    """Weights of an MLP with these hidden widths, assuming ``io`` inputs and outputs (an
    upper estimate for dirl's environments: rooms 2, Fetch 25 observation coordinates)."""
    widths = (io, *hidden, io)
    return sum(a * b + b for a, b in pairwise(widths))
