"""Statistics used by the mismatch diagnosis: blocks, AR noise models, GLS, ADEV, lines.

Everything here works on plain numpy arrays and knows nothing about bags. Allan deviations
come from :mod:`fog_drift_compensator.analysis.allan` (overlapping estimator checked against
Stable32, EDF by Greenhall & Riley), spectra from :mod:`fog_drift_compensator.analysis.psd`,
and the Allan-variance shapes of the noise model from the physics catalog.

The deterministic terms are fitted by generalised least squares with an autoregressive
noise model fitted on the residual (prewhitening, iterated: the GMWMX idea of Cucci et
al., J. Geod. 97:14 (2023), with an AR(p) in place of the wavelet-variance noise fit), so
that coloured noise does not fake significance (shared PHYSICS.md, identification notes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, signal, special

from fog_drift_compensator.analysis import allan as _allan
from fog_drift_compensator.analysis.psd import welch_psd
from fog_drift_compensator.physics import gauss_markov_avar, get_effect

#: Largest AR order tried by :func:`fit_ar`.
AR_MAX_ORDER = 6
#: CI-weighted chi-square reduction of the Allan-variance fit that admits long memory.
LONG_MEMORY_CHI2 = 9.0


def block_mean(x: np.ndarray, m: int) -> np.ndarray:
    """Mean of consecutive blocks of ``m`` samples along axis 0 (the tail is dropped)."""
    x = np.asarray(x, dtype=np.float64)
    nb = x.shape[0] // m
    if m == 1:
        return x[:nb].copy()
    return x[: nb * m].reshape((nb, m) + x.shape[1:]).mean(axis=1)


@dataclass
class ArModel:
    """Noise model: a long-memory ARMA stage followed by a short AR(p) stage.

    The long stage is white + first-order Gauss-Markov + random-walk noise, which is an
    ARMA process ``P(B) n = Theta(B) v`` with ``P(B) = prod_i (1 - p_i B)`` (p = e^{-dt/T}
    for Gauss-Markov, 1 for a random walk) and ``Theta`` the invertible spectral factor of
    the moving-average part. The short stage ``v(k) = sum_i phi_i v(k-i) + u(k)``,
    ``var(u) = sigma2``. The whitening filter ``A(B) P(B) / Theta(B)`` is monic, so the
    innovation sums of squares of different models are comparable one-step prediction
    errors. ``long_sos``, when set, is ``P/Theta`` as second-order sections (each root
    kept on its own: the expanded polynomials lose the roots that cluster near 1).
    """

    phi: np.ndarray
    sigma2: float
    long_b: np.ndarray = field(default_factory=lambda: np.ones(1))
    long_a: np.ndarray = field(default_factory=lambda: np.ones(1))
    components: dict = field(default_factory=dict)
    long_sos: np.ndarray | None = None

    @property
    def order(self) -> int:
        return int(self.phi.shape[0])

    @property
    def has_long(self) -> bool:
        return self.long_b.shape[0] > 1 or self.long_a.shape[0] > 1

    @property
    def filter_b(self) -> np.ndarray:
        """AR stage ``A(z) = 1 - sum_i phi_i z^-i`` (monic FIR)."""
        return np.concatenate(([1.0], -self.phi))

    def describe(self) -> str:
        parts = []
        gms = self.components.get('gm', [])
        if self.components.get('flicker_var', 0) > 0:
            parts.append('flicker')
            gms = gms[:1]
        for gm in gms:
            parts.append(f'GM(T={gm["tc_blocks"]:.3g} blocks)')
        if self.components.get('rw_var', 0) > 0:
            parts.append('RW')
        long = ' + '.join(['white'] + parts) + ' (wavelet-variance fit), then ' if parts else ''
        return f'{long}AR({self.order})'


def _acov(x: np.ndarray, max_lag: int) -> np.ndarray:
    n = x.shape[0]
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    fx = np.fft.rfft(x, nfft)
    return np.fft.irfft(fx * np.conj(fx), nfft)[: max_lag + 1] / n


def _yule_walker(x: np.ndarray, max_order: int) -> tuple[np.ndarray, float, float]:
    """(phi, sigma2, BIC) of the BIC-best Yule-Walker AR fit of order <= max_order."""
    n = x.shape[0]
    max_order = int(min(max_order, max(0, n // 10)))
    acov = _acov(x, max_order)
    best = (np.zeros(0), max(float(acov[0]), 1e-300))
    best_bic = n * np.log(best[1])
    for p in range(1, max_order + 1):
        try:
            phi = linalg.solve_toeplitz(acov[:p], acov[1: p + 1])
        except (linalg.LinAlgError, ValueError):
            break
        s2 = float(acov[0] - np.dot(phi, acov[1: p + 1]))
        if not np.isfinite(s2) or s2 <= 0:
            break
        bic = n * np.log(s2) + p * np.log(n)
        if bic < best_bic:
            best, best_bic = (phi, s2), bic
    return best[0], best[1], best_bic


def _gm_shape(m: np.ndarray, tc: float) -> np.ndarray:
    """Unit-variance Gauss-Markov Allan variance at cluster sizes m (catalog formula)."""
    return gauss_markov_avar(m, 1.0, tc)


def _white_shape(m: np.ndarray) -> np.ndarray:
    """Unit white-noise Allan variance 1/m: the catalog's ARW term at N = 1/60 deg/sqrt(h)
    with τ in samples (σ²(τ) = (60 N)²/τ)."""
    return get_effect('angle_random_walk').avar(m, {'arw_deg_rt_h': 1.0 / 60.0})


def _rw_shape(m: np.ndarray) -> np.ndarray:
    """Unit random-walk Allan variance m/3: the catalog's RRW term at K = 60 (deg/h)/sqrt(h)
    with τ in samples (σ²(τ) = (K/60)²·τ/3)."""
    return get_effect('rate_random_walk').avar(m, {'rrw_dph_rt_h': 60.0})


#: Correlation times (in blocks) of the Gauss-Markov sum that stands for flicker noise:
#: one per decade, equal variances (a 1/f PSD between the extreme corners, Allan variance
#: flat to +-1 dB; the standard finite-state approximation of flicker, e.g. Kasdin, Proc.
#: IEEE 83(5), 1995).
FLICKER_DECADE_STEP = 10.0


def _flicker_tcs(n: int) -> np.ndarray:
    return np.geomspace(1.0, 4.0 * n, max(2, int(np.ceil(np.log10(4.0 * n))) + 1))


def _flicker_shape(m: np.ndarray, n: int) -> np.ndarray:
    """Allan variance of the flicker stand-in: a sum of unit-variance GMs per decade."""
    return sum(_gm_shape(m, tc) for tc in _flicker_tcs(n))


def _octave_avar(x: np.ndarray, max_frac: int = 2):
    """Overlapping Allan variance of ``x`` (unit sample time) at octave cluster sizes up to
    N/(2·max_frac), by :func:`fog_drift_compensator.analysis.allan.second_difference_sums`
    (IEEE Std 952 eq. C.5); returns ``(m, avar)``."""
    n = x.shape[0]
    ms = 2 ** np.arange(0, max(1, int(np.log2(n // (2 * max_frac))) + 1))
    cum = np.concatenate(([0.0], np.cumsum(x - x.mean())))
    sums = _allan.second_difference_sums(cum, ms)
    av = sums / (2.0 * ms.astype(np.float64) ** 2 * (cum.shape[0] - 2 * ms))
    return ms.astype(np.float64), av


def _long_memory(x: np.ndarray):
    """White + Gauss-Markov + random walk + (a second GM or flicker) fitted to the octave
    Allan variance of ``x`` (CI-weighted NNLS per correlation time: the GMWM idea of
    Guerrier et al., JASA 2013), returned as the ARMA whitening polynomials with the same
    filter as second-order sections, ``(P, Theta, components, sos)`` (sos None when the
    Riccati solution fails and Theta comes from polynomial roots), or None.

    Flicker (bias instability, 1/f) is one column of fixed shape (:func:`_flicker_shape`,
    one coefficient): real gyros have it, and a freely placed second Gauss-Markov term
    fitted to it bends to soak up a slow deterministic signal as well.
    """
    from scipy.optimize import nnls

    n = x.shape[0]
    mf, av = _octave_avar(x)
    w = np.sqrt(np.maximum(n / mf - 1.0, 1.0)) / np.maximum(av, 1e-300)
    white_only = nnls((_white_shape(mf) * w)[:, None], av * w)[1] ** 2
    best = None
    tcs = np.geomspace(2.0, 4.0 * n, 14)
    for a in range(tcs.shape[0]):
        for b in range(a, tcs.shape[0]):
            cols = [_white_shape(mf), _gm_shape(mf, tcs[a]), _rw_shape(mf)]
            if b > a:  # a second Gauss-Markov scale (sums of GMs stand in for flicker)
                cols.append(_gm_shape(mf, tcs[b]))
            coef, res = nnls(np.stack(cols, 1) * w[:, None], av * w)
            if best is None or res < best[0] - 1e-9:
                best = (res, (tcs[a], tcs[b]), coef)
        cols = [_white_shape(mf), _gm_shape(mf, tcs[a]), _rw_shape(mf), _flicker_shape(mf, n)]
        coef, res = nnls(np.stack(cols, 1) * w[:, None], av * w)
        if res < best[0] - 1e-9:
            best = (res, (tcs[a], None), coef)
    if white_only - best[0] ** 2 < LONG_MEMORY_CHI2:
        return None  # the Allan variance shows no correlated component
    _, (tc1, tc2), coef = best
    s_w2, q_rw = coef[0], coef[2]
    gms = [(tc1, coef[1])]
    flicker = 0.0
    if tc2 is None:  # flicker: its GM per decade, each at the fitted variance
        flicker = float(coef[3])
        gms += [(tc, flicker) for tc in _flicker_tcs(n)]
    elif coef.shape[0] > 3:
        gms.append((tc2, coef[3]))
    comps = []
    for tc, var in gms:
        if var > 0:
            rho = float(np.exp(-1.0 / tc))
            comps.append((rho, var * (1.0 - rho * rho)))
    if q_rw > 0:
        comps.append((1.0, q_rw))
    if not comps:
        return None
    poly = np.array([1.0])
    for p_i, _ in comps:
        poly = np.convolve(poly, [1.0, -p_i])
    info = {'white_var': float(s_w2), 'rw_var': float(q_rw), 'flicker_var': flicker,
            'gm': [{'tc_blocks': float(tc), 'var': float(var)} for tc, var in gms if var > 0]}
    theta_roots = _ma_roots_kalman(comps, s_w2)
    if theta_roots is not None:
        sos = signal.zpk2sos(np.array([p_i for p_i, _ in comps]), theta_roots, 1.0)
        return poly, np.real(np.poly(theta_roots)), info, sos
    return _ma_factor_roots(comps, s_w2, poly) + (info, None)


def _ma_roots_kalman(comps, s_w2: float):
    """Roots of the invertible MA factor ``Theta`` of white (variance ``s_w2``) plus the
    first-order components ``comps`` = [(p_i, innovation variance q_i)], as the poles of
    the steady-state Kalman innovations filter (Theta's roots are the eigenvalues of
    ``A - K H``; discrete algebraic Riccati equation), or None when it has no solution.

    Equivalent to the stable half of the roots of the covariance generating function, but
    without the roots of a degree-2q polynomial: with flicker (one Gauss-Markov term per
    decade) up to eight roots lie within 1e-2 of 1, where the polynomial's roots are lost
    to rounding and the whitening filter no longer matched the model (it removed the low
    frequencies entirely: slow deterministic terms scored zero gain).
    """
    if s_w2 <= 0:
        return None
    p = np.array([c[0] for c in comps], dtype=np.float64)
    qv = np.array([c[1] for c in comps], dtype=np.float64)
    a = np.diag(p)
    h = np.ones((1, p.shape[0]))
    try:
        x = linalg.solve_discrete_are(a, h.T, np.diag(qv), np.array([[float(s_w2)]]))
    except (linalg.LinAlgError, ValueError):
        return None
    s_in = float((h @ x @ h.T)[0, 0]) + float(s_w2)
    k = a @ x @ h.T / s_in
    roots = np.linalg.eigvals(a - k @ h)
    if not np.all(np.isfinite(roots)) or np.any(np.abs(roots) >= 1.0):
        return None
    return roots


def _ma_factor_roots(comps, s_w2: float, poly: np.ndarray) -> tuple:
    """(P, Theta) from the roots of the covariance generating function (fallback of
    :func:`_ma_roots_kalman`)."""
    q = len(comps)
    gam = np.zeros(q + 1)

    def add(fir, var):
        for k in range(q + 1):
            gam[k] += var * float(np.dot(fir[: fir.shape[0] - k], fir[k:]))

    add(poly, s_w2)
    for i, (_, var) in enumerate(comps):
        fir = np.array([1.0])
        for j, (p_j, _) in enumerate(comps):
            if j != i:
                fir = np.convolve(fir, [1.0, -p_j])
        fir = np.concatenate((fir, np.zeros(q + 1 - fir.shape[0])))
        add(fir, var)
    cgf = np.array([gam[abs(j - q)] for j in range(2 * q + 1)])
    roots = np.roots(cgf)
    roots = roots[np.argsort(np.abs(roots))][:q]
    mod = np.abs(roots)
    outside = mod >= 1.0
    roots = roots.astype(complex)
    roots[outside] = roots[outside] / mod[outside] * (1 - 1e-9)  # keep Theta invertible
    theta = np.real(np.poly(roots))
    return poly, theta


def fit_ar(x: np.ndarray, max_order: int = AR_MAX_ORDER, long_memory: bool = True) -> ArModel:
    """Fit the noise model: AR(p) by Yule-Walker, or the long-memory stage (white +
    Gauss-Markov + random walk from the Allan variance) followed by AR(p); BIC decides.

    The mean is not removed: the regression model owns it.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    phi, s2, bic = _yule_walker(x, max_order)
    best = ArModel(phi, s2)
    if not long_memory or n < 200:
        return best
    lm = _long_memory(x)
    if lm is None:
        return best
    # a long-memory component barely changes one-step prediction errors (so BIC would drop
    # it) but dominates the uncertainty of slow deterministic terms: it is kept whenever
    # the Allan variance shows it
    poly, theta, info, sos = lm
    v = signal.sosfilt(sos, x) if sos is not None else signal.lfilter(poly, theta, x)
    phi2, s22, _ = _yule_walker(v, max_order)
    return ArModel(phi2, s22, poly, theta, info, sos)


