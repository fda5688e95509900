"""Welch power spectral density with chi-squared intervals, and spectral-line detection.

Used by the diagnosis (``sinusoidal`` effect: a PSD line) and by reports. One-sided PSD of a
rate in deg/h gives (deg/h)²/Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import welch
from scipy.stats import chi2

from fog_drift_compensator.errors import ConfigError


@dataclass
class PsdResult:
    """One-sided Welch PSD.

    Attributes
    ----------
    freq_hz : (K,) frequencies.
    psd : (K,) PSD, (input unit)²/Hz.
    ci_low, ci_high : (K,) 68.3 % chi-squared bounds (2·segments degrees of freedom; the
        Hann window's 50 % overlap makes this slightly optimistic).
    n_segments : number of averaged segments.
    resolution_hz : bin spacing.
    """

    freq_hz: np.ndarray
    psd: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    n_segments: int
    resolution_hz: float


def welch_psd(x, rate_hz: float, segment_s: float | None = None, nperseg: int | None = None,
              confidence: float = 0.6826894921370859) -> PsdResult:
    """Welch PSD (Hann window, 50 % overlap, linear detrend per segment).

    Parameters
    ----------
    x : (N,) samples.
    rate_hz : sample rate, Hz.
    segment_s, nperseg : segment length (seconds or samples); default N/8 samples.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.shape[0] < 16 or not np.all(np.isfinite(x)):
        raise ConfigError('PSD needs at least 16 finite samples')
    if nperseg is None:
        nperseg = int(round(segment_s * rate_hz)) if segment_s else max(16, x.shape[0] // 8)
    nperseg = int(min(max(nperseg, 16), x.shape[0]))
    f, p = welch(x, fs=rate_hz, window='hann', nperseg=nperseg, noverlap=nperseg // 2,
                 detrend='linear', scaling='density')
    k = max(1, (x.shape[0] - nperseg) // (nperseg - nperseg // 2) + 1)
    dof = 2 * k
    a = (1.0 - confidence) / 2.0
    low = p * dof / chi2.ppf(1.0 - a, dof)
    high = p * dof / chi2.ppf(a, dof)
    return PsdResult(f, p, low, high, k, float(f[1] - f[0]))


@dataclass
class SpectralLine:
    """A detected line: frequency, amplitude of the equivalent sinusoid, peak/floor ratio."""

    frequency_hz: float
    amplitude: float
    snr: float


def detect_lines(x, rate_hz: float, segment_s: float | None = None, threshold: float = 20.0,
                 max_lines: int = 10, fmin_hz: float = 0.0) -> list[SpectralLine]:
    """Narrow lines standing ``threshold`` times above the local median PSD floor.

    A sinusoid A·sin(2πft) puts A²/2 of power in the line; with a Hann window its power spreads
    over about 1.5 bins of the ENBW, so A ≈ sqrt(2·Σ_peak PSD·df) over the ±2 bins around it.
    """
    res = welch_psd(x, rate_hz, segment_s)
    p, f, df = res.psd, res.freq_hz, res.resolution_hz
    n = p.shape[0]
    half = max(8, n // 64)
    pad = np.pad(p, half, mode='reflect')
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    floor = np.median(windows, axis=1)[:n]
    ratio = p / np.maximum(floor, 1e-300)
    peaks = [i for i in range(1, n - 1) if ratio[i] > threshold and p[i] >= p[i - 1]
             and p[i] >= p[i + 1] and f[i] >= fmin_hz]
    lines = []
    for i in sorted(peaks, key=lambda i: -ratio[i])[:max_lines]:
        lo, hi = max(0, i - 2), min(n, i + 3)
        power = float(np.sum(p[lo:hi] - floor[lo:hi]) * df)
        # parabolic interpolation of the peak in log power
        a, b, c = np.log(p[i - 1]), np.log(p[i]), np.log(p[i + 1])
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
        lines.append(SpectralLine(float(f[i] + shift * df), float(np.sqrt(max(2 * power, 0))),
                                  float(ratio[i])))
    return lines
