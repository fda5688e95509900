"""Wavelet denoising, seed paper section 3 / eq. (1): batch and streaming twins."""

import numpy as np
import pytest
import pywt
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator.denoise.streaming import StreamingDenoiser
from fog_drift_compensator.denoise.wavelet import (
    denoise,
    estimate_sigma,
    hard_threshold,
    soft_threshold,
    support_radius,
    universal_threshold,
)
from fog_drift_compensator.errors import ConfigError


def test_soft_threshold_matches_eq1_on_known_values():
    x = np.array([-3.0, -1.5, -1.0, -0.2, 0.0, 0.7, 1.0, 1.2, 4.0])
    # eq. (1): delta - mu if delta >= mu; 0 if |delta| < mu; delta + mu if delta <= -mu
    expected = np.array([-2.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 3.0])
    assert_allclose(soft_threshold(x, 1.0), expected, rtol=0, atol=1e-15)


def test_hard_threshold_keeps_or_kills():
    x = np.array([-3.0, -0.5, 0.99, 1.0, 2.5])
    assert_array_equal(hard_threshold(x, 1.0), [-3.0, 0.0, 0.0, 1.0, 2.5])


def test_universal_threshold_value():
    assert universal_threshold(2.0, 1024) == pytest.approx(2.0 * np.sqrt(2 * np.log(1024)))


def test_batch_equals_hand_computed_pywt_pipeline(rng):
    x = np.cumsum(rng.standard_normal(1000)) * 0.01 + rng.standard_normal(1000)
    coeffs = pywt.wavedec(x, 'db4', mode='symmetric', level=3)
    sigma = np.median(np.abs(coeffs[-1])) / 0.6745
    mu = sigma * np.sqrt(2 * np.log(x.size))
    hand = pywt.waverec([coeffs[0]] + [pywt.threshold(c, mu, mode='soft') for c in coeffs[1:]],
                        'db4', mode='symmetric')[:x.size]
    assert_allclose(denoise(x), hand, rtol=0, atol=1e-12)
    # hard mode too
    hand_h = pywt.waverec([coeffs[0]] + [pywt.threshold(c, mu, mode='hard') for c in coeffs[1:]],
                          'db4', mode='symmetric')[:x.size]
    assert_allclose(denoise(x, mode='hard'), hand_h, rtol=0, atol=1e-12)


def test_mad_sigma_estimate_on_white_noise(rng):
    x = rng.standard_normal(200_000) * 3.0
    d1 = pywt.wavedec(x, 'db4', level=1)[-1]
    assert estimate_sigma(d1) == pytest.approx(3.0, rel=0.02)


def test_zero_threshold_reconstructs_input(rng):
    x = rng.standard_normal(777)
    assert_allclose(denoise(x, sigma=0.0), x, rtol=0, atol=1e-12)


def test_denoising_reduces_noise_and_keeps_low_frequencies(rng):
    t = np.arange(4096)
    clean = np.sin(2 * np.pi * t / 2000.0)
    noisy = clean + 0.3 * rng.standard_normal(t.size)
    err = denoise(noisy) - clean
    assert np.std(err) < 0.5 * np.std(noisy - clean)


def test_rows_are_independent_signals(rng):
    x = rng.standard_normal((3, 512))
    both = denoise(x)
    for i in range(3):
        assert_allclose(both[i], denoise(x[i]), rtol=0, atol=1e-12)


@pytest.mark.parametrize('window,hop,lag', [(256, 64, 64), (512, 64, 64), (200, 17, 40)])
def test_streaming_equals_batch_of_each_window_in_its_interior(rng, window, hop, lag):
    n = 5000
    x = (np.cumsum(rng.standard_normal((n, 2)), axis=0) * 0.02
         + rng.standard_normal((n, 2)))
    sd = StreamingDenoiser(window, hop, lag, channels=2)
    # push in random chunk sizes, including single samples
    pos, emitted = 0, []
    while pos < n:
        m = int(rng.integers(1, 300))
        emitted.append(sd.push(x[pos:pos + m]))
        pos += m
    ends = np.concatenate([e[0] for e in emitted])
    idx = np.concatenate([e[1] for e in emitted])
    val = np.concatenate([e[2] for e in emitted])
    assert ends.size > 10
    for k, ii, vv in zip(ends, idx, val, strict=True):
        win = x[k - window + 1:k + 1].T
        ref = denoise(win)
        pos_in = ii - (k - window + 1)
        # emitted positions are interior: >= lag from the right, >= window-lag-hop from the left
        assert pos_in.max() == window - lag - 1 and pos_in.min() == window - lag - hop
        assert_allclose(vv, ref[:, pos_in].T, rtol=0, atol=1e-12)
    # every sample from first_emitted on is emitted exactly once, in order
    flat = idx.reshape(-1)
    assert_array_equal(flat, np.arange(sd.first_emitted, sd.first_emitted + flat.size))
    # lag between arrival and emission is within [D, D + H - 1]
    delay = ends[:, None] - idx
    assert delay.min() == lag and delay.max() == lag + hop - 1