def _long_filter(ar: ArModel, x: np.ndarray) -> np.ndarray:
    if ar.long_sos is not None:
        return signal.sosfilt(ar.long_sos, x, axis=0)
    return signal.lfilter(ar.long_b, ar.long_a, x, axis=0)


def whiten(x: np.ndarray, ar: ArModel, segments: list[tuple[int, int]] | None = None):
    """Apply the whitening filter along axis 0, per segment, dropping the first p rows.

    Parameters
    ----------
    x : (n,) or (n, k) array.
    ar : noise model.
    segments : ``[(start, stop), ...]`` contiguous index ranges filtered independently
        (held-out blocks); ``None`` = one segment.
    """
    x = np.asarray(x, dtype=np.float64)
    if segments is None:
        segments = [(0, x.shape[0])]
    p = ar.order
    out = []
    b = ar.filter_b
    for lo, hi in segments:
        seg = x[lo:hi]
        if seg.shape[0] <= p:
            continue
        if ar.has_long:
            seg = _long_filter(ar, seg)
        if p == 0:
            out.append(seg)
        else:
            out.append(signal.lfilter(b, [1.0], seg, axis=0)[p:])
    if not out:
        return x[:0]
    return np.concatenate(out, axis=0)


def whiten_full(x: np.ndarray, ar: ArModel) -> np.ndarray:
    """Whitening filter over the whole series, same length (no rows dropped)."""
    x = np.asarray(x, dtype=np.float64)
    if ar.has_long:
        x = _long_filter(ar, x)
    if ar.order:
        x = signal.lfilter(ar.filter_b, [1.0], x, axis=0)
    return x


