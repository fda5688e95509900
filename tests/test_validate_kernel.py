"""The compiled validation stage (``_validate_kernel``) against its numpy statement.

The reference below is the array expression the stage had before it was compiled: finite
(stamp, gyro, accelerations), in range (a non-finite sample counted as non-finite only),
not frozen (``frozen_samples``-th repetition of the gyro triad bit for bit), and stamped
after every earlier valid sample (running maximum from the last valid stamp). Valid masks,
rejection counts and the frozen state carried between chunks must be equal, chunk by chunk.
"""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fog_drift_compensator.compensator import (
    FROZEN_STATE_SIZE,
    Compensator,
    CompensatorConfig,
    _frozen_kernel,
)


def reference(t, gyro, accel, cfg, t_last, frz):
    finite = np.isfinite(t) & np.all(np.isfinite(gyro), axis=1)
    if accel is not None:
        finite &= np.all(np.isfinite(accel), axis=1)
    in_range = np.all(np.abs(gyro) < cfg.max_rate_radps, axis=1)
    if accel is not None:
        in_range &= np.all(np.abs(accel) < cfg.max_accel_mps2, axis=1)
    in_range |= ~finite
    frozen = np.zeros(t.shape[0], dtype=bool)
    if cfg.frozen_samples > 0 and t.shape[0]:
        frz['run'], frz['have'] = _frozen_kernel(np.ascontiguousarray(gyro),
                                                 finite & in_range, frz['last'], frz['run'],
                                                 frz['have'], cfg.frozen_samples, frozen)
    valid = finite & in_range & ~frozen
    tv = np.where(valid, t, -np.inf)
    run_max = np.maximum.accumulate(np.concatenate([[t_last], tv]))[:-1]
    increasing = tv > run_max
    order_bad = valid & ~increasing
    valid &= increasing
    counts = {k: int(np.count_nonzero(m)) for k, m in (
        ('non_finite', ~finite), ('out_of_range', ~in_range), ('frozen', frozen),
        ('non_increasing_stamp', order_bad))}
    return valid, {k: v for k, v in counts.items() if v}


def adversarial(rng, n):
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    t[rng.random(n) < 0.05] -= 0.5  # stamps going back
    same = np.flatnonzero(rng.random(n - 1) < 0.02) + 1
    t[same] = t[same - 1]  # a stamp repeated exactly
    t[rng.random(n) < 0.01] = np.nan
    gyro = 1e-4 * rng.standard_normal((n, 3))
    gyro[rng.random(n) < 0.02, 1] = np.nan
    gyro[rng.random(n) < 0.01, 2] = np.inf
    gyro[rng.random(n) < 0.02, 0] = 50.0  # beyond max_rate_radps
    for k in rng.integers(0, n - 60, 6):  # stuck runs of several lengths
        gyro[k:k + rng.integers(2, 60)] = gyro[k]
    accel = np.array([0.0, 0.0, 9.81]) + 1e-3 * rng.standard_normal((n, 3))
    accel[rng.random(n) < 0.01, 0] = np.nan
    accel[rng.random(n) < 0.01, 2] = 500.0  # beyond max_accel_mps2
    return t, gyro, accel


@pytest.mark.parametrize('with_accel', [True, False])
@pytest.mark.parametrize('frozen_samples', [0, 1, 25])
def test_compiled_validation_equals_its_numpy_statement(rng, with_accel, frozen_samples):
    cfg = CompensatorConfig(frozen_samples=frozen_samples)
    t, gyro, accel = adversarial(rng, 5000)
    comp = Compensator(cfg)
    frz = {'last': np.zeros(FROZEN_STATE_SIZE), 'run': 0, 'have': False}
    t_last = -np.inf
    expected_counts: dict[str, int] = {}
    seen = 0
    for a, b in ((0, 1), (1, 700), (700, 701), (701, 3100), (3100, 5000)):
        sl = slice(a, b)
        x = comp._as_inputs(t[sl], gyro[sl], accel[sl] if with_accel else None, None, None,
                            None, None)
        got = comp._validate(x)
        want, counts = reference(t[sl], gyro[sl], accel[sl] if with_accel else None, cfg,
                                 t_last, frz)
        assert_array_equal(got, want)
        for k, v in counts.items():
            expected_counts[k] = expected_counts.get(k, 0) + v
        assert comp.rejected == expected_counts
        assert comp._frozen_state.run == frz['run']
        assert comp._frozen_state.have_last == frz['have']
        assert_array_equal(comp._frozen_state.last, frz['last'])
        if np.any(want):  # what _track_time carries to the next chunk
            t_last = float(t[sl][want][-1])
            comp._stream.t_last_s = t_last
        seen += int(np.count_nonzero(want))
    assert 0 < seen < t.shape[0]
    assert set(expected_counts) == ({'non_finite', 'out_of_range', 'non_increasing_stamp'}
                                    | ({'frozen'} if frozen_samples else set()))
