"""Which setups a multi-setup plan takes, before any view is chosen: the subsets of the fewest setups whose pools
can reach the coverage target, preparing (candidates, reachability, visibility: seconds each) only the setups
the decision needs.

Two targets (docs/setups.md):
- "geometric_limit" (`--setups auto`): `coverage` x the share of the whole area the sensor alone could measure
  in some setup (the union of the setups' measurable samples). Setups are prepared one at a time, the one whose
  inspectable samples (those not resting on the table) add most to what the prepared ones reach first; a subset
  with an unprepared setup is bounded above by that setup's inspectable samples, and the limit by the prepared
  setups' measurable samples plus what the unprepared ones could still add. The first subset size at which
  some subset of prepared setups surely reaches the target (the limit's upper bound) is taken, with all its
  prepared subsets that do; a smaller size is ruled out only by bounds or by preparing. Where no subset
  reaches the target, every setup is prepared and the subset reaching the most is taken, `met` False.
- "reachable_union" (`--setups N`, a setups file): `coverage` x what all setups together reach; every setup is
  prepared. With a count, every subset of that size, each aiming at the target or at what it can reach.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable

import numpy as np

RTOL = 1e-9


@dataclass(frozen=True)
class Pool:
    """One setup's prepared figures over the part's samples: what its pool covers and what is measurable."""

    rows: np.ndarray        # bool: samples some view of its pool covers
    reachable: np.ndarray   # bool: the basis's reachable samples
    measurable: np.ndarray  # bool: the basis's measurable samples (the sensor alone)


@dataclass(frozen=True)
class Choice:
    """The candidate subsets (each with the area its cover aims at), the target and whether it is met."""

    subsets: list[tuple[tuple[int, ...], float]]
    target: float           # area (m2): what the target asks
    met: bool               # the subsets reach the target
    prepared: tuple[int, ...]
    limit: float            # area: measurable over the prepared setups
    reach: float            # area: reachable over the prepared setups


def _union(masks: list[np.ndarray], n: int) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    for m in masks:
        out |= m
    return out


def choose_setups(n_setups: int, pool: Callable[[int], Pool], inspectable: list[np.ndarray], weights: np.ndarray,
                  coverage: float, *, target_of: str = "geometric_limit", count: int | None = None) -> Choice:
    """The setups to cover over; `pool(i)` prepares setup i (called at most once each, setup 0 first)."""
    if target_of not in ("geometric_limit", "reachable_union"):
        raise ValueError(f"target_of must be geometric_limit or reachable_union, got {target_of!r}")
    n = len(weights)
    got: dict[int, Pool] = {}

    def have(i: int) -> Pool:
        if i not in got:
            got[i] = pool(i)
        return got[i]

    def done(subsets, target: float, met: bool) -> Choice:
        meas = _union([p.measurable for p in got.values()], n)
        reach = _union([p.reachable for p in got.values()], n)
        return Choice(subsets, target, met, tuple(sorted(got)), float(weights[meas].sum()),
                      float(weights[reach].sum()))

    def area(S: tuple[int, ...]) -> float:
        return float(weights[_union([got[i].rows for i in S], n)].sum())

    have(0)
    if target_of == "reachable_union" or count is not None:
        for i in range(n_setups):
            have(i)
        if target_of == "reachable_union":
            target = coverage * float(weights[_union([p.reachable for p in got.values()], n)].sum())
        else:
            target = coverage * float(weights[_union([p.measurable for p in got.values()], n)].sum())
        for size in ([count] if count is not None else range(1, n_setups + 1)):
            subsets = [(S, area(S)) for S in itertools.combinations(range(n_setups), size)]
            if count is not None:
                return done([(S, min(target, a)) for S, a in subsets], target,
                            any(a >= target * (1 - RTOL) for _, a in subsets))
            ok = [(S, target) for S, a in subsets if a >= target * (1 - RTOL)]
            if ok:
                return done(ok, target, True)
        raise AssertionError("all setups together reach what they reach")

    for size in range(1, n_setups + 1):
        while True:
            meas = _union([p.measurable for p in got.values()], n)
            rest = [j for j in range(n_setups) if j not in got]
            extra = float(weights[~meas & _union([inspectable[j] for j in rest], n)].sum())
            t_lo = coverage * float(weights[meas].sum())
            t_hi = coverage * (float(weights[meas].sum()) + extra)
            sure, maybe = [], []
            for S in itertools.combinations(range(n_setups), size):
                pending = [j for j in S if j not in got]
                up = float(weights[_union([got[i].rows for i in S if i in got] + [inspectable[j] for j in pending],
                                          n)].sum())
                if up < t_lo * (1 - RTOL):
                    continue  # not even with the unprepared setups' every inspectable sample
                (sure if not pending and up >= t_hi * (1 - RTOL) else maybe).append(S)
            if sure:
                return done([(S, t_hi) for S in sure], t_hi, True)
            if not maybe:
                break
            pending = sorted({j for S in maybe for j in S if j not in got}) or rest
            seen = _union([p.rows for p in got.values()], n)
            have(max(pending, key=lambda j: (float(weights[inspectable[j] & ~seen].sum()), -j)))
    # No subset reaches the target: every setup prepared, the subset reaching the most (the fewest setups among
    # equals), aiming at all it reaches.
    for i in range(n_setups):
        have(i)
    target = coverage * float(weights[_union([p.measurable for p in got.values()], n)].sum())
    best = None
    for size in range(1, n_setups + 1):
        for S in itertools.combinations(range(n_setups), size):
            a = area(S)
            if best is None or a > best[1] * (1 + RTOL):
                best = (S, a)
    return done([best], target, False)
