"""The memory-lean paths of ``fogdc allan`` give the same numbers as the plain ones."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_array_equal

from fog_drift_compensator.analysis.allan import (
    allan_deviation,
    oadev_phase,
    rate_to_phase_inplace,
)


def test_phase_in_place_bit_identical(rng):
    for n in (3, 31, 1000, 123_457):
        y = 3.0 * rng.standard_normal(n) + 1e-3 * np.cumsum(rng.standard_normal(n)) + 10.0
        ref = np.empty(n + 1)
        ref[0] = 0.0
        np.cumsum(y - y.mean(), out=ref[1:])
        ref /= 400.0
        buf = np.empty(n + 1)
        buf[1:] = y
        assert_array_equal(rate_to_phase_inplace(buf, 400.0), ref)


def test_overwrite_x_same_result(rng):
    y = rng.standard_normal(50_000) + 1e-2 * np.cumsum(rng.standard_normal(50_000))
    ref = allan_deviation(y, 100.0)
    for taus in ('octave', 'decade', 17):
        ref = allan_deviation(y, 100.0, taus)
        x = np.empty(y.shape[0] + 1)
        x[1:] = y
        got = oadev_phase(rate_to_phase_inplace(x, 100.0), 100.0, taus, overwrite_x=True)
        for f in ('tau_s', 'adev', 'ci_low', 'ci_high', 'n', 'm', 'edf', 'alpha'):
            assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    # the caller's phase is only touched when allowed
    x = np.empty(y.shape[0] + 1)
    x[1:] = y
    rate_to_phase_inplace(x, 100.0)
    keep = x.copy()
    oadev_phase(x, 100.0)
    assert_array_equal(x, keep)


def test_two_threads_same_numbers(rng, monkeypatch):
    from fog_drift_compensator.analysis import allan

    y = rng.standard_normal(40_000) + 1e-2 * np.cumsum(rng.standard_normal(40_000))
    ref = allan_deviation(y, 100.0)
    monkeypatch.setattr(allan, 'PARALLEL_MIN_SAMPLES', 1000)
    monkeypatch.setattr(allan.os, 'cpu_count', lambda: 2)
    got = allan_deviation(y, 100.0)
    for f in ('adev', 'ci_low', 'ci_high', 'alpha', 'edf'):
        assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
