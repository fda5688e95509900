"""Whittle (spectral) likelihood of the noise terms, real and simulated error together.

The Allan-variance fit of the stochastic stage weights each τ by its confidence interval,
but the longest τ of a record (where rate random walk shows) carry a handful of degrees of
freedom each, and a fit of correlated ADEV points is not a likelihood (Guerrier, Molinari,
Stebler, IEEE SPL 2016: least squares on the ADEV curve is inconsistent). Here the block
means of both error series are modelled by their power spectra and fitted by the Whittle
approximation of the Gaussian likelihood (periodogram ordinates independent, exponential
around the model PSD; Whittle 1953), which uses every Fourier frequency of the record with
its exact weight:

- white rate noise (ARW) and a quantization-like high-pass term, free on each side;
- flicker (bias instability, PSD ∝ 1/f) and rate random walk (PSD ∝ 1/f²), shared by
  the two sides under the null hypothesis "the sim's noise is the real one's";
- optionally a first-order Gauss-Markov term on the real side only, with the exact
  spectrum of block means of the continuous process.

Use: the maximum-likelihood correlation time and σ of a Gauss-Markov term the
Allan-variance stage found (``gm_fit``), with a profile-likelihood interval.

Not used for rate random walk: a random walk is not stationary, and over one record the
periodogram ordinates at its frequencies share the walk's end-point jump (the transform of
the walk is (E_k − E_0)/(1 − e^{−iω}), E the increments' transform), so they are far from
independent and a Whittle likelihood ratio is grossly over-confident (on two records with
the same RRW, a 10-nat "difference" comes out where the two levels differ by 1 sigma).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

#: Largest number of block means per series (the block length grows above it).
MAX_BLOCKS = 1 << 15


@dataclass
class Spectra:
    """Periodograms of the block means of the two error series on one frequency grid."""

    omega: np.ndarray  # rad/block, (0, pi): centre of each group of Fourier frequencies
    p_real: np.ndarray  # mean periodogram of the block means in the group
    p_sim: np.ndarray
    count: np.ndarray  # Fourier frequencies per group
    block_s: float
    m: int  # samples per block


def spectra(n_r: np.ndarray, n_s: np.ndarray, rate_hz: float, min_block_s: float = 0.0
            ) -> Spectra:
    """Block means (at most :data:`MAX_BLOCKS`, blocks of at least ``min_block_s``) and
    their periodograms (the mean removed; 0, Nyquist and spectral lines dropped)."""
    n = min(n_r.shape[0], n_s.shape[0])
    m = max(1, int(np.ceil(n / MAX_BLOCKS)), int(np.ceil(min_block_s * rate_hz)))
    nb = n // m

    def per(x):
        y = x[: nb * m].reshape(nb, m).mean(axis=1)
        y = y - y.mean()
        return np.abs(np.fft.rfft(y))[1: (nb + 1) // 2] ** 2 / nb

    k = np.arange(1, (nb + 1) // 2)
    pr, ps = per(n_r), per(n_s)
    # spectral lines (a vibration both sides know, a sinusoid the line stage reports) are
    # not noise: ordinates 30 times their local median in either series are left out
    # (the line stage's rule; P(ratio > 30) = e^-30 for a noise ordinate)
    from scipy.ndimage import median_filter

    line = np.zeros(k.shape, bool)
    for p in (pr, ps):
        bg = median_filter(p, size=101, mode='nearest') / np.log(2.0)
        line |= p > 30.0 * np.maximum(bg, 1e-300)
    line[:8] = False  # the lowest frequencies: the red spectrum itself, not lines
    # the lowest frequencies one by one, above them groups 2 % wide (the model PSD is
    # smooth there; sum over a group of log S + P/S = count * (log S + mean P / S))
    edges = np.unique(np.concatenate((np.arange(1, 65),
                                      np.geomspace(65, k[-1] + 1, 400).astype(int),
                                      [k[-1] + 1])))
    edges = edges[edges <= k[-1] + 1]
    idx = np.searchsorted(edges, k, side='right') - 1
    w = (~line).astype(np.float64)
    count = np.bincount(idx, weights=w)
    keep = count > 0

    def grp(p):
        return (np.bincount(idx, weights=p * w) / np.maximum(count, 1))[keep]

    omega = grp(2.0 * np.pi * k / nb)
    return Spectra(omega, grp(pr), grp(ps), count[keep], m / rate_hz, m)


def _shapes(sp: Spectra) -> dict:
    """Expected periodogram of block means at ``sp.omega`` per unit parameter: white
    per-sample variance 1, high-pass 1, flicker B = 1 deg/h, RRW K = 1 (deg/h)/sqrt(h).

    A random walk is not stationary: over a finite record the periodogram at the Fourier
    frequencies carries the jump of its periodic extension too and is on average *twice*
    q/(4 sin²(ω/2)) (q the increment variance per block; X_k = (E_k − E_0)/(1 − e^{−iω})
    for the increments' transform E). Block means of a continuous random walk add the
    stationary −q/6 (their differences are MA(1), variance 2q/3, lag-one covariance q/6).
    """
    w = sp.omega
    s2 = 4.0 * np.sin(w / 2.0) ** 2
    f_hz = w / (2.0 * np.pi * sp.block_s)
    # one-sided PSD S1(f) of a rate series -> periodogram level S1 / (2 dt) of its samples
    flick = (1.0 / np.pi) / f_hz / (2.0 * sp.block_s)  # h_-1 = B^2 / pi (IEEE 952)
    q_rrw = sp.block_s / 3600.0  # increment variance per block at K = 1
    return {'white': np.full(w.shape, 1.0 / sp.m), 'hp': s2, 'flicker': flick,
            'rrw': q_rrw * (2.0 / s2 - 1.0 / 6.0)}


def gm_block_psd(omega: np.ndarray, sigma2: float, tc_s: float, block_s: float
                 ) -> np.ndarray:
    """Exact spectrum of block means (length ``block_s``) of a continuous first-order
    Gauss-Markov process of variance σ² and correlation time T (per block-sample units).

    Covariances of the means: c₀ = 2σ²(T/Δ)²(Δ/T − 1 + ρ), c_k = σ²(T/Δ)²(1 − ρ)²ρ^{k−1}
    (k ≥ 1), ρ = e^{−Δ/T}; summed in closed form.
    """
    r = tc_s / block_s
    rho = np.exp(-1.0 / r)
    c0 = 2.0 * sigma2 * r * r * (1.0 / r - 1.0 + rho)
    a = sigma2 * r * r * (1.0 - rho) ** 2
    cw = np.cos(omega)
    return c0 + 2.0 * a * (cw - rho) / (1.0 - 2.0 * rho * cw + rho * rho)


def _nll(p: np.ndarray, s: np.ndarray, count: np.ndarray) -> float:
    s = np.maximum(s, 1e-300)
    return float(np.sum(count * (np.log(s) + p / s)))


@dataclass
class WhittleFit:
    nll: float
    params: dict


def _fit(sp: Spectra, shared_rrw: bool, gm: tuple | None = None,
         init: WhittleFit | None = None, fixed_tc: float | None = None) -> WhittleFit:
    """Joint Whittle fit. Parameters (log scale): white and high-pass per side, flicker
    shared, RRW shared (``shared_rrw``) or per side, and a real-only Gauss-Markov term
    started at ``gm = (sigma_dph, tau_s)``; ``init``: one start from that fit's values
    (else three starts of the flicker and RRW levels); ``fixed_tc``: the Gauss-Markov
    correlation time held there (profile likelihood)."""
    sh = _shapes(sp)
    pr, ps = sp.p_real, sp.p_sim
    hi = sp.omega > np.pi / 2
    w0r = max(float(np.mean(pr[hi])) * sp.m, 1e-30)
    w0s = max(float(np.mean(ps[hi])) * sp.m, 1e-30)
    names = ['w_r', 'w_s', 'hp_r', 'hp_s', 'fl', 'rrw'] + ([] if shared_rrw else ['rrw_r'])
    if gm is not None:
        names += ['gm_s2'] + ([] if fixed_tc else ['gm_tc'])

    def unpack(th):
        v = dict(zip(names, np.exp(np.clip(th, -700, 700)), strict=False))
        if gm is not None and fixed_tc:
            v['gm_tc'] = fixed_tc
        return v

    def model(v):
        base = v['fl'] ** 2 * sh['flicker']
        s_r = v['w_r'] * sh['white'] + v['hp_r'] * sh['hp'] + base
        s_s = v['w_s'] * sh['white'] + v['hp_s'] * sh['hp'] + base
        s_s = s_s + v['rrw'] ** 2 * sh['rrw']
        s_r = s_r + (v['rrw'] if shared_rrw else v['rrw_r']) ** 2 * sh['rrw']
        if gm is not None:
            s_r = s_r + gm_block_psd(sp.omega, v['gm_s2'], v['gm_tc'], sp.block_s)
        return s_r, s_s

    def f(th):
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            s_r, s_s = model(unpack(th))
            return _nll(pr, s_r, sp.count) + _nll(ps, s_s, sp.count)

    # reference levels: the flicker / RRW level that equals the white level at the
    # lowest frequency (the starts are fractions of it: the likelihood is flat far below)
    lvl = min(w0r, w0s) / sp.m
    fl_ref = np.sqrt(lvl / sh['flicker'][0])
    rw_ref = np.sqrt(lvl / sh['rrw'][0])
    tiny = 1e-30
    if init is not None:
        v0 = {k: max(v, tiny) for k, v in init.params.items()}
        starts = [dict(v0, rrw_r=v0['rrw'])]
        if not shared_rrw:
            starts += [dict(v0, rrw_r=max(v0['rrw'], f * rw_ref)) for f in (0.3, 1.0)]
    else:
        starts = [{'w_r': w0r, 'w_s': w0s, 'hp_r': tiny, 'hp_s': tiny, 'fl': f * fl_ref,
                   'rrw': f * rw_ref, 'rrw_r': f * rw_ref} for f in (0.01, 0.3, 3.0, 30.0)]
    best = None
    for v0 in starts:
        th0 = [np.log(v0[k]) for k in names if k in v0]
        if gm is not None:
            th0 += [np.log(gm[0] ** 2)] + ([] if fixed_tc else [np.log(gm[1])])
        with np.errstate(all='ignore'):
            r = optimize.minimize(f, np.array(th0, dtype=np.float64), method='L-BFGS-B',
                                  bounds=[(-700.0, 700.0)] * len(th0))
        if best is None or r.fun < best.fun:
            best = r
    v = unpack(best.x)
    return WhittleFit(float(best.fun), {k: float(x) for k, x in v.items()})


def gm_fit(n_r: np.ndarray, n_s: np.ndarray, rate_hz: float, sigma0: float, tc0: float
           ) -> dict | None:
    """Maximum-Whittle-likelihood σ (deg/h) and correlation time (s) of a Gauss-Markov
    term in the real error that the sim lacks, started from the Allan-variance estimate
    (and at 0.3 and 3 times its correlation time); ``None`` if it does not
    improve on the model without it. ``tau_s_ci95``: the profile-likelihood 95 %
    interval of the correlation time on a grid of √2 steps (``None`` for an end
    beyond 8 times the estimate: the record does not bound it)."""
    sp = spectra(n_r, n_s, rate_hz, min_block_s=0.0)
    if tc0 < 2.0 * sp.block_s:
        sp = spectra(n_r, n_s, rate_hz)
    base = _fit(sp, shared_rrw=True)
    best = None
    for f in (1.0, 0.3, 3.0):
        r = _fit(sp, shared_rrw=True, gm=(sigma0, tc0 * f), init=base)
        if best is None or r.nll < best.nll:
            best = r
    gain = base.nll - best.nll
    if gain <= 0:
        return None
    s0, tc = float(np.sqrt(best.params['gm_s2'])), float(best.params['gm_tc'])
    # 95 % profile-likelihood interval of the correlation time (drop of 1.92 nats)
    lo_hi = []
    for sign in (-1.0, 1.0):
        edge = None
        for k in range(1, 7):
            t = tc * 2.0 ** (sign * k / 2.0)
            r = _fit(sp, shared_rrw=True, gm=(s0, t), init=best, fixed_tc=t)
            if r.nll - best.nll > 1.92:
                edge = t
                break
        lo_hi.append(edge)
    return {'sigma_dph': s0, 'tau_s': tc, 'lr_nats': float(gain), 'block_s': sp.block_s,
            'tau_s_ci95': lo_hi}
