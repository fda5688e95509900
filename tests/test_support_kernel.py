"""The compiled training-support clamp (``input_support``) equals its numpy statement."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fog_drift_compensator.compensator import Compensator, _support_kernel


@pytest.mark.parametrize('clamp', [True, False])
@pytest.mark.parametrize('case', ['first', 'inside', 'outside', 'no_gate'])
def test_support_kernel_equals_numpy(rng, clamp, case):
    n, m = 3000, 4
    X = np.cumsum(rng.standard_normal((n, m)), axis=0)
    gate = rng.random(n) < 0.3
    if case == 'no_gate':
        gate[:] = False
    lo0 = np.full(m, np.inf)
    hi0 = np.full(m, -np.inf)
    if case == 'inside':
        lo0, hi0 = X.min(axis=0) - 1.0, X.max(axis=0) + 1.0
    elif case in ('outside', 'no_gate'):
        lo0, hi0 = X[:10].min(axis=0), X[:10].max(axis=0)
    lo_k, hi_k = lo0.copy(), hi0.copy()
    Xc_k = np.empty_like(X)
    ch_k = np.zeros(n, dtype=bool)
    assert _support_kernel(X, gate, lo_k, hi_k, clamp, Xc_k, ch_k)
    lo_n, hi_n = lo0.copy(), hi0.copy()
    Xc_n, ch_n = Compensator._support_numpy(X, gate, lo_n, hi_n, clamp)
    assert_array_equal(lo_k, lo_n)
    assert_array_equal(hi_k, hi_n)
    assert_array_equal(ch_k, ch_n)
    if ch_n.any():
        assert_array_equal(Xc_k[ch_k], Xc_n[ch_n])
    if case == 'outside' and clamp:
        assert ch_k.any()  # the walk leaves the initial support: some rows are clipped


def test_support_kernel_refuses_non_finite_inputs(rng):
    X = rng.standard_normal((20, 3))
    X[5, 1] = np.nan
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    assert not _support_kernel(X, np.ones(20, bool), lo, hi, True, np.empty_like(X),
                               np.zeros(20, bool))
