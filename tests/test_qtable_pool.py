"""The cue pool's merge (thesis-code's sharing): the entry-wise max over tables of zeros, where an
empty entry (NaN, never visited) counts as 0 and stays empty only when both are."""

import math

import numpy as np

from kobot.controller.behaviours.qtable import merge_q_empty_as_zero

NAN = math.nan
# (mine, other, mine after, changed)
CASES = [
    (NAN, NAN, NAN, 0),     # both empty: stays empty
    (NAN, 0.3, 0.3, 1),     # an empty entry takes a positive value
    (NAN, 0.0, 0.0, 1),     # ... and a zero (max(0, 0) written)
    (NAN, -0.4, NAN, 0),    # max(0, -0.4) = 0: the empty (zero) entry stands
    (0.5, NAN, 0.5, 0),     # the other's empty counts as 0
    (-0.5, NAN, 0.0, 1),    # ... so a negative entry rises to 0
    (-0.0, NAN, -0.0, 0),   # -0 is not below 0
    (0.2, 0.7, 0.7, 1),     # neither empty: the larger
    (0.7, 0.2, 0.7, 0),
    (-0.7, -0.2, -0.2, 1),
    (0.4, 0.4, 0.4, 0),
    (-math.inf, NAN, 0.0, 1),
    (NAN, math.inf, math.inf, 1),
]


def test_each_entry_follows_the_pool_rule():
    mine = np.array([[c[0] for c in CASES]])
    other = np.array([[c[1] for c in CASES]])
    changed = merge_q_empty_as_zero(mine, other)
    want = np.array([[c[2] for c in CASES]])
    assert np.array_equal(mine, want, equal_nan=True)
    assert np.array_equal(np.signbit(mine), np.signbit(want))
    assert changed == sum(c[3] for c in CASES)
    assert np.array_equal(other, np.array([[c[1] for c in CASES]]), equal_nan=True)  # untouched


def test_pooling_is_order_free_and_compiled_gives_the_same_bits():
    """share_on_cue folds every table into the first: any order of the members gives the same
    pooled values, and compiled code the same bits as interpreted."""
    import pytest

    numba = pytest.importorskip("numba")
    from kobot.controller.jit import register_pending

    register_pending()
    merge_c = numba.njit(lambda a, b: merge_q_empty_as_zero(a, b))
    rng = np.random.default_rng(4)
    values = np.array([NAN, -0.0, 0.0, -1.5, 2.0, 0.5, -0.2])
    tables = rng.choice(values, (5, 7, 11))
    pooled = []
    for order in ([0, 1, 2, 3, 4], [4, 2, 0, 3, 1]):
        by_engine = []
        for merge in (merge_q_empty_as_zero, merge_c):
            acc = tables[order[0]].copy()
            for k in order[1:]:
                merge(acc, tables[k])
            by_engine.append(acc)
        assert by_engine[0].tobytes() == by_engine[1].tobytes()
        pooled.append(by_engine[0])
    # the same values in any order (a -0 and a 0 may swap: they compare equal)
    assert np.array_equal(pooled[0], pooled[1], equal_nan=True)
