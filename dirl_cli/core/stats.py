"""Honest numbers: success probabilities with their sample count and a Wilson interval."""

from __future__ import annotations

import math


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion (exact at 0 and n)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def path_bound(edges: list[tuple[int, int]], confidence: float = 0.95) -> tuple[float, float]:
    """(estimate, bound) of a path's success from its edges' (successes, rollouts) counts.

    The estimate is the product of the edges' point estimates. The bound is the product of
    the edges' Wilson lower limits, each taken at level ``1 - (1 - confidence) / m`` for the
    ``m`` edges: by the union bound all ``m`` intervals hold together with probability at
    least ``confidence``, and then the product of the edges' true success probabilities is
    at least the bound.
    """
    from statistics import NormalDist

    m = max(len(edges), 1)
    z = NormalDist().inv_cdf(1 - (1 - confidence) / (2 * m))
    est, low = 1.0, 1.0
    for s, n in edges:
        est *= s / n if n else 0.0
        low *= wilson_interval(s, n, z)[0]
    return est, low


def bound_words(edges: list[tuple[int, int]], confidence: float = 0.95) -> str:
    """The estimate and the bound of :func:`path_bound`, said as what they are."""
    est, low = path_bound(edges, confidence)
    m = len(edges)
    if m == 1:
        return (
            f"estimated success {est:.3f} (the one edge's estimate); with {confidence:.0%} "
            f"confidence at least {low:.3f} (its Wilson lower limit)"
        )
    return (
        f"estimated success {est:.3f} (product of the {m} edges' estimates); with "
        f"{confidence:.0%} confidence at least {low:.3f} (product of the edges' Wilson lower "
        f"limits at {1 - (1 - confidence) / max(m, 1):.2%} each, union bound over the {m} edges)"
    )
