"""Counting statistics for win / tie / loss rates."""

from __future__ import annotations

import math

Z95 = 1.959963984540054


def binomial_se(successes: int, trials: int) -> float:
    """Standard error of a binomial proportion."""
    if trials == 0:
        return float("nan")
    p = successes / trials
    return math.sqrt(p * (1 - p) / trials)


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default)."""
    if trials == 0:
        return (float("nan"), float("nan"))
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))
