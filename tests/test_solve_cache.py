"""The solver's tables shared between solves (``fauna_usd.solve._model._static_tables``)
never change a result: a solve that reuses them equals one that builds them anew."""

from __future__ import annotations

import numpy as np
import pytest
from solve_helpers import anchored_problem, human, random_problem

from fauna_usd.solve import KeyPrior, SolveOptions, solve_frame
from fauna_usd.solve import _model as model_module


def _clear():
    model_module._STATIC_TABLES.clear()
    model_module._HIERARCHY_TABLES.clear()


def _solve(h, q1, t1, seg, loc, target, weights, **kw):
    r = solve_frame(h, q1, t1, seg, loc, target, out_of_plane=True, weights=weights, **kw)
    return r.rotations, r.root_translation, r.residuals, r.weights


@pytest.mark.parametrize("influence", ["chain", "own"])
@pytest.mark.parametrize("refine", [0, 20])
def test_reused_tables_give_the_fresh_result(influence, refine):
    h, base = human(influence)
    rng = np.random.default_rng(7)
    q1, t1, q2, t2 = random_problem(h, rng, base=base)
    seg, loc, _, target = anchored_problem(h, q1, t1, q2, t2, designated="owner")
    target = target + rng.normal(0.0, 0.002, target.shape)
    hidden = np.ones(len(seg))
    hidden[rng.choice(len(seg), len(seg) // 5, replace=False)] = 0.0  # another pull set
    options = SolveOptions(refine_iterations=refine)
    prior = KeyPrior(q1, t1, weight=0.5)
    cases = [
        dict(weights=None),
        dict(weights=hidden),
        dict(weights=hidden, prior=prior),
        dict(weights=None, prior=prior),
    ]
    fresh = []
    for kw in cases:
        _clear()
        fresh.append(_solve(h, q1, t1, seg, loc, target, options=options, **kw))
    _clear()
    for _ in range(2):  # the second round takes every table from the cache
        for kw, want in zip(cases, fresh):
            got = _solve(h, q1, t1, seg, loc, target, options=options, **kw)
            for a, b in zip(got, want):
                assert np.array_equal(a, b)
    assert 1 <= len(model_module._STATIC_TABLES) <= model_module._CACHE_SIZE
    # The two pull sets are two entries.
    assert len(model_module._STATIC_TABLES) == 2


def test_cache_keeps_at_most_its_size_and_the_tables_are_read_only():
    h, base = human("chain")
    rng = np.random.default_rng(3)
    q1, t1, q2, t2 = random_problem(h, rng, base=base)
    seg, loc, _, target = anchored_problem(h, q1, t1, q2, t2, designated="owner")
    _clear()
    for k in range(model_module._CACHE_SIZE + 3):
        w = np.ones(len(seg))
        w[k] = 0.0  # a new pull set each time
        _solve(h, q1, t1, seg, loc, target, w)
    assert len(model_module._STATIC_TABLES) == model_module._CACHE_SIZE
    depth, anc_at = model_module._depth_tables(h)
    with pytest.raises(ValueError):
        depth[0] = 1
    with pytest.raises(ValueError):
        anc_at[0, 0] = 1
