"""The generalist against greedy, a uniform spread and random views on one part, same actions and budget.

Coverage is the fraction of the inspectable area the engine measures (robot rendered). Seconds are
planning time with the action set's reachability counted in each: the policy renders only the views
it takes; greedy renders every reachable action (the full visibility matrix) and then selects.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from vpdrake.rl.generalist.planning import PreparedActions, roll_out

RANDOM_DRAWS = 20


def uniform_actions(prepared: PreparedActions, k: int) -> list[int]:
    """k reachable actions whose directions spread evenly (farthest-point order from the topmost one)."""
    idx = np.flatnonzero(prepared.mask)
    if len(idx) == 0:
        return []
    d = prepared.directions[idx]
    chosen = [int(np.argmax(d[:, 2]))]
    dist = np.linalg.norm(d - d[chosen[0]], axis=1)
    while len(chosen) < min(k, len(idx)):
        j = int(np.argmax(dist))
        chosen.append(j)
        dist = np.minimum(dist, np.linalg.norm(d - d[j], axis=1))
    return [int(idx[j]) for j in chosen]


def coverage_of(columns: list[np.ndarray], weights: np.ndarray) -> float:
    """Inspectable-area fraction covered by the union of sample masks."""
    covered = np.zeros(len(weights), dtype=bool)
    for c in columns:
        covered |= c
    return float(weights[covered].sum() / weights.sum())


def evaluate_on_part(policy, prepared: PreparedActions, budgets: list[int], seed: int = 0,
                     lazy: Callable[[], PreparedActions] | None = None) -> dict[int, dict]:
    """Per budget K: {policy, greedy, uniform: {coverage, seconds}, random: {coverage, std}}; one matrix build for all K.

    `lazy` makes a fresh action set with an IK-only mask (planning.prepare_lazy) for each policy rollout, which
    then checks only the actions it picks; without it the policy plans on `prepared` (every action checked).
    """
    from vpdrake.coverage.matrix import build_visibility_matrix
    from vpdrake.planning.greedy import greedy_max_coverage

    s = prepared.engine.samples
    weights = s.areas * s.inspectable
    idx = np.flatnonzero(prepared.mask)
    t0 = time.perf_counter()
    # One process, no cache: the time a plan without the policy needs for this action set.
    M = build_visibility_matrix(prepared.engine, prepared.poses[idx], prepared.joints[idx], workers=1,
                                use_cache=False).matrix
    matrix_s = time.perf_counter() - t0
    dense = M.toarray().astype(bool)
    col = {int(a): dense[:, j] for j, a in enumerate(idx)}
    out = {}
    for budget in budgets:
        own = lazy() if lazy is not None else prepared
        run = roll_out(policy, own, budget)
        if not all(prepared.mask[a] and np.allclose(own.poses[a], prepared.poses[a]) for a in run.actions):
            raise RuntimeError("a lazily checked action differs from the full roll search's")
        t1 = time.perf_counter()
        cover = greedy_max_coverage(M, weights, k=min(budget, M.shape[1]))
        greedy_s = time.perf_counter() - t1
        greedy_views = [int(idx[j]) for j in cover.views]
        t2 = time.perf_counter()
        uni = uniform_actions(prepared, budget)
        uniform_s = time.perf_counter() - t2
        rng = np.random.default_rng(seed)
        draws = [coverage_of([col[int(a)] for a in rng.choice(idx, min(budget, len(idx)), replace=False)], weights)
                 for _ in range(RANDOM_DRAWS)]
        out[budget] = {
            "budget": budget, "actions": int(len(prepared.mask)), "reachable_actions": int(len(idx)),
            "policy": {"coverage": run.coverage, "seconds": own.seconds + run.seconds, "actions": run.actions,
                       "matrix_coverage": coverage_of([col[a] for a in run.actions], weights),
                       "actions_checked": int(own.checked.sum()), "lazy": lazy is not None},
            "greedy": {"coverage": coverage_of([col[a] for a in greedy_views], weights),
                       "seconds": prepared.seconds + matrix_s + greedy_s, "actions": greedy_views,
                       "matrix_seconds": matrix_s},
            "uniform": {"coverage": coverage_of([col[a] for a in uni], weights),
                        "seconds": prepared.seconds + uniform_s, "actions": uni},
            "random": {"coverage": float(np.mean(draws)), "std": float(np.std(draws)), "draws": RANDOM_DRAWS},
            "reachability_seconds": prepared.seconds,
        }
    return out
