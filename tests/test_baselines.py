"""Baselines and peers: each recovers a constant bias on a static record; causality; gates."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fog_drift_compensator import baselines as B
from fog_drift_compensator.errors import ConfigError

RATE_HZ = 100.0
BIAS = np.array([1.0e-3, -2.0e-3, 5.0e-4])  # rad/s (206, -413, 103 deg/h)
SIGMA = 3.0e-4  # rad/s white noise per sample


@pytest.fixture
def static(rng):
    n = int(120 * RATE_HZ)
    g = BIAS + rng.normal(0.0, SIGMA, (n, 3))
    a = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.005, (n, 3))
    return g, a


@pytest.mark.parametrize('name', [n for n in B.BASELINES if n != 'none'] + list(B.PEERS))
def test_recovers_constant_bias(name, static):
    g, a = static
    fn = {**B.BASELINES, **B.PEERS}[name]
    b = fn(g, RATE_HZ, a)
    assert b.shape == g.shape and np.all(np.isfinite(b))
    # the estimate at the end is within 4 standard errors of the true bias: the averaging
    # length is >= 10 s (SE 1e-5 rad/s) except for the last-window baseline, whose 1 s
    # window has SE = 3e-4 / sqrt(100) = 3e-5 rad/s
    atol = 1.2e-4 if name == 'last_stationary_window' else 6e-5
    assert_allclose(b[-1], BIAS, rtol=0, atol=atol)


def test_none_is_zero(static):
    g, a = static
    assert not np.any(B.no_compensation(g, RATE_HZ, a))


def test_startup_bias_is_mean_of_first_seconds(static):
    g, a = static
    b = B.startup_bias(g, RATE_HZ, a, duration_s=10.0)
    assert_allclose(b[-1], g[:1000].mean(axis=0), rtol=1e-12)
    assert_allclose(b[499], g[:500].mean(axis=0), rtol=1e-12)  # running mean before


def test_estimators_are_causal(static):
    g, a = static
    for name, fn in {**B.BASELINES, **B.PEERS}.items():
        full = fn(g, RATE_HZ, a)
        head = fn(g[:3000], RATE_HZ, a[:3000])
        assert_allclose(full[:3000], head, rtol=0, atol=1e-15, err_msg=name)


def test_imu_tools_gates():
    """Bias only moves in steady state (imu_tools checkState thresholds)."""
    n = 500
    g = np.full((n, 3), 0.05)
    a = np.tile([0.0, 0.0, 9.81], (n, 1))
    b = B.imu_tools_steady_state(g, RATE_HZ, a)
    assert b[0, 0] == 0.0  # the first sample only initialises
    # sample 1 is not steady either: w_prev is still 0 there (update() returned before
    # updateBiases on sample 0), so n - 2 updates b += 0.01 (w - b): b = 0.05 (1 - 0.99^(n-2))
    assert b[1, 0] == 0.0
    assert_allclose(b[-1], 0.05 * (1 - 0.99 ** (n - 2)), rtol=1e-12)
    a_bad = a.copy()
    a_bad[:, 2] = 9.81 + 0.2  # | |a| - g | > 0.1: not steady
    assert not np.any(B.imu_tools_steady_state(g, RATE_HZ, a_bad))
    g_fast = np.full((n, 3), 0.3)  # |w - b| > 0.2 rad/s: not steady
    assert not np.any(B.imu_tools_steady_state(g_fast, RATE_HZ, a))
    g_jump = g.copy()
    g_jump[1::2, 0] += 0.02  # |w(k) - w(k-1)| > 0.01: never steady
    assert not np.any(B.imu_tools_steady_state(g_jump, RATE_HZ, a))
    with pytest.raises(ConfigError):
        B.imu_tools_steady_state(g, RATE_HZ, a, bias_alpha=1.5)


def test_held_through_motion(static, rng):
    """Rest-based estimators keep the last rest estimate during motion."""
    g, a = static
    g = g.copy()
    a = a.copy()
    g[6000:9000] += rng.normal(0.0, 0.3, (3000, 3))  # motion
    a[6000:9000] += rng.normal(0.0, 1.0, (3000, 3))
    for fn in (B.last_stationary_window, B.kalman_random_walk):
        b = fn(g, RATE_HZ, a)
        assert_allclose(b[8999], BIAS, atol=1e-4)


def test_bad_shape():
    with pytest.raises(ConfigError):
        B.startup_bias(np.zeros((10, 2)), RATE_HZ)