@dataclass
class GlsFit:
    """Result of :func:`gls`."""

    beta: np.ndarray
    cov: np.ndarray
    sse: float
    dof: int
    ar: ArModel
    residual: np.ndarray  # raw (unwhitened) residual y - X beta


def gls(y: np.ndarray, x: np.ndarray, iterations: int = 2, ar: ArModel | None = None,
        segments: list[tuple[int, int]] | None = None) -> GlsFit:
    """Feasible GLS with an AR(p) noise model re-estimated on the residual.

    Iterates OLS -> AR fit on the residual -> prewhitened OLS (Cochrane-Orcutt type
    iteration; Cucci et al. 2023 for the joint deterministic + coloured-noise idea).
    ``ar`` given: the noise model is held fixed.
    """
    y = np.asarray(y, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64).reshape(y.shape[0], -1)
    k = x.shape[1]
    if k == 0:
        model = ar if ar is not None else fit_ar(y)
        yw = whiten(y, model, segments)
        return GlsFit(np.zeros(0), np.zeros((0, 0)), float(yw @ yw), yw.shape[0], model, y)
    if ar is None:
        beta = np.linalg.lstsq(x, y, rcond=None)[0]
        for _ in range(iterations):
            model = fit_ar(y - x @ beta)
            beta = _wls(y, x, model, segments)[0]
    else:
        model = ar
    beta, xtx_inv, sse, dof = _wls(y, x, model, segments)
    s2 = sse / max(dof - k, 1)
    return GlsFit(beta, s2 * xtx_inv, sse, dof, model, y - x @ beta)


