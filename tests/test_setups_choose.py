"""Which setups a plan takes (vpdrake.setups.choose), against brute force over every subset's union: the fewest
setups whose pools reach the target, the target met where some subset can and the most any reaches where none
can, and setups prepared only where the decision needs them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vpdrake.setups.choose import Pool, choose_setups

N = 400  # samples


def _case(seed: int, n_setups: int):
    """Random setups: each rests on its own block of samples (not inspectable there); of the rest, each measures
    a random share and reaches (its pool covers) a random part of that."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.5, 1.5, N)
    pools, insp = [], []
    for k in range(n_setups):
        ins = np.ones(N, dtype=bool)
        start = int(rng.integers(0, N - 60))
        ins[start:start + int(rng.integers(20, 120))] = False
        meas = ins & (rng.random(N) < rng.uniform(0.6, 0.98))
        rows = meas & (rng.random(N) < rng.uniform(0.85, 1.0))
        pools.append(Pool(rows, rows.copy(), meas))
        insp.append(ins)
    return w, pools, insp


def _brute(w, pools, coverage):
    """(size, subsets reaching coverage x the limit over all setups, target) or (None, the most-reaching, target)."""
    n = len(pools)
    area = lambda S: w[np.any([pools[i].rows for i in S], axis=0)].sum()  # noqa: E731
    target = coverage * w[np.any([p.measurable for p in pools], axis=0)].sum()
    for size in range(1, n + 1):
        ok = [S for S in itertools.combinations(range(n), size) if area(S) >= target * (1 - 1e-9)]
        if ok:
            return size, ok, target
    best = max((area(S), -len(S), S) for size in range(1, n + 1) for S in itertools.combinations(range(n), size))
    return None, [best[2]], target


@pytest.mark.parametrize("seed", range(40))
def test_the_choice_is_the_fewest_setups_brute_force_finds(seed):
    n_setups = 2 + seed % 3
    coverage = (0.9, 0.95, 0.99)[seed % 3]
    w, pools, insp = _case(seed, n_setups)
    calls = []

    def pool(i):
        calls.append(i)
        return pools[i]

    choice = choose_setups(n_setups, pool, insp, w, coverage)
    assert calls[0] == 0 and len(calls) == len(set(calls))           # setup 1 first, each prepared once
    size, ok, target = _brute(w, pools, coverage)
    area = lambda S: w[np.any([pools[i].rows for i in S], axis=0)].sum()  # noqa: E731
    if size is None:
        assert not choice.met and [S for S, _ in choice.subsets] == ok
        assert choice.target == pytest.approx(target) and choice.subsets[0][1] == pytest.approx(area(ok[0]))
        return
    assert choice.met
    for S, goal in choice.subsets:
        assert len(S) == size and S in ok                               # the fewest setups, reaching the target
        assert goal >= target * (1 - 1e-9) and area(S) >= goal * (1 - 1e-9)
        assert set(S) <= set(choice.prepared)
    # The limit it reports is over the setups it prepared; the others could not have raised the target past goal.
    meas = np.any([pools[i].measurable for i in choice.prepared], axis=0)
    assert choice.limit == pytest.approx(w[meas].sum())
    assert choice.target >= target * (1 - 1e-9)


def test_a_setup_that_cannot_help_is_not_prepared():
    """Setup 1 and its flip measure and reach every sample between them; a third rests on a face so large that
    alone it cannot reach the target: it is never prepared."""
    w = np.ones(N)
    top, bottom = np.arange(N) < 300, np.arange(N) >= 200
    third = np.arange(N) >= 150
    pools = [Pool(top, top, top), Pool(bottom, bottom, bottom), Pool(third, third, third)]
    calls = []
    choice = choose_setups(3, lambda i: calls.append(i) or pools[i], [top, bottom, third], w, 0.95)
    assert calls == [0, 1] and choice.met and [S for S, _ in choice.subsets] == [(0, 1)]
    assert choice.target == pytest.approx(0.95 * N) and choice.limit == pytest.approx(N)


def test_the_target_of_what_the_setups_reach_and_a_fixed_count():
    w, pools, insp = _case(7, 3)
    reach = w[np.any([p.reachable for p in pools], axis=0)].sum()
    choice = choose_setups(3, lambda i: pools[i], insp, w, 0.95, target_of="reachable_union")
    assert choice.target == pytest.approx(0.95 * reach) and choice.met and len(choice.prepared) == 3
    fixed = choose_setups(3, lambda i: pools[i], insp, w, 0.95, target_of="reachable_union", count=2)
    assert [S for S, _ in fixed.subsets] == list(itertools.combinations(range(3), 2))
    for S, goal in fixed.subsets:
        assert goal == pytest.approx(min(0.95 * reach, w[np.any([pools[i].rows for i in S], axis=0)].sum()))


def test_the_bench_table_says_the_target_and_the_prepared_setups():
    from vpdrake.bench.setups import COLUMNS, setup_table

    row = {"part": "p", "one_setup_s": 10.0, "setups_s": 25.0, "error": "", "one_setup_whole_surface": 0.7,
           "setups": 2, "views": 9, "bound": 7.0, "gap": 0.125, "whole_surface": 0.61, "geometric_limit": 0.64,
           "total_s": 50.0, "ratio": 2.5, "prepared": 3, "target": 0.608, "target_met": True, "target_reachable": True}
    failed = {"part": "q", "one_setup_s": 1.0, "setups_s": 2.0, "error": "boom"}
    lines = setup_table([row, {**row, "target_met": False, "target_reachable": False}, failed]).splitlines()
    assert lines[0].count("|") == len(COLUMNS) + 1
    assert "| p | 2 (3) | 9 | >= 7 (12.5%) | 0.610 (0.700) | 0.640 | 0.953 | 0.608 met | 50.0 | 25 | 2.50 |" == lines[2]
    assert "0.608 not reachable" in lines[3] and lines[4].endswith("| failed: boom |")
