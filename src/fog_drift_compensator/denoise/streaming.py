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
import pywt
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike

from fog_drift_compensator.denoise.wavelet import (
    MAD_TO_SIGMA,
    estimate_sigma,
    hard_threshold,
    soft_threshold,
    support_radius,
    universal_threshold,
    validate_wavelet,
)
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.jit import njit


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
        self._wavelet = validate_wavelet(wavelet, level, window, mode, boundary)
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
        self._kernel_ok: bool | None = None  # compiled denoise_window usable (checked once)
        self._kernel_args: tuple = ()
        self.reset()

    def _denoise(self, x: np.ndarray) -> np.ndarray:
        """:func:`~fog_drift_compensator.denoise.wavelet.denoise` of windows x (..., W) with
        the settings checked once in ``__init__`` (the same calls and arithmetic, without the
        per-call check of the wavelet name, which costs more than a 3-channel window)."""
        n = x.shape[-1]
        wav, boundary = self._wavelet, self.boundary
        coeffs = pywt.wavedec(x, wav, mode=boundary, level=self.level, axis=-1)
        if self.sigma is None:
            sig = estimate_sigma(coeffs[-1], axis=-1)
        else:
            sig = np.broadcast_to(np.asarray(self.sigma, dtype=np.float64), x.shape[:-1])
        mu = universal_threshold(sig, n)[..., None]  # mu = sigma sqrt(2 ln U)
        rule = soft_threshold if self.mode == 'soft' else hard_threshold
        out = [coeffs[0]] + [rule(d, mu) for d in coeffs[1:]]
        rec = pywt.waverec(out, wav, mode=boundary, axis=-1)
        return rec[..., :n]

    def denoise_window(self, window: np.ndarray) -> np.ndarray:
        """The H samples a hop end emits from its window ``window`` (W, C) (the last W
        samples, ending at the hop end): (H, C), the same values as :meth:`push`. For a
        caller that keeps the samples itself (the compensator's one-sample path).

        Compiled (:func:`_denoise_window_kernel`, a few microseconds instead of PyWavelets'
        per-call overhead) where it applies: boundary 'symmetric', sigma estimated, every
        level at least as long as the filter; checked bit for bit against the PyWavelets
        path on a random window on first use (else that path is used)."""
        w, h, d = self.window, self.hop, self.lag
        if self._kernel_ok is None:
            self._kernel_ok = self._check_kernel()
        if self._kernel_ok:
            out = np.empty((h, self.channels))
            _denoise_window_kernel(np.ascontiguousarray(window, dtype=np.float64), w - d - h,
                                   out, *self._kernel_args)
            return out
        den = self._denoise(np.ascontiguousarray(window.T)[:, None, :])  # (C, 1, W)
        return den[:, 0, w - d - h:w - d].T

    def _check_kernel(self) -> bool:
        """Whether the compiled window denoiser applies and equals the PyWavelets path
        bit for bit (on a random window: white noise plus a step, so that details are kept
        and thresholded)."""
        wav = self._wavelet
        F = wav.dec_len
        n, lens_ok = self.window, True
        for _ in range(self.level):
            lens_ok &= n >= F
            n = (n + F - 1) // 2
        if not (self.boundary == 'symmetric' and self.sigma is None and lens_ok
                and F % 2 == 0 and wav.rec_len == F):
            return False
        self._kernel_args = (np.array(wav.dec_lo), np.array(wav.dec_hi), np.array(wav.rec_lo),
                             np.array(wav.rec_hi), self.level, self.mode == 'soft',
                             float(np.sqrt(2.0 * np.log(self.window))), MAD_TO_SIGMA)
        rng = np.random.default_rng(12345)
        win = rng.standard_normal((self.window, self.channels))
        win[self.window // 2:] += 5.0
        w, h, d = self.window, self.hop, self.lag
        out = np.empty((h, self.channels))
        _denoise_window_kernel(win, w - d - h, out, *self._kernel_args)
        ref = self._denoise(np.ascontiguousarray(win.T)[:, None, :])[:, 0, w - d - h:w - d].T
        return bool(np.array_equal(out, ref))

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
        """Append samples ``x`` (N, C) and denoise every window completed by them (with the
        compiled :func:`_denoise_windows_kernel` where :meth:`denoise_window` uses it, checked
        bit for bit against PyWavelets; else with PyWavelets on all windows at once).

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
        if self._kernel_ok is None and ends.size:
            self._kernel_ok = self._check_kernel()
        if ends.size and self._kernel_ok:
            starts = ends - (w - 1) - buf_start
            value = np.empty((ends.size, h, self.channels))
            _denoise_windows_kernel(cat, starts, w, w - d - h, value, *self._kernel_args)
            index = (ends[:, None] - d - h + 1) + np.arange(h)[None, :]
        elif ends.size:
            starts = ends - (w - 1) - buf_start  # local index of each window's first sample
            # (C, n_samples) -> sliding windows (C, n_win_all, W); pick the hop ends
            win = sliding_window_view(cat.T, w, axis=1)[:, starts, :]  # (C, M, W)
            den = self._denoise(win)
            value = den[:, :, w - d - h:w - d].transpose(1, 2, 0)  # (M, H, C)
            index = (ends[:, None] - d - h + 1) + np.arange(h)[None, :]
        else:
            value = np.zeros((0, h, self.channels))
            index = np.zeros((0, h), dtype=np.int64)
        self.n_seen = g0 + n
        return ends, index, value


# --------------------------------------------------------------------------- compiled window

@njit(cache=True)
def _dwt_step3(x, lo, hi, ca, cd, o0, o1, do_lo):
    """:func:`_dwt_step` for C = 3 with scalar accumulators (the same sums in the same
    order)."""
    N = x.shape[0]
    F = lo.shape[0]
    for o in range(o0, o1):
        i = 2 * o + 1
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        if i < N:
            for p in range(F):
                q = i - p
                r = q if q >= 0 else -1 - q
                fl = lo[p]
                fh = hi[p]
                v0 = x[r, 0]
                v1 = x[r, 1]
                v2 = x[r, 2]
                if do_lo:
                    a0 += fl * v0
                    a1 += fl * v1
                    a2 += fl * v2
                d0 += fh * v0
                d1 += fh * v1
                d2 += fh * v2
        else:
            for p in range(i - N, -1, -1):
                r = 2 * N - 1 - (i - p)
                fl = lo[p]
                fh = hi[p]
                v0 = x[r, 0]
                v1 = x[r, 1]
                v2 = x[r, 2]
                if do_lo:
                    a0 += fl * v0
                    a1 += fl * v1
                    a2 += fl * v2
                d0 += fh * v0
                d1 += fh * v1
                d2 += fh * v2
            for p in range(i - N + 1, F):
                r = i - p
                fl = lo[p]
                fh = hi[p]
                v0 = x[r, 0]
                v1 = x[r, 1]
                v2 = x[r, 2]
                if do_lo:
                    a0 += fl * v0
                    a1 += fl * v1
                    a2 += fl * v2
                d0 += fh * v0
                d1 += fh * v1
                d2 += fh * v2
        if do_lo:
            ca[o, 0] = a0
            ca[o, 1] = a1
            ca[o, 2] = a2
        cd[o, 0] = d0
        cd[o, 1] = d1
        cd[o, 2] = d2


@njit(cache=True)
def _idwt_step3(ca, cd, lo, hi, out, i0, i1):
    """:func:`_idwt_step` for C = 3 with scalar accumulators (the same sums in the same
    order)."""
    F2 = lo.shape[0] // 2
    for i in range(i0, i1):
        o = 2 * (i - F2 + 1)
        ae0 = 0.0
        ae1 = 0.0
        ae2 = 0.0
        ao0 = 0.0
        ao1 = 0.0
        ao2 = 0.0
        de0 = 0.0
        de1 = 0.0
        de2 = 0.0
        do0 = 0.0
        do1 = 0.0
        do2 = 0.0
        for j in range(F2):
            le = lo[2 * j]
            lo_ = lo[2 * j + 1]
            he = hi[2 * j]
            ho = hi[2 * j + 1]
            r = i - j
            va0 = ca[r, 0]
            va1 = ca[r, 1]
            va2 = ca[r, 2]
            vd0 = cd[r, 0]
            vd1 = cd[r, 1]
            vd2 = cd[r, 2]
            ae0 += le * va0
            ae1 += le * va1
            ae2 += le * va2
            ao0 += lo_ * va0
            ao1 += lo_ * va1
            ao2 += lo_ * va2
            de0 += he * vd0
            de1 += he * vd1
            de2 += he * vd2
            do0 += ho * vd0
            do1 += ho * vd1
            do2 += ho * vd2
        e = 0.0
        e += ae0
        e += de0
        out[o, 0] = e
        e = 0.0
        e += ae1
        e += de1
        out[o, 1] = e
        e = 0.0
        e += ae2
        e += de2
        out[o, 2] = e
        e = 0.0
        e += ao0
        e += do0
        out[o + 1, 0] = e
        e = 0.0
        e += ao1
        e += do1
        out[o + 1, 1] = e
        e = 0.0
        e += ao2
        e += do2
        out[o + 1, 2] = e


@njit(cache=True)
def _dwt_step(x, lo, hi, ca, cd, o0, o1, do_lo):
    """One DWT level of the C channels of x (N, C) with half-sample symmetric extension
    (PyWavelets mode 'symmetric'): c[o] = sum_p f[p] x~[2 o + 1 - p] for o in [o0, o1)
    (all: o < (N + F - 1) // 2), x~ the extended signal; ca, cd (M, C), ca only if
    ``do_lo``. Each channel's products are summed in PyWavelets' order, so that every
    coefficient is bit-identical to ``pywt.dwt``'s: taps ascending, except where the
    filter overhangs the right end (taps on the extension first, from the one nearest the
    signal outwards, then the others ascending); the channels run side by side
    (independent sums). Needs N >= F."""
    N, C = x.shape
    F = lo.shape[0]
    if C == 3:  # the gyro triad: the six sums in registers
        _dwt_step3(x, lo, hi, ca, cd, o0, o1, do_lo)
        return
    for o in range(o0, o1):
        i = 2 * o + 1
        for c in range(C):
            ca[o, c] = 0.0
            cd[o, c] = 0.0
        if i < N:
            for p in range(F):
                q = i - p
                r = q if q >= 0 else -1 - q
                for c in range(C):
                    v = x[r, c]
                    ca[o, c] += lo[p] * v
                    cd[o, c] += hi[p] * v
        else:
            for p in range(i - N, -1, -1):
                r = 2 * N - 1 - (i - p)
                for c in range(C):
                    v = x[r, c]
                    ca[o, c] += lo[p] * v
                    cd[o, c] += hi[p] * v
            for p in range(i - N + 1, F):
                r = i - p
                for c in range(C):
                    v = x[r, c]
                    ca[o, c] += lo[p] * v
                    cd[o, c] += hi[p] * v


@njit(cache=True)
def _idwt_step(ca, cd, lo, hi, out, acc, i0, i1):
    """One inverse level of C channels (the 'valid' upsampling convolution of PyWavelets'
    idwt): per channel the approximation's even and odd sums added to a zero output, then
    the detail's, in PyWavelets' order; ca, cd (N, C), out (2 N - F + 2, C), acc (4, C)
    scratch. Only the outputs 2 (i - F/2 + 1) and the next, i in [i0, i1) (all:
    [F/2 - 1, N)), are computed."""
    N, C = ca.shape
    F2 = lo.shape[0] // 2
    if C == 3:  # the gyro triad: the twelve sums in registers
        _idwt_step3(ca, cd, lo, hi, out, i0, i1)
        return
    for i in range(i0, i1):
        o = 2 * (i - F2 + 1)
        for c in range(C):
            acc[0, c] = 0.0
            acc[1, c] = 0.0
            acc[2, c] = 0.0
            acc[3, c] = 0.0
        for j in range(F2):
            le, lo_, he, ho = lo[2 * j], lo[2 * j + 1], hi[2 * j], hi[2 * j + 1]
            for c in range(C):
                va = ca[i - j, c]
                vd = cd[i - j, c]
                acc[0, c] += le * va
                acc[1, c] += lo_ * va
                acc[2, c] += he * vd
                acc[3, c] += ho * vd
        for c in range(C):
            e = 0.0
            e += acc[0, c]
            e += acc[2, c]
            od = 0.0
            od += acc[1, c]
            od += acc[3, c]
            out[o, c] = e
            out[o + 1, c] = od


@njit(cache=True)
def _denoise_window_kernel(win, first, out, dec_lo, dec_hi, rec_lo, rec_hi, level, soft,
                           sqrt2ln, mad):
    """Wavelet threshold denoising (eq. 1) of each channel of ``win`` (W, C): ``level``
    DWT levels, sigma = median |finest details| / mad, mu = sigma sqrt2ln, every detail
    soft- (or hard-) thresholded, the inverse DWT; out[i, c] = the denoised sample
    first + i. The arithmetic of :func:`~fog_drift_compensator.denoise.wavelet.denoise`
    (PyWavelets' DWT, numpy's median and clip), bit for bit."""
    s = _window_scratch(win.shape[0], win.shape[1], dec_lo.shape[0], level, first,
                        out.shape[0])
    _denoise_window_into(win, first, out, dec_lo, dec_hi, rec_lo, rec_hi, level, soft,
                         sqrt2ln, mad, *s)


@njit(cache=True, nogil=True)
def _denoise_windows_kernel(x, starts, W, first, out, dec_lo, dec_hi, rec_lo, rec_hi, level,
                            soft, sqrt2ln, mad):
    """:func:`_denoise_window_kernel` of the M windows ``x[starts[m]:starts[m] + W]`` of
    ``x`` (n, C) into ``out`` (M, H, C): the batch path of :meth:`StreamingDenoiser.push`,
    the scratch allocated once."""
    s = _window_scratch(W, x.shape[1], dec_lo.shape[0], level, first, out.shape[1])
    for m in range(starts.shape[0]):
        k = starts[m]
        _denoise_window_into(x[k:k + W], first, out[m], dec_lo, dec_hi, rec_lo, rec_hi, level,
                             soft, sqrt2ln, mad, *s)


@njit(cache=True)
def _window_scratch(W, C, F, level, first, H):
    """Work arrays of :func:`_denoise_window_into` for windows of W samples, C channels,
    filters of F taps, the output samples [first, first + H): the coefficient lengths, and
    per level the ranges that the output depends on (``need``: coefficients computed by
    the forward transform; ``rng``: detail coefficients thresholded and the inverse's
    output range), so that the work outside them is skipped."""
    F2 = F // 2
    lens = np.empty(level + 1, dtype=np.int64)
    lens[0] = W
    for lv in range(level):
        lens[lv + 1] = (lens[lv] + F - 1) // 2
    # rng[l] = [lo, hi) of the signal at level l (l = 0 the window) the output needs
    rng = np.zeros((level + 1, 2), dtype=np.int64)
    rng[0, 0] = first
    rng[0, 1] = first + H
    for lv in range(level):  # inverse at lv reads coefficients i - j, i in the loop range
        lo_i = rng[lv, 0] // 2 + F2 - 1
        hi_i = (rng[lv, 1] - 1) // 2 + F2 - 1
        rng[lv + 1, 0] = max(0, lo_i - F2 + 1)
        rng[lv + 1, 1] = min(lens[lv + 1], hi_i + 1)
    # need[l] = coefficients at level l the forward pass computes (l >= 1)
    need = np.zeros((level + 1, 2), dtype=np.int64)
    need[level, 0] = rng[level, 0]
    need[level, 1] = rng[level, 1]
    for lv in range(level - 1, 0, -1):
        # inputs of coefficients need[lv + 1]: x~[2 o + 1 - p], reflected into [0, N)
        N = lens[lv]
        a = 2 * need[lv + 1, 0] + 1 - (F - 1)
        b = 2 * (need[lv + 1, 1] - 1) + 1
        lo_x = max(a, 0)
        hi_x = min(b, N - 1)
        if a < 0:
            hi_x = max(hi_x, -1 - a)
        if b >= N:
            lo_x = min(lo_x, 2 * N - 1 - b)
        need[lv, 0] = min(lo_x, rng[lv, 0])
        need[lv, 1] = max(hi_x + 1, rng[lv, 1])
    m1 = lens[1]
    return (lens, rng, need, np.empty((level, m1, C)), np.empty((m1 + 2, C)),
            np.empty((m1 + 2, C)), np.empty((2 * m1 + 2, C)), np.empty((4, C)),
            np.empty(m1), np.empty(C))


@njit(cache=True)
def _denoise_window_into(win, first, out, dec_lo, dec_hi, rec_lo, rec_hi, level, soft,
                         sqrt2ln, mad, lens, rng, need, det, a, a2, rec, acc, col, mu):
    """The body of :func:`_denoise_window_kernel` on preallocated work arrays; only the
    coefficients the output samples depend on are computed (each with the same sums as
    the full transform, so the output is unchanged bit for bit), except the finest
    details, all of which enter sigma."""
    C = win.shape[1]
    F = dec_lo.shape[0]
    F2 = F // 2
    m1 = lens[1]
    cur = win
    for lv in range(level):
        m = lens[lv + 1]
        if lv == 0:  # every finest detail (sigma), the approximation where needed
            _dwt_step(cur, dec_lo, dec_hi, a[:m], det[lv, :m], 0, need[1, 0], False)
            _dwt_step(cur, dec_lo, dec_hi, a[:m], det[lv, :m], need[1, 0], need[1, 1], True)
            _dwt_step(cur, dec_lo, dec_hi, a[:m], det[lv, :m], need[1, 1], m, False)
        else:
            _dwt_step(cur, dec_lo, dec_hi, a[:m], det[lv, :m], need[lv + 1, 0],
                      need[lv + 1, 1], True)
        a2[need[lv + 1, 0]:need[lv + 1, 1]] = a[need[lv + 1, 0]:need[lv + 1, 1]]
        cur = a2[:m]
    # sigma from the finest details (level 1), as numpy's median, per channel
    h = m1 // 2
    for c in range(C):
        finite = True
        for i in range(m1):
            col[i] = abs(det[0, i, c])
            finite &= col[i] == col[i]
        if finite:  # the same element(s) numpy's median takes, found by quickselect
            mid = _select_kth(col, m1, h)  # col[:h] now the h smaller
            med = mid if m1 % 2 == 1 else (np.max(col[:h]) + mid) / 2.0
        else:  # NaN: numpy's ordering (NaN last)
            srt = np.partition(col, h)  # srt[h] the (h+1)-th smallest, srt[:h] the smaller
            med = srt[h] if m1 % 2 == 1 else (np.max(srt[:h]) + srt[h]) / 2.0
        mu[c] = (med / mad) * sqrt2ln
    for lv in range(level):
        for i in range(rng[lv + 1, 0], rng[lv + 1, 1]):
            for c in range(C):
                v = det[lv, i, c]
                if soft:
                    cl = min(max(v, -mu[c]), mu[c])
                    det[lv, i, c] = v - cl
                elif not abs(v) >= mu[c]:
                    det[lv, i, c] = 0.0
    # inverse, coarsest first; the approximation trimmed to the detail's length
    a[rng[level, 0]:rng[level, 1]] = cur[rng[level, 0]:rng[level, 1]]
    for lv in range(level - 1, -1, -1):
        m = lens[lv + 1]
        n_out = 2 * m - F + 2
        i0 = rng[lv, 0] // 2 + F2 - 1
        i1 = (rng[lv, 1] - 1) // 2 + F2
        _idwt_step(a[:m], det[lv, :m], rec_lo, rec_hi, rec[:n_out], acc, i0, i1)
        if lv > 0:
            a[rng[lv, 0]:rng[lv, 1]] = rec[rng[lv, 0]:rng[lv, 1]]
    for i in range(out.shape[0]):
        for c in range(C):
            out[i, c] = rec[first + i, c]


@njit(cache=True)
def _select_kth(buf, n, k):
    """The k-th smallest (0-based) of ``buf[:n]`` (no NaN), by quickselect with a
    branch-free Lomuto partition (median-of-three pivot; a run of values equal to the pivot
    is split off when a partition is lopsided, so constant inputs stay linear). ``buf`` is
    reordered in place so that ``buf[:k]`` holds the k smaller values. The median's element
    without :func:`numpy.partition`'s per-call copy, 3-4x faster on the window's details
    (the partition's comparisons do not branch)."""
    lo = 0
    hi = n - 1
    while hi > lo:
        mid = (lo + hi) >> 1
        a = buf[lo]
        b = buf[mid]
        c = buf[hi]
        if (a <= b) == (b <= c):
            pi = mid
        elif (b <= a) == (a <= c):
            pi = lo
        else:
            pi = hi
        p = buf[pi]
        buf[pi] = buf[hi]
        buf[hi] = p
        store = lo
        for i in range(lo, hi):
            v = buf[i]
            w = buf[store]
            less = v < p
            buf[i] = w if less else v
            buf[store] = v if less else w
            store += less
        buf[hi] = buf[store]
        buf[store] = p
        if k == store:
            return p
        if k < store:
            hi = store - 1
        elif (store - lo) * 8 < hi - lo:  # lopsided: gather the values equal to p
            s2 = store + 1
            for i in range(store + 1, hi + 1):
                v = buf[i]
                w = buf[s2]
                eq = v <= p
                buf[i] = w if eq else v
                buf[s2] = v if eq else w
                s2 += eq
            if k < s2:
                return p
            lo = s2
        else:
            lo = store + 1
    return buf[k]