def _wls(y, x, model, segments):
    yw = whiten(y, model, segments)
    xw = whiten(x, model, segments)
    beta, *_ = np.linalg.lstsq(xw, yw, rcond=None)
    r = yw - xw @ beta
    xtx_inv = np.linalg.pinv(xw.T @ xw)
    return beta, xtx_inv, float(r @ r), int(yw.shape[0])


def spectral_cov(xw: np.ndarray, rw: np.ndarray) -> np.ndarray:
    """Covariance of the least-squares coefficients of whitened data (design ``xw``,
    residual ``rw``) that does not trust the whitening: the frequency-domain sandwich
    B⁻¹ M B⁻¹, B = X'X, M = Σ_j Re(X_j* X_jᵀ) Ŝ_j / n over the Fourier ordinates (HAC
    in the frequency domain), with Ŝ_j the residual periodogram averaged over the
    ordinates within a factor of two of j and divided by its expected deflation under
    locally flat noise (the fitted columns remove Σ_c |Q_cj|²/n of each ordinate, Q an
    orthonormal basis of X). Equal to the model covariance σ²B⁻¹ in expectation when the
    whitened residual is white; larger where the noise model left slow power under a
    slow regressor."""
    xw = np.asarray(xw, dtype=np.float64).reshape(rw.shape[0], -1)
    n, k = xw.shape
    if k == 0:
        return np.zeros((0, 0))
    xf = np.fft.rfft(xw, axis=0)
    per = np.abs(np.fft.rfft(rw)) ** 2 / n
    q, _ = np.linalg.qr(xw)
    defl = 1.0 - np.sum(np.abs(np.fft.rfft(q, axis=0)) ** 2, axis=1) / n
    j = np.arange(per.shape[0])
    lo = np.maximum(np.floor(j / 2.0).astype(int), 1)
    hi = np.minimum(2 * j, per.shape[0] - 1)
    lo[0], hi[0] = 1, min(2, per.shape[0] - 1)
    c_p = np.concatenate(([0.0], np.cumsum(per)))
    c_d = np.concatenate(([0.0], np.cumsum(np.maximum(defl, 0.0))))
    s_hat = (c_p[hi + 1] - c_p[lo]) / np.maximum(c_d[hi + 1] - c_d[lo], 1e-12)
    w = np.full(per.shape[0], 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    meat = np.real((np.conj(xf) * (w * s_hat)[:, None]).T @ xf) / n
    b_inv = np.linalg.pinv(xw.T @ xw)
    return b_inv @ meat @ b_inv


def wald_test(fit: GlsFit, idx: np.ndarray) -> tuple[float, float]:
    """Wald chi-square statistic and p-value that ``beta[idx] = 0``."""
    idx = np.asarray(idx, dtype=int)
    b = fit.beta[idx]
    c = fit.cov[np.ix_(idx, idx)]
    try:
        stat = float(b @ np.linalg.pinv(c) @ b)
    except np.linalg.LinAlgError:
        return 0.0, 1.0
    p = float(special.chdtrc(len(idx), stat))
    return stat, p


def r2_on(target: np.ndarray, others: np.ndarray) -> float:
    """Uncentred R^2 of the columns ``target`` regressed on ``others`` (worst column).

    1 means ``target`` lies in the span of ``others``: the two are confounded.
    """
    target = np.asarray(target, dtype=np.float64).reshape(target.shape[0], -1)
    others = np.asarray(others, dtype=np.float64).reshape(target.shape[0], -1)
    if others.shape[1] == 0:
        return 0.0
    worst = 0.0
    coef = np.linalg.lstsq(others, target, rcond=None)[0]
    res = target - others @ coef
    for j in range(target.shape[1]):
        tot = float(target[:, j] @ target[:, j])
        if tot <= 0:
            continue
        worst = max(worst, 1.0 - float(res[:, j] @ res[:, j]) / tot)
    return worst


# --------------------------------------------------------------------------- Allan


#: confidence of the ADEV intervals the diagnosis compares (two-sided)
ADEV_CONFIDENCE = 0.95


@dataclass
class Adev:
    """Overlapping Allan deviation with chi-squared confidence intervals (a view of
    :class:`fog_drift_compensator.analysis.allan.AllanResult`)."""

    tau_s: np.ndarray
    adev: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    n: np.ndarray  # number of overlapping second differences (IEEE Std 952, Annex C)
    rel_err: np.ndarray  # 1-sigma relative error of the ADEV, 1/sqrt(2 edf)
    edf: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_json(self) -> dict:
        return {'tau_s': self.tau_s.tolist(), 'adev_dph': self.adev.tolist(),
                'ci_low_dph': self.ci_low.tolist(), 'ci_high_dph': self.ci_high.tolist()}


def adev_cluster_sizes(n_total: int, points_per_octave: int = 2,
                       min_clusters: int = 3) -> np.ndarray:
    """Cluster sizes m (samples) on a log grid up to ``n_total / (2 min_clusters)``."""
    max_m = max(1, n_total // (2 * min_clusters))
    return np.unique(np.round(np.logspace(
        0, np.log10(max_m), int(np.log2(max_m) * points_per_octave) + 1)).astype(int))


def oadev(x: np.ndarray, rate_hz: float, points_per_octave: int = 2,
          min_clusters: int = 3, ms: np.ndarray | None = None) -> Adev:
    """Overlapping ADEV of a rate series by :func:`analysis.allan.allan_deviation`.

    IEEE Std 952-1997 Annex C eq. C.5 (overlapping); equivalent degrees of freedom by
    Greenhall & Riley (PTTI 2003) with the noise type identified per τ (lag-1 ACF), 95 %
    chi-squared intervals (NIST SP 1065 eq. 45). The 1-sigma relative error of the ADEV is
    ``1 / sqrt(2 edf)`` (for white noise about ``1 / sqrt(2 (N/n - 1))``, shared
    PHYSICS.md), so the Allan *variance* has standard deviation ``2 rel_err AVAR``.
    """
    x = np.asarray(x, dtype=np.float64)
    n_total = x.shape[0]
    if ms is None:
        ms = adev_cluster_sizes(n_total, points_per_octave, min_clusters)
    ms = np.asarray(ms, dtype=np.int64)
    ms = ms[2 * ms < n_total + 1]
    r = _allan.allan_deviation(x, rate_hz, taus=ms, confidence=ADEV_CONFIDENCE)
    edf = np.maximum(np.asarray(r.edf, dtype=np.float64), 1.0)
    low, high = r.ci_low, r.ci_high
    # Riley & Greenhall's lag-1 identification needs 30 decimated points; beyond that the
    # estimator carries the last identified exponent forward. A chance phase-noise
    # exponent (alpha = 1 or 2) carried to the longest tau gives 20 times the EDF of the
    # frequency-noise types a gyro rate shows there (quantization only matters at the
    # shortest tau): there alpha is capped at 0 (white FM), the largest of alpha <= 0.
    alpha = np.asarray(r.alpha)
    carried = (n_total + 1) / np.asarray(r.m, dtype=np.float64) < 30.0
    fix = carried & (alpha > 0)
    if fix.any():
        edf = edf.copy()
        for k in np.flatnonzero(fix):
            edf[k] = max(1.0, _allan.edf_oadev(0, int(r.m[k]), n_total + 1))
        low, high = _allan.chi2_interval(r.adev, edf, ADEV_CONFIDENCE)
    rel = 1.0 / np.sqrt(2.0 * edf)
    return Adev(r.tau_s, r.adev, low, high, np.asarray(r.n, dtype=np.float64), rel, edf)


def separated_bands(a: Adev, b: Adev) -> list[list[float]]:
    """tau ranges where the two ADEV confidence intervals do not overlap."""
    n = min(a.tau_s.shape[0], b.tau_s.shape[0])
    sep = (a.ci_low[:n] > b.ci_high[:n]) | (b.ci_low[:n] > a.ci_high[:n])
    return _runs(a.tau_s[:n], sep)


def _runs(x: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    out = []
    i = 0
    while i < mask.shape[0]:
        if mask[i]:
            j = i
            while j + 1 < mask.shape[0] and mask[j + 1]:
                j += 1
            out.append([float(x[i]), float(x[j])])
            i = j + 1
        else:
            i += 1
    return out


# --------------------------------------------------------------------------- spectra


@dataclass
class Line:
    frequency_hz: float
    ratio: float  # periodogram peak / local background
    p_value: float


def periodogram_lines(x: np.ndarray, rate_hz: float, threshold: float = 30.0,
                      max_lines: int = 5, f_min_hz: float | None = None) -> list[Line]:
    """Spectral lines: periodogram bins far above their local median background.

    A bin of coloured Gaussian noise is exponential around the local PSD, so
    ``P(ratio > t) = exp(-t)`` per bin; ``threshold`` ~ 30 keeps the false-alarm rate
    over ~1e6 bins near 1e-7. The frequency is refined by parabolic interpolation.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    # one Hann-windowed segment of the whole record: the finest resolution, so a line
    # far below the per-sample noise still stands out (analysis.psd.welch_psd)
    res = welch_psd(x, rate_hz, nperseg=n)
    spec, freqs = res.psd, res.freq_hz
    bg = _local_median(spec, 101) / np.log(2.0)
    ratio = spec / np.maximum(bg, 1e-300)
    if f_min_hz is None:
        f_min_hz = 20.0 / (n / rate_hz)
    ratio[freqs < f_min_hz] = 0.0
    ratio[-2:] = 0.0
    lines: list[Line] = []
    order = np.argsort(ratio)[::-1]
    used = np.zeros(ratio.shape[0], bool)
    for k in order[: 50 * max_lines]:
        if ratio[k] < threshold or len(lines) >= max_lines:
            break
        if used[max(0, k - 5): k + 6].any():
            continue
        used[k] = True
        # parabolic refinement in log power
        if 0 < k < spec.shape[0] - 1:
            a, b, c = np.log(spec[k - 1: k + 2] + 1e-300)
            den = a - 2 * b + c
            delta = 0.5 * (a - c) / den if den != 0 else 0.0
        else:
            delta = 0.0
        f = float((k + np.clip(delta, -0.5, 0.5)) * rate_hz / n)
        m_bins = ratio.shape[0]
        lines.append(Line(f, float(ratio[k]), float(min(1.0, m_bins * np.exp(-ratio[k])))))
    return lines


def _local_median(x: np.ndarray, width: int) -> np.ndarray:
    # median over a sliding window, computed on a decimated grid for speed
    n = x.shape[0]
    step = max(1, width // 4)
    centres = np.arange(0, n, step)
    half = width // 2
    meds = np.array([np.median(x[max(0, c - half): c + half + 1]) for c in centres])
    return np.interp(np.arange(n), centres, meds)


# --------------------------------------------------------------------------- changepoints


def changepoints(x: np.ndarray, t_s: np.ndarray, max_points: int = 6,
                 min_size: int = 10) -> list[float]:
    """Binary segmentation on the mean (CUSUM), scaled by a robust noise estimate.

    Returns change times (s). A split is kept if its standardised CUSUM exceeds
    ``sqrt(2 log n) + 3`` with the noise from the median absolute first difference.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n < 2 * min_size:
        return []
    sigma = 1.4826 * np.median(np.abs(np.diff(x))) / np.sqrt(2.0)
    if sigma <= 0:
        return []
    thr = np.sqrt(2 * np.log(n)) + 3.0
    out: list[int] = []
    stack = [(0, n)]
    while stack and len(out) < max_points:
        lo, hi = stack.pop()
        seg = x[lo:hi]
        m = seg.shape[0]
        if m < 2 * min_size:
            continue
        c = np.cumsum(seg - seg.mean())[min_size - 1: m - min_size]
        k = np.arange(min_size, m - min_size + 1)
        stat = np.abs(c) / (sigma * np.sqrt(k * (m - k) / m))
        j = int(np.argmax(stat))
        if stat[j] < thr:
            continue
        split = lo + int(k[j])
        out.append(split)
        stack.extend([(lo, split), (split, hi)])
    return sorted(float(t_s[i]) for i in out)
