"""The small statistics the benchmarks share: a rate of booleans and McNemar's exact test.

Two arms of a comparison are scored by the same rule on the same items (scenes, objects), so
their outcomes are *paired*; what tells them apart are the discordant pairs -- ``n10`` items
only the first arm got right, ``n01`` only the second. McNemar's exact two-sided test asks
whether ``n10`` out of ``n10 + n01`` discordant pairs is a plausible draw of Binomial(n, 1/2)
(McNemar 1947; the exact form of the test for small counts). No discordant pair: p = 1.
"""

from __future__ import annotations

from collections.abc import Iterable


def rate(xs: Iterable) -> float | None:
    """The share of true values in ``xs`` (each taken as a bool); ``None`` for no values (a
    rate of nothing is not 0)."""
    xs = [bool(x) for x in xs]
    return sum(xs) / len(xs) if xs else None


def mcnemar_exact(first: Iterable, second: Iterable) -> dict:
    """McNemar's exact two-sided test of two paired arms: ``first[i]`` and ``second[i]`` are the
    two arms' outcomes (truthy = success) on the same item ``i``.

    Returns ``pairs``, ``both``, ``first_only`` (n10), ``second_only`` (n01), ``neither`` and
    ``p`` (the binomial test of n10 among the n10 + n01 discordant pairs, two-sided)."""
    from scipy.stats import binomtest

    a, b = [bool(x) for x in first], [bool(y) for y in second]
    if len(a) != len(b):
        raise ValueError(f"mcnemar_exact: the arms are paired, so they need as many outcomes "
                         f"(got {len(a)} and {len(b)})")
    n10 = sum(x and not y for x, y in zip(a, b))
    n01 = sum(y and not x for x, y in zip(a, b))
    p = float(binomtest(n10, n10 + n01, 0.5).pvalue) if n10 + n01 else 1.0
    return dict(pairs=len(a), both=sum(x and y for x, y in zip(a, b)), first_only=n10,
                second_only=n01, neither=sum(not x and not y for x, y in zip(a, b)), p=p)
