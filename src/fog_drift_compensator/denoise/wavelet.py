"""Wavelet threshold denoising (seed paper section 3, eq. 1).

Procedure, as in the paper: N-level DWT of the noisy signal X of length U (default ``db4``,
N = 3), keep every approximation coefficient, threshold every detail coefficient with the
universal threshold mu = sigma * sqrt(2 ln U), soft (eq. 1) or hard, then invert the DWT.
sigma is the noise standard deviation; when not given it is estimated robustly from the
finest detail coefficients as median(|d_1|) / 0.6745 (Donoho & Johnstone 1994).

Boundary mode: the DWT extends the signal with ``boundary`` (PyWavelets signal extension
mode, default ``'symmetric'``: half-sample mirror). Samples closer to either end than the
filter support at the coarsest level (``support_radius``) are affected by the extension;
the streaming denoiser only emits samples far from both ends of its window.
"""

from __future__ import annotations

import numpy as np
import pywt
from numpy.typing import ArrayLike

from fog_drift_compensator.errors import ConfigError

#: Scale factor of the MAD noise estimate for Gaussian noise: sigma = MAD / 0.6745.
MAD_TO_SIGMA = 0.6744897501960817

THRESHOLD_MODES = ('soft', 'hard')


def soft_threshold(x: ArrayLike, mu: float | np.ndarray) -> np.ndarray:
    """Soft threshold, eq. (1): sign(x) * max(|x| - mu, 0)."""
    x = np.asarray(x, dtype=np.float64)
    # x - clip(x, -mu, mu) == sign(x) max(|x| - mu, 0) exactly in IEEE arithmetic, one pass
    return x - np.clip(x, -mu, mu)


def hard_threshold(x: ArrayLike, mu: float | np.ndarray) -> np.ndarray:
    """Hard threshold: x where |x| >= mu, else 0."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(np.abs(x) >= mu, x, 0.0)


def universal_threshold(sigma: ArrayLike, n: int) -> np.ndarray:
    """Universal threshold mu = sigma * sqrt(2 ln U) of the paper (U = signal length)."""
    if n < 2:
        raise ConfigError(f'signal length U must be >= 2 for the universal threshold, got {n}')
    return np.asarray(sigma, dtype=np.float64) * np.sqrt(2.0 * np.log(n))


def estimate_sigma(finest_detail: ArrayLike, axis: int = -1) -> np.ndarray:
    """Robust noise standard deviation from the finest detail coefficients (MAD / 0.6745)."""
    d = np.asarray(finest_detail, dtype=np.float64)
    return np.median(np.abs(d), axis=axis) / MAD_TO_SIGMA


def validate_wavelet(wavelet: str, level: int, length: int | None = None,
                     mode: str = 'soft', boundary: str = 'symmetric') -> pywt.Wavelet:
    """Check denoising settings; raise ConfigError naming the argument and the allowed range."""
    if not isinstance(wavelet, str) or wavelet not in pywt.wavelist(kind='discrete'):
        raise ConfigError(
            f'wavelet must be a discrete PyWavelets wavelet name (e.g. db4, sym8), got {wavelet!r}'
        )
    if mode not in THRESHOLD_MODES:
        raise ConfigError(f'threshold_mode must be one of {THRESHOLD_MODES}, got {mode!r}')
    if boundary not in pywt.Modes.modes:
        raise ConfigError(f'boundary must be one of {pywt.Modes.modes}, got {boundary!r}')
    wav = pywt.Wavelet(wavelet)
    if not isinstance(level, (int, np.integer)) or level < 1:
        raise ConfigError(f'decomposition_level must be an integer >= 1, got {level!r}')
    if length is not None:
        max_level = pywt.dwt_max_level(int(length), wav.dec_len)
        if level > max_level:
            raise ConfigError(
                f'decomposition_level {level} is too deep for a window of {length} samples with '
                f'{wavelet} (filter length {wav.dec_len}): allowed 1..{max_level}'
            )
    return wav


def support_radius(wavelet: str, level: int) -> int:
    """Half-width in samples of the reconstruction footprint of one coarsest coefficient.

    A sample within this distance of a window edge sees the boundary extension.
    """
    wav = pywt.Wavelet(wavelet)
    return int(np.ceil((wav.dec_len - 1) * (2**level - 1) / 2.0)) + 1


def denoise(x: ArrayLike, wavelet: str = 'db4', level: int = 3, mode: str = 'soft',
            sigma: ArrayLike | None = None, boundary: str = 'symmetric') -> np.ndarray:
    """Wavelet threshold denoising of the paper, section 3, along the last axis.

    Parameters
    ----------
    x : array_like, (..., U)
        Noisy signal(s); leading axes are independent signals (e.g. windows x axes).
    wavelet : str
        Discrete wavelet (paper: ``db4``).
    level : int
        Decomposition depth N (paper: 3).
    mode : {'soft', 'hard'}
        Thresholding rule; soft is eq. (1).
    sigma : float or array_like (...,), optional
        Noise standard deviation; estimated per signal by MAD of the finest details if None.
    boundary : str
        PyWavelets signal extension mode.

    Returns
    -------
    ndarray, same shape as ``x``: the denoised estimate.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[-1]
    validate_wavelet(wavelet, level, n, mode, boundary)
    coeffs = pywt.wavedec(x, wavelet, mode=boundary, level=level, axis=-1)
    if sigma is None:
        sig = estimate_sigma(coeffs[-1], axis=-1)
    else:
        sig = np.broadcast_to(np.asarray(sigma, dtype=np.float64), x.shape[:-1])
    mu = universal_threshold(sig, n)[..., None]  # mu = sigma sqrt(2 ln U)
    rule = soft_threshold if mode == 'soft' else hard_threshold
    # keep all approximation coefficients v_R, threshold every detail delta_z (eq. 1)
    out = [coeffs[0]] + [rule(d, mu) for d in coeffs[1:]]
    rec = pywt.waverec(out, wavelet, mode=boundary, axis=-1)
    return rec[..., :n]