def test_streaming_interior_is_far_from_boundary_effects(rng):
    """With lag >= support radius, the emitted value equals the denoising of a much longer
    signal (no edge) up to the threshold difference: check with a fixed sigma."""
    x = rng.standard_normal(4000)
    sd = StreamingDenoiser(256, 64, 64, sigma=0.5)
    ends, idx, val = sd.push(x)
    ref = denoise(x, sigma=0.5)  # U differs (4000 vs 256): thresholds differ
    sd2 = StreamingDenoiser(256, 64, 64, sigma=0.5 * np.sqrt(np.log(4000) / np.log(256)))
    _, idx2, val2 = sd2.push(x)
    assert_allclose(val2.reshape(-1), ref[idx2.reshape(-1)], rtol=0, atol=1e-9)
    assert idx.shape == idx2.shape


@pytest.mark.parametrize('kwargs,match', [
    (dict(wavelet='nope'), 'wavelet'),
    (dict(level=0), 'decomposition_level'),
    (dict(level=9), 'too deep'),
    (dict(mode='medium'), 'threshold_mode'),
])
def test_bad_batch_arguments_raise_configerror(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        denoise(np.zeros(256), **kwargs)


@pytest.mark.parametrize('kwargs,match', [
    (dict(window=256, hop=64, lag=10), 'window_lag'),
    (dict(window=100, hop=64, lag=64), 'window_size'),
    (dict(window=256, hop=0, lag=64), 'window_hop'),
])
def test_bad_streaming_arguments_raise_configerror(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        StreamingDenoiser(**kwargs)


def test_support_radius_db4_level3():
    # (dec_len - 1) * (2^3 - 1) / 2 = 24.5 -> 25, + 1
    assert support_radius('db4', 3) == 26
    assert issubclass(ConfigError, ValueError)


@pytest.mark.parametrize('wavelet,level,mode,window,hop,lag,channels', [
    ('db4', 3, 'soft', 512, 64, 64, 3),   # the default: the compiled batch path
    ('db4', 3, 'hard', 512, 64, 64, 3),
    ('db2', 2, 'soft', 200, 17, 40, 1),
    ('sym8', 3, 'soft', 700, 33, 120, 2),
    ('haar', 4, 'soft', 300, 1, 40, 3),
])
def test_compiled_windows_equal_pywavelets_bit_for_bit(rng, wavelet, level, mode, window,
                                                       hop, lag, channels):
    """The compiled window denoiser (which computes only the coefficients the emitted samples
    depend on) gives PyWavelets' values exactly, in push (batch) and denoise_window."""
    n = 4000
    x = rng.standard_normal((n, channels)) + np.where(np.arange(n) > n // 2, 4.0, 0.0)[:, None]
    fast = StreamingDenoiser(window, hop, lag, channels=channels, wavelet=wavelet,
                             level=level, mode=mode)
    slow = StreamingDenoiser(window, hop, lag, channels=channels, wavelet=wavelet,
                             level=level, mode=mode)
    slow._kernel_ok = False  # the PyWavelets path
    ends, idx, val = fast.push(x)
    ends2, idx2, val2 = slow.push(x)
    assert fast._kernel_ok is True
    assert val.shape[0] > 10
    assert_array_equal(ends, ends2)
    assert_array_equal(idx, idx2)
    assert_array_equal(val, val2)
    k = int(ends[-1])
    assert_array_equal(fast.denoise_window(x[k - window + 1:k + 1]), val[-1])


def test_select_kth_equals_numpy_partition(rng):
    from fog_drift_compensator.denoise.streaming import _select_kth

    for n in (1, 2, 3, 5, 258, 259):
        for trial in range(40):
            x = np.abs(rng.standard_normal(n))
            if trial % 4 == 1:
                x = np.round(x, 1)  # ties
            elif trial % 4 == 2:
                x = np.round(x)  # few distinct values
            elif trial % 4 == 3:
                x[:] = 0.0  # a constant channel
            for k in range(0, n, max(1, n // 7)):
                buf = x.copy()
                assert _select_kth(buf, n, k) == np.partition(x, k)[k]
                assert np.all(buf[:k] <= buf[k]) and np.all(buf[k + 1:] >= buf[k])
                assert_array_equal(np.sort(buf), np.sort(x))
