"""Streaming sliding-window twin of :func:`denoise` (batch).

Every ``hop`` samples, once ``window`` samples are available, the last ``window`` samples
are denoised as one batch signal (same wavelet, level, rule and threshold
mu = sigma sqrt(2 ln W) as the batch function), and the ``hop`` samples at window positions
``[W - D - H, W - D)`` are emitted. Each sample is therefore emitted exactly once, taken from
the interior of a window (at least D samples from its right end, ``W - D - H`` from its left
end), and its value equals the batch denoising of that window at that position
(to rounding). The lag between a sample's arrival and its emission is between D and
D + H - 1 samples. The first ``W - D - H`` samples of a stream are never emitted (warm-up).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike

from fog_drift_compensator.denoise.wavelet import denoise, support_radius, validate_wavelet
from fog_drift_compensator.errors import ConfigError


class StreamingDenoiser:
    """Causal sliding-window wavelet denoiser for C channels.

    Parameters
    ----------
    window : int
        Window length W, samples.
    hop : int
        Hop H between denoisings, samples (1 <= H).
    lag : int
        Lag D, samples: distance of the last emitted sample from the window end. Must be at
        least :func:`support_radius` so emitted samples are interior (not boundary-affected).
    channels : int
        Number of independent channels C (e.g. 3 gyro axes).
    wavelet, level, mode, boundary, sigma
        As :func:`fog_drift_compensator.denoise.wavelet.denoise`.
    """

    def __init__(self, window: int = 512, hop: int = 64, lag: int = 64, channels: int = 1,
                 wavelet: str = 'db4', level: int = 3, mode: str = 'soft',
                 boundary: str = 'symmetric', sigma: ArrayLike | None = None) -> None:
        for name, val in (('window_size', window), ('window_hop', hop), ('window_lag', lag)):
            if not isinstance(val, (int, np.integer)) or val < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {val!r}')
        validate_wavelet(wavelet, level, window, mode, boundary)
        radius = support_radius(wavelet, level)
        if lag < radius:
            raise ConfigError(
                f'window_lag must be >= {radius} samples (support of {wavelet} at level {level}) '
                f'so emitted samples are interior, got {lag}'
            )
        if lag + hop + radius > window:
            raise ConfigError(
                f'window_size must be >= window_lag + window_hop + {radius} '
                f'(= {lag + hop + radius}), got {window}'
            )
        self.window = int(window)
        self.hop = int(hop)
        self.lag = int(lag)
        self.channels = int(channels)
        self.wavelet, self.level, self.mode = wavelet, int(level), mode
        self.boundary, self.sigma = boundary, sigma
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        # samples kept for the next window live in _store[:_len] (amortised appends: a push
        # of one sample copies one row, not the whole window)
        self._store = np.zeros((4 * self.window, self.channels))
        self._len = 0
        self.n_seen = 0  # samples pushed so far (global index of the next one)

    @property
    def first_emitted(self) -> int:
        """Global index of the first sample that is ever emitted."""
        return self.window - self.lag - self.hop

    def hop_ends(self, start: int, stop: int) -> np.ndarray:
        """Global indices k in [start, stop) at which a denoising happens."""
        w, h = self.window, self.hop
        first = max(start, w - 1)
        k0 = first + (-(first - (w - 1))) % h
        return np.arange(k0, stop, h, dtype=np.int64)

    def push(self, x: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Append samples ``x`` (N, C) and denoise every window completed by them.

        Returns
        -------
        hop_end : (M,) int64
            Global index k of the sample whose arrival triggered each denoising.
        index : (M, H) int64
            Global indices of the samples emitted at each hop end (k - D - H + 1 .. k - D).
        value : (M, H, C) float64
            Their denoised values.
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.channels)
        n = x.shape[0]
        g0 = self.n_seen
        ends = self.hop_ends(g0, g0 + n)
        w, h, d = self.window, self.hop, self.lag
        if self._len + n > self._store.shape[0]:  # compact: keep the last W - 1 samples
            keep = min(self._len, w - 1)
            cap = max(4 * w, 2 * (keep + n))
            store = np.zeros((cap, self.channels))
            store[:keep] = self._store[self._len - keep:self._len]
            self._store, self._len = store, keep
        self._store[self._len:self._len + n] = x
        self._len += n
        buf_start = g0 + n - self._len  # global index of _store[0]
        cat = self._store[:self._len]
        if ends.size:
            starts = ends - (w - 1) - buf_start  # local index of each window's first sample
            # (C, n_samples) -> sliding windows (C, n_win_all, W); pick the hop ends
            win = sliding_window_view(cat.T, w, axis=1)[:, starts, :]  # (C, M, W)
            den = denoise(win, self.wavelet, self.level, self.mode, self.sigma, self.boundary)
            value = den[:, :, w - d - h:w - d].transpose(1, 2, 0)  # (M, H, C)
            index = (ends[:, None] - d - h + 1) + np.arange(h)[None, :]
        else:
            value = np.zeros((0, h, self.channels))
            index = np.zeros((0, h), dtype=np.int64)
        self.n_seen = g0 + n
        return ends, index, value
