"""Overlapping Allan deviation with EDF confidence intervals, IEEE Std 952 five-term fit.

- :func:`allan_deviation` — overlapping ADEV of rate samples (cumulative-sum phase, one
  vectorised second difference per cluster size), noise identification by the lag-1
  autocorrelation (Riley & Greenhall, 2004), equivalent degrees of freedom by Greenhall &
  Riley's algorithm (PTTI 2003, as used by Stable32) and chi-squared intervals (NIST SP 1065
  eq. 45).
- :func:`fit_ieee952` — the five-term model of IEEE Std 952-1997 Annex C (eq. C.14)
  σ²(τ) = 3Q²/τ² + N²/τ + (2 ln2/π)B² + K²τ/3 + R²τ²/2, fitted by non-negative weighted least
  squares on the Allan *variance* with weights from the EDF (iteratively reweighted on the
  model, so the weighting does not favour low estimates), each term reported with its 68 %
  interval, or flagged with the reason the data cannot support it.
- :class:`StreamingAllan` — the streaming twin of :func:`allan_deviation` (same ADEV).
- :func:`kalibr_imu_yaml` — Kalibr ``imu.yaml`` noise densities / random walks (SI).

Units: rates in deg/h (PHYSICS.md), τ in s; terms named as PHYSICS.md (``q_urad``,
``arw_deg_rt_h``, ``bi_dph``, ``rrw_dph_rt_h``, ``ramp_dph_per_h``).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.jit import njit

#: 1-sigma two-sided confidence (Stable32 "Confidence Factor = 0.683").
ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
_J_MAX = 100  # Greenhall & Riley's summation limit
#: ADEV floor of flicker noise per unit B: sqrt(2 ln 2 / π) ≈ 0.664 (IEEE Std 952 eq. C.14)
BI_FLOOR_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
#: largest cluster size for taus='all' (its cost is O(N·m_max))
ALL_TAUS_MAX = 100_000
#: records at least this long run the per-τ kernels in two threads (results unchanged)
PARALLEL_MIN_SAMPLES = 1 << 20


@dataclass
class AllanResult:
    """Overlapping Allan deviation.

    Attributes
    ----------
    tau_s : (K,) cluster times, s.
    adev : (K,) overlapping Allan deviation, units of the input (deg/h for rates).
    ci_low, ci_high : (K,) confidence interval bounds (``confidence``, default 68.3 %).
    n : (K,) number of second differences averaged (Stable32's ``#``).
    m : (K,) cluster sizes (averaging factors), samples.
    edf : (K,) equivalent degrees of freedom.
    alpha : (K,) identified power-law noise exponent of the frequency (rate) PSD.
    rate_hz : sample rate, Hz.
    n_samples : number of rate samples.
    """

    tau_s: np.ndarray
    adev: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    n: np.ndarray
    m: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    edf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    alpha: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    rate_hz: float = 1.0
    n_samples: int = 0
    confidence: float = ONE_SIGMA


# ---------------------------------------------------------------------------------------------
# tau selection


def cluster_sizes(n_phase: int, taus='octave') -> np.ndarray:
    """Cluster sizes m for ``n_phase`` phase points (``n_phase − 1`` rate samples).

    ``'octave'``: 1, 2, 4, …; ``'decade'``: 1, 2, 4, 10, 20, 40, …; ``'all'``: every m;
    an int K: K log-spaced unique sizes; or an explicit sequence of sizes. Sizes with fewer
    than one second difference (m > (n_phase − 1)/2) are dropped.
    """
    m_max = (n_phase - 1) // 2
    if m_max < 1:
        raise ConfigError(f'Allan deviation needs at least 3 samples, got {n_phase - 1}')
    if isinstance(taus, str):
        if taus == 'octave':
            m = 2 ** np.arange(int(math.floor(math.log2(m_max))) + 1)
        elif taus == 'decade':
            dec = 10 ** np.arange(int(math.floor(math.log10(m_max))) + 1)
            m = np.concatenate([dec, 2 * dec, 4 * dec])
        elif taus == 'all':
            if m_max > ALL_TAUS_MAX:
                raise ConfigError(f"taus='all' on {n_phase - 1} samples means {m_max} cluster "
                                  'sizes, O(N) each: use a count of log-spaced taus (e.g. 200) '
                                  f"or 'octave'; 'all' is for records up to "
                                  f'{2 * ALL_TAUS_MAX} samples')
            m = np.arange(1, m_max + 1)
        else:
            try:
                return cluster_sizes(n_phase, int(taus))
            except ValueError:
                raise ConfigError(f"taus must be 'octave', 'decade', 'all' or a count, "
                                  f'got {taus!r}') from None
    elif isinstance(taus, int | np.integer):
        if taus < 1:
            raise ConfigError(f'tau count must be >= 1, got {taus}')
        m = np.unique(np.round(np.logspace(0, math.log10(m_max), int(taus))).astype(np.int64))
    else:
        if np.ndim(taus) == 0:  # a float is not a count: say which was meant
            raise ConfigError(f'taus {taus!r}: give a count of log-spaced taus as an int, or '
                              'cluster sizes as a sequence of ints')
        raw = np.asarray(taus, dtype=np.float64).reshape(-1)
        if raw.size == 0:  # none asked for (a caller's filter left none): none computed
            return np.zeros(0, dtype=np.int64)
        if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
            raise ConfigError(f'cluster sizes must be whole numbers of samples, got '
                              f'{raw.tolist()[:8]}')
        m = raw.astype(np.int64)
        if np.any(m < 1):
            raise ConfigError('cluster sizes must be >= 1')
        if not np.any(m <= m_max):
            raise ConfigError(f'every cluster size is above {m_max}, the largest with a '
                              f'second difference on {n_phase - 1} samples')
    m = np.unique(np.asarray(m, dtype=np.int64))
    return m[m <= m_max]


# ---------------------------------------------------------------------------------------------
# noise identification and EDF


def _lag1_acf(x: np.ndarray) -> float:
    d = x - x.mean()
    den = float(np.dot(d, d))
    return float(np.dot(d[:-1], d[1:]) / den) if den > 0 else 0.0


def _detrend(x: np.ndarray, deg: int) -> np.ndarray:
    """Residual of the least-squares polynomial of degree ``deg`` (normal equations on a
    centred, scaled abscissa; the same residual as ``np.polyfit``, a few passes over x)."""
    n = x.shape[0]
    t = np.arange(n, dtype=np.float64)
    t -= (n - 1) / 2.0
    t /= max(1.0, (n - 1) / 2.0)
    powers = [np.ones(n)] + [t ** k for k in range(1, deg + 1)]
    gram = np.array([[float(np.dot(a, b)) for b in powers] for a in powers])
    rhs = np.array([float(np.dot(a, x)) for a in powers])
    coef = np.linalg.solve(gram, rhs)
    fit = coef[0] + sum(c * p for c, p in zip(coef[1:], powers[1:], strict=True))
    return x - fit


def noise_id_phase(x: np.ndarray, m: int, dmax: int = 2) -> int | None:
    """Power-law exponent α by lag-1 autocorrelation (Riley & Greenhall 2004).

    Phase decimated by m, quadratic trend removed, differenced until ρ = r₁/(1 + r₁) < 0.25
    (or d = dmax); α = −round(2ρ) − 2d + 2. Returns None with fewer than 30 points (Stable32
    then uses the B1 ratio, not implemented: callers carry the previous α forward).
    """
    if (x.shape[0] + m - 1) // m < 30:
        return None
    return int(_noise_id_nb(np.ascontiguousarray(x, dtype=np.float64), int(m), int(dmax)))


#: A rise of the identified α with τ (toward white PM: a larger EDF, narrower intervals) is
#: taken only from this many decimated points; below, the α of the shorter τ is carried.
#: On 30 points the lag-1 rule takes white FM (α = 0) for α = 1 or 2 in 27 % of draws
#: (13 % α = 2, whose EDF is thousands where white FM's is a few); on 100 points 3.5 %,
#: none of them α = 2 (4000 random walks, ``tests/test_allan.py``).
ALPHA_RISE_MIN_POINTS = 100


def carried_alpha(ids, n_points) -> np.ndarray:
    """α per τ from the identifications ``ids`` (None: not identified) on ``n_points``
    decimated points each, shortest τ first.

    A missing identification carries the previous α forward (Stable32 would use the B1
    ratio there, not implemented); so does one that rises above the previous α on fewer
    than :data:`ALPHA_RISE_MIN_POINTS` points: noise of a longer τ is not whiter than that
    of a shorter one in a gyro's rate, and the lag-1 rule's misidentifications on few
    points are toward the whiter types whose EDF is the largest (an interval of ±0.4 % at a
    τ of a fifth of the record, found on white noise). A fall (redder noise, a smaller EDF,
    wider intervals) is taken as identified.
    """
    alpha = np.empty(len(ids), dtype=np.int64)
    last = 0
    for k, a in enumerate(ids):
        if a is not None and (k == 0 or a <= last or n_points[k] >= ALPHA_RISE_MIN_POINTS):
            last = a
        alpha[k] = last
    return alpha


def noise_id_phase_numpy(x: np.ndarray, m: int, dmax: int = 2) -> int | None:
    """Reference implementation of :func:`noise_id_phase` (plain numpy)."""
    z = np.asarray(x[::m], dtype=np.float64)
    if z.shape[0] < 30:
        return None
    z = _detrend(z, 2)
    d = 0
    while True:
        r1 = _lag1_acf(z)
        rho = r1 / (1.0 + r1)
        if rho < 0.25 or d >= dmax:
            return int(-np.round(2.0 * rho) - 2 * d) + 2
        z = np.diff(z)
        d += 1


@njit(cache=True, nogil=True)
def _noise_id_nb(x, m, dmax):  # pragma: no cover - compiled
    n = (x.shape[0] + m - 1) // m
    z = np.empty(n)
    for i in range(n):
        z[i] = x[i * m]
    return _noise_id_core(z, dmax)


@njit(cache=True, nogil=True)
def _noise_id_core(z, dmax):  # pragma: no cover - compiled
    """Riley & Greenhall's identification on ``z`` (overwritten: detrended, differenced)."""
    n = z.shape[0]
    half = max(1.0, (n - 1) / 2.0)
    gram = np.zeros((3, 3))
    rhs = np.zeros(3)
    for i in range(n):
        t = (i - (n - 1) / 2.0) / half
        p1, p2 = t, t * t
        gram[0, 0] += 1.0
        gram[0, 1] += p1
        gram[0, 2] += p2
        gram[1, 2] += p1 * p2
        gram[2, 2] += p2 * p2
        rhs[0] += z[i]
        rhs[1] += p1 * z[i]
        rhs[2] += p2 * z[i]
    gram[1, 0] = gram[0, 1]
    gram[1, 1] = gram[0, 2]
    gram[2, 0] = gram[0, 2]
    gram[2, 1] = gram[1, 2]
    c = np.linalg.solve(gram, rhs)
    for i in range(n):
        t = (i - (n - 1) / 2.0) / half
        z[i] -= c[0] + c[1] * t + c[2] * t * t
    d = 0
    while True:
        mu = 0.0
        for i in range(n):
            mu += z[i]
        mu /= n
        num = 0.0
        den = 0.0
        for i in range(n):
            den += (z[i] - mu) * (z[i] - mu)
        for i in range(n - 1):
            num += (z[i] - mu) * (z[i + 1] - mu)
        r1 = num / den if den > 0 else 0.0
        rho = r1 / (1.0 + r1)
        if rho < 0.25 or d >= dmax:
            return int(-np.round(2.0 * rho) - 2 * d) + 2
        for i in range(n - 1):
            z[i] = z[i + 1] - z[i]
        n -= 1
        d += 1


def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    t = np.abs(np.asarray(t, dtype=np.float64))
    if alpha % 2 == 0:  # |t|^(3 - alpha), sign for alpha = 2
        out = t ** (3 - alpha)
        return -out if alpha == 2 else out
    with np.errstate(divide='ignore', invalid='ignore'):
        out = t ** (3 - alpha) * np.log(t)
    return np.where(t == 0, 0.0, out)


def _sx(t, f, alpha):
    if math.isinf(f):
        return _sw(t, alpha + 2)
    return f * f * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / f, alpha) - _sw(t + 1.0 / f, alpha))


def _sz(t, f, alpha):  # d = 2 (Allan)
    t = np.asarray(t, dtype=np.float64)
    return (6.0 * _sx(t, f, alpha) - 4.0 * (_sx(t - 1.0, f, alpha) + _sx(t + 1.0, f, alpha))
            + _sx(t - 2.0, f, alpha) + _sx(t + 2.0, f, alpha))


def _basic_sum(j_n, m_n, s, f, alpha):
    """Greenhall & Riley eq. 10, vectorised over j."""
    j = np.arange(1, int(j_n), dtype=np.float64)
    total = float(_sz(0.0, f, alpha)) ** 2
    total += (1.0 - j_n / m_n) * float(_sz(j_n / s, f, alpha)) ** 2
    if j.size:
        total += float(np.sum(2.0 * (1.0 - j / m_n) * _sz(j / s, f, alpha) ** 2))
    return total


#: Greenhall & Riley (2003), table 2, d = 2 (Allan): (a0, a1) by alpha, for J > 100, r > 3
_TABLE2_D2 = {1: (790.0, 410.0), 0: (2.0 / 3.0, 1.0 / 3.0), -1: (0.852, 0.375),
              -2: (1.079, 0.368)}
#: table 3, d = 2, alpha = 1: sz(0, m, 1) ≈ b0 + b1·ln m
_TABLE3_D2 = (15.23, 12.0)


def edf_oadev(alpha: int, m: int, n_phase: int) -> float:
    """EDF of the overlapping Allan variance (Greenhall & Riley, PTTI 2003; d = 2, F = S = m).

    The published algorithm with its tables 2 and 3 for d = 2 (as Stable32). White PM
    (α = 2) with ⌈r⌉ ≤ 2, where the paper gives no closed form, falls back to M/2.
    """
    d = 2
    alpha = int(min(2, max(-2, alpha)))
    m = int(m)
    length = 1 + m * d  # L = m/F + m d
    big_m = 1 + math.floor(m * (n_phase - length) / m)
    if big_m < 1:
        return 1.0
    s = m
    j_n = min(big_m, (d + 1) * s)
    r = big_m / s
    if alpha == 2:  # case 4
        if math.ceil(r) <= d:
            return max(1.0, float(big_m) / 2.0)  # no closed form: conservative
        from scipy.special import binom  # imported here: scipy costs 0.2 s at replay start

        a0 = binom(4 * d, 2 * d) / binom(2 * d, d) ** 2
        return 1.0 / ((a0 - d / 2.0 / r) / big_m)
    if alpha == 1:  # case 3
        f = float(m)
        if j_n <= _J_MAX:
            inv = _basic_sum(j_n, big_m, s, f, 1) / (float(_sz(0.0, f, 1)) ** 2 * big_m)
        else:
            b0, b1 = _TABLE3_D2
            norm = (b0 + b1 * math.log(m)) ** 2
            if r > d + 1:
                a0, a1 = _TABLE2_D2[1]
                inv = (a0 - a1 / r) / (norm * r)
            else:
                m2 = _J_MAX / r
                inv = _basic_sum(_J_MAX, _J_MAX, m2, m2, 1) / (norm * _J_MAX)
        return 1.0 / inv
    # case 2: alpha <= 0
    if j_n <= _J_MAX:
        f = float(m) if m * (d + 1) <= _J_MAX else math.inf
        inv = _basic_sum(j_n, big_m, s, f, alpha) / (float(_sz(0.0, f, alpha)) ** 2 * big_m)
    elif r > d + 1:
        a0, a1 = _TABLE2_D2[alpha]
        inv = (a0 - a1 / r) / r
    else:
        s2 = _J_MAX / r
        inv = _basic_sum(_J_MAX, _J_MAX, s2, math.inf, alpha) / (
            float(_sz(0.0, math.inf, alpha)) ** 2 * _J_MAX)
    return 1.0 / inv


def chi2_interval(dev, edf, confidence: float = ONE_SIGMA):
    """(low, high) deviation bounds: σ²·edf/χ²_{1−p/2}, σ²·edf/χ²_{p/2} (NIST SP 1065 eq. 45)."""
    dev = np.asarray(dev, dtype=np.float64)
    edf = np.asarray(edf, dtype=np.float64)
    p = (1.0 - confidence) / 2.0
    # chi2.ppf(q, edf) = chdtri(edf, 1 - q) (inverse survival function; scipy.special only)
    from scipy.special import chdtri  # imported here: scipy costs 0.2 s at replay start

    low = dev * np.sqrt(edf / chdtri(edf, p))
    high = dev * np.sqrt(edf / chdtri(edf, 1.0 - p))
    return low, high


def nnls_small(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact non-negative least squares for a few columns: the best of all 2^k supports."""
    k = a.shape[1]
    best, best_cost = np.zeros(k), float(np.dot(b, b))
    for mask in range(1, 1 << k):
        cols = [j for j in range(k) if mask >> j & 1]
        sol, *_ = np.linalg.lstsq(a[:, cols], b, rcond=None)
        if np.any(sol < 0):
            continue
        r = b - a[:, cols] @ sol
        cost = float(np.dot(r, r))
        if cost < best_cost * (1 - 1e-12):
            best_cost = cost
            best = np.zeros(k)
            best[cols] = sol
    return best


# ---------------------------------------------------------------------------------------------
# ADEV


def second_difference_sums_numpy(x: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Reference: Σᵢ (x_{i+2m} − 2x_{i+m} + xᵢ)² for each m (one vectorised pass per m)."""
    n = x.shape[0]
    out = np.empty(ms.shape[0])
    for k, m in enumerate(ms):
        dd = x[2 * m:] - 2.0 * x[m:n - m] + x[:n - 2 * m]
        out[k] = float(np.dot(dd, dd))
    return out


@njit(cache=True, nogil=True)
def _second_difference_sums_nb(x, ms):  # pragma: no cover - compiled
    n = x.shape[0]
    out = np.empty(ms.shape[0])
    for k in range(ms.shape[0]):
        m = ms[k]
        acc = 0.0
        for i in range(n - 2 * m):
            d = x[i + 2 * m] - 2.0 * x[i + m] + x[i]
            acc += d * d
        out[k] = acc
    return out


def second_difference_sums(x: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Σ of squared second differences per cluster size: compiled kernel (numba), one pass
    per m without temporaries; agrees with :func:`second_difference_sums_numpy` to 1e-12."""
    return _second_difference_sums_nb(np.ascontiguousarray(x, dtype=np.float64),
                                      np.ascontiguousarray(ms, dtype=np.int64))


def oadev_phase(x, rate_hz: float = 1.0, taus='octave', confidence: float = ONE_SIGMA,
                *, overwrite_x: bool = False) -> AllanResult:
    """Overlapping ADEV of phase (integrated) data ``x``; see :func:`allan_deviation`.

    σ²(mτ₀) = Σᵢ (x_{i+2m} − 2x_{i+m} + xᵢ)² / (2 m²τ₀² (N − 2m)) (IEEE Std 952 eq. C.5, the
    overlapping estimator), i = 0 … N−2m−1 over the N phase points.

    ``overwrite_x``: ``x`` (contiguous float64) may be destroyed; the noise identification
    at m = 1 then works in ``x`` itself, last, instead of in a copy (8 B per sample less at
    the peak; the same result).
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(x)):
        raise ConfigError('Allan deviation input contains non-finite values')
    _check_rate_and_confidence(rate_hz, confidence)
    tau0 = 1.0 / float(rate_hz)
    n_phase = x.shape[0]
    ms = cluster_sizes(n_phase, taus)
    counts = n_phase - 2 * ms
    in_place = (overwrite_x and ms.shape[0] and int(ms[0]) == 1 and x.flags.c_contiguous
                and x.flags.writeable and n_phase >= 30)
    id_ms = ms[1:] if in_place else ms
    workers = min(2, os.cpu_count() or 1) if n_phase >= PARALLEL_MIN_SAMPLES else 1
    if workers > 1:  # compiled kernels release the GIL: two threads, the same numbers
        from concurrent.futures import ThreadPoolExecutor

        xc = np.ascontiguousarray(x)
        with ThreadPoolExecutor(max_workers=workers) as pool:
            halves = [pool.submit(second_difference_sums, xc, ms[j::2]) for j in (0, 1)]
            futs = [pool.submit(noise_id_phase, xc, int(m)) for m in id_ms]
            sums = np.empty(ms.shape[0])
            for j, fut in enumerate(halves):
                sums[j::2] = fut.result()
            ids = [f.result() for f in futs]
    else:
        sums = second_difference_sums(x, ms)
        ids = [noise_id_phase(x, int(m)) for m in id_ms]
    adev = np.sqrt(sums / (2.0 * (ms * tau0) ** 2 * counts))
    if in_place:  # m = 1 last, on x itself (nothing reads x after this)
        ids.insert(0, int(_noise_id_core(x, 2)))
    alpha = carried_alpha(ids, (n_phase + ms - 1) // ms)
    edf = np.array([edf_oadev(int(a), int(m), n_phase) for a, m in zip(alpha, ms, strict=True)])
    low, high = chi2_interval(adev, edf, confidence)
    return AllanResult(ms * tau0, adev, low, high, counts.astype(np.int64), ms, edf, alpha,
                       float(rate_hz), n_phase - 1, confidence)


def _check_rate_and_confidence(rate_hz: float, confidence: float) -> None:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f'rate_hz must be finite and > 0, got {rate_hz}')
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f'confidence must be a fraction in (0, 1), e.g. 0.95, got '
                          f'{confidence}')


def _one_series(rate) -> np.ndarray:
    """``rate`` as (N,): a column or a row is one series; (N, k) with k > 1 is refused (it
    would interleave the axes: :func:`allan_deviation_columns` takes it)."""
    y = np.asarray(rate, dtype=np.float64)
    if sum(d > 1 for d in y.shape) > 1:
        raise ConfigError(f'the Allan deviation of one series needs rate (N,), got shape '
                          f'{y.shape} (allan_deviation_columns takes (N, k), one per column)')
    return y.reshape(-1)


def allan_deviation(rate, rate_hz: float, taus='octave', confidence: float = ONE_SIGMA
                    ) -> AllanResult:
    """Overlapping Allan deviation of rate samples (e.g. gyro rate in deg/h).

    Parameters
    ----------
    rate : (N,) rate samples (uniformly sampled).
    rate_hz : sample rate, Hz.
    taus : ``'octave'`` | ``'decade'`` | ``'all'`` | int (count of log-spaced τ) | sizes.
    confidence : two-sided confidence of the intervals (default 68.3 %, Stable32).

    Returns
    -------
    AllanResult

    Notes
    -----
    The phase x = [0, cumsum(y − ȳ)]/f_s (the mean is removed first: it does not change the
    ADEV but keeps the cumulative sum precise over 10⁷ samples); each τ is one vectorised
    second difference of x, O(N) (IEEE Std 952-1997 Annex C, eq. C.5).
    """
    y = _one_series(rate)
    _check_rate_and_confidence(rate_hz, confidence)
    if y.shape[0] < 3:
        raise ConfigError(f'Allan deviation needs at least 3 samples, got {y.shape[0]}')
    if not np.all(np.isfinite(y)):
        raise ConfigError('Allan deviation input contains non-finite values')
    x = np.empty(y.shape[0] + 1)
    x[1:] = y
    return oadev_phase(rate_to_phase_inplace(x, rate_hz), rate_hz, taus, confidence)


def rate_to_phase_inplace(buf: np.ndarray, rate_hz: float) -> np.ndarray:
    """Turn ``buf[1:]`` (N rate samples) into the N + 1 phase points of
    :func:`allan_deviation`, in place: x = [0, cumsum(y − ȳ)]/f_s, no temporary array.

    The result is bit-identical to ``np.cumsum(y - y.mean()) / rate_hz`` (the same mean,
    pairwise, and the same sequential sum and division); long records (28.8 M samples for
    8 h at 1 kHz) need one buffer of 8 B per sample instead of three.
    """
    if not rate_hz > 0:
        raise ConfigError(f'rate_hz must be > 0, got {rate_hz}')
    if buf.ndim != 1 or buf.dtype != np.float64 or not buf.flags.c_contiguous:
        raise ValueError('buf must be a contiguous 1-D float64 array')
    mu = float(buf[1:].mean())
    _phase_inplace_nb(buf, mu, float(rate_hz))
    return buf


@njit(cache=True, nogil=True)
def _phase_inplace_nb(x, mu, rate_hz):  # pragma: no cover - compiled
    c = 0.0
    x[0] = 0.0
    for i in range(1, x.shape[0]):
        c += x[i] - mu
        x[i] = c / rate_hz


def allan_deviation_columns(x, rate_hz: float, taus='octave', confidence: float = ONE_SIGMA
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`allan_deviation` of every column of ``x`` on one τ grid.

    Parameters
    ----------
    x : (N,) or (N, k) rate samples, any unit.
    rate_hz : sample rate, Hz.
    taus, confidence : as :func:`allan_deviation`.

    Returns
    -------
    (tau_s, adev, ci_low, ci_high) : (K,) s and (K, k) — or (K,) for a 1-D ``x`` — in the
    units of ``x`` (chi-square intervals at ``confidence``).
    """
    x = np.asarray(x, dtype=np.float64)
    cols = x.reshape(x.shape[0], -1)
    res = [allan_deviation(cols[:, i], rate_hz, taus, confidence) for i in range(cols.shape[1])]
    stack = [np.column_stack([getattr(r, f) for r in res])
             for f in ('adev', 'ci_low', 'ci_high')]
    if x.ndim == 1:
        stack = [v[:, 0] for v in stack]
    return res[0].tau_s, stack[0], stack[1], stack[2]


class StreamingAllan:
    """Streaming twin of :func:`allan_deviation`: the same overlapping ADEV, chunk by chunk.

    Keeps the running phase and its last 2·m_max values, and per cluster size the running
    sum of squared second differences, so memory is O(m_max) whatever the record length.
    ADEV and counts equal the batch result (to rounding: the batch removes the global mean
    before the cumulative sum, the twin the first chunk's mean). Noise identification needs
    the whole record, so the twin's intervals take α from the local ADEV slope
    (μ = d ln σ²/d ln τ, α = −μ − 1, white PM for μ ≤ −1.5), an approximation of the batch
    lag-1 ACF identification.

    Parameters
    ----------
    rate_hz : sample rate, Hz.
    cluster_sizes : cluster sizes m (samples), e.g. ``cluster_sizes(n + 1, 'octave')``.
    """

    def __init__(self, rate_hz: float, cluster_sizes, confidence: float = ONE_SIGMA) -> None:
        if not rate_hz > 0:
            raise ConfigError(f'rate_hz must be > 0, got {rate_hz}')
        self.rate_hz = float(rate_hz)
        self.m = np.unique(np.asarray(cluster_sizes, dtype=np.int64).reshape(-1))
        if self.m.size == 0 or self.m[0] < 1:
            raise ConfigError('cluster sizes must be >= 1')
        self.confidence = confidence
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        self.n_samples = 0
        self.offset: float | None = None
        self._tail = np.zeros(1)  # phase, starting at x0 = 0
        self._sums = np.zeros(self.m.shape[0])

    def update(self, rate) -> None:
        """Append rate samples (same units as the batch input)."""
        y = _one_series(rate)
        if y.size == 0:
            return
        if not np.all(np.isfinite(y)):
            raise ConfigError('Allan deviation input contains non-finite values')
        if self.offset is None:
            self.offset = float(y.mean())
        x_new = self._tail[-1] + np.cumsum(y - self.offset) / self.rate_hz
        x = np.concatenate([self._tail, x_new])
        t = self._tail.shape[0]
        for k, m in enumerate(self.m):
            start = max(0, t - 2 * int(m))  # second differences ending in the new part
            if x.shape[0] - start > 2 * m:
                self._sums[k] += second_difference_sums(x[start:], self.m[k:k + 1])[0]
        self._tail = x[-(2 * int(self.m[-1]) + 1):]
        self.n_samples += y.size

    def result(self) -> AllanResult:
        """ADEV at the cluster sizes with at least one second difference so far."""
        n_phase = self.n_samples + 1
        ok = n_phase - 2 * self.m >= 1
        ms = self.m[ok]
        if ms.size == 0:
            raise ConfigError('not enough samples for any cluster size yet')
        counts = n_phase - 2 * ms
        tau0 = 1.0 / self.rate_hz
        adev = np.sqrt(self._sums[ok] / (2.0 * (ms * tau0) ** 2 * counts))
        tau = ms * tau0
        if ms.size > 1:
            mu = np.gradient(np.log(np.maximum(adev, 1e-300) ** 2), np.log(tau))
        else:
            mu = np.array([-1.0])
        alpha = np.where(mu <= -1.5, 2, np.clip(np.round(-mu - 1.0), -2, 0)).astype(np.int64)
        edf = np.array([edf_oadev(int(a), int(m), n_phase) for a, m in zip(alpha, ms,
                                                                          strict=True)])
        low, high = chi2_interval(adev, edf, self.confidence)
        return AllanResult(tau, adev, low, high, counts.astype(np.int64), ms, edf, alpha,
                           self.rate_hz, self.n_samples, self.confidence)


# ---------------------------------------------------------------------------------------------
# IEEE Std 952 five-term fit

#: (PHYSICS.md name, unit, slope of ADEV, design column of AVAR in (deg/h)², τ in s)
_TERMS = (
    ('q_urad', 'urad', -1.0),
    ('arw_deg_rt_h', 'deg/sqrt(h)', -0.5),
    ('bi_dph', 'deg/h', 0.0),
    ('rrw_dph_rt_h', '(deg/h)/sqrt(h)', 0.5),
    ('ramp_dph_per_h', '(deg/h)/h', 1.0),
)
#: coefficient per PHYSICS unit converting to the AVAR design: AVAR = Σ (scale·p)² g(τ)
_SCALE = (1e-6 * DPH_PER_RADPS, 60.0, 1.0, 1.0 / 60.0, 1.0 / 3600.0)
TERM_NAMES = tuple(t[0] for t in _TERMS)


def _design(tau: np.ndarray) -> np.ndarray:
    c_b = 2.0 * math.log(2.0) / math.pi
    return np.column_stack([3.0 / tau ** 2, 1.0 / tau, np.full_like(tau, c_b), tau / 3.0,
                            tau ** 2 / 2.0])


def ieee952_avar(tau_s, params: dict) -> np.ndarray:
    """Model AVAR (deg/h)² of the five terms (missing or None terms are zero)."""
    tau = np.asarray(tau_s, dtype=np.float64)
    c = np.array([(s * (params.get(n) or 0.0)) ** 2 for n, s in zip(TERM_NAMES, _SCALE,
                                                                       strict=True)])
    return _design(tau) @ c


@dataclass
class Ieee952Fit:
    """Five-term fit: per term value, interval, support flag and reason (JSON-ready)."""

    terms: dict[str, dict]
    tau_s: np.ndarray
    model_adev: np.ndarray
    readoff: dict = field(default_factory=dict)

    def value(self, name: str) -> float | None:
        return self.terms[name]['value']

    def to_dict(self) -> dict:
        return {'terms': self.terms,
                'model_adev_dph': [float(v) for v in self.model_adev],
                'readoff': self.readoff,
                'method': 'IEEE Std 952-1997 eq. C.14; NNLS on AVAR weighted by EDF '
                          '(IRLS on the model); 68.3 % intervals'}


def fit_ieee952(result: AllanResult, min_significance: float = 2.0,
                dominance: float = 0.5) -> Ieee952Fit:
    """Fit σ²(τ) = 3Q²/τ² + N²/τ + (2 ln2/π)B² + K²τ/3 + R²τ²/2 (IEEE Std 952 eq. C.14).

    The squared coefficients c ≥ 0 are found by non-negative least squares on the AVAR with
    weights w = edf/(2·model²) (the variance of an AVAR estimate is 2σ⁴/edf), iterated on the
    model (three passes; the first uses the estimates). A term is *supported* when its slope
    region is reached — it contributes at least ``dominance`` of the model AVAR at some
    measured τ — and it is significant, c/sd(c) ≥ ``min_significance``; otherwise its
    ``value`` is None, with the ``reason`` and a 95 % ``upper_bound``. Intervals (68.3 %) come
    from the weighted LS covariance of c and are mapped through the square root.
    """
    tau = np.asarray(result.tau_s, dtype=np.float64)
    avar = np.asarray(result.adev, dtype=np.float64) ** 2
    edf = np.maximum(np.asarray(result.edf, dtype=np.float64), 1.0)
    ok = np.isfinite(avar) & (avar > 0)
    tau, avar, edf = tau[ok], avar[ok], edf[ok]
    if tau.shape[0] < 2:
        raise ConfigError('the IEEE 952 fit needs at least 2 Allan-variance points')
    design = _design(tau)
    model = avar.copy()
    c = np.zeros(5)
    for _ in range(4):
        w = np.sqrt(edf / 2.0) / np.maximum(model, 1e-300)
        # column scaling for conditioning
        cs = np.linalg.norm(design * w[:, None], axis=0)
        cs[cs == 0] = 1.0
        sol = nnls_small(design * w[:, None] / cs, avar * w)
        c = sol / cs
        new = design @ c
        if np.all(new > 0):
            model = new
    w2 = (edf / 2.0) / model ** 2
    active = c > 0
    cov = np.full((5, 5), np.nan)
    if np.any(active):
        a = design[:, active]
        info = (a * w2[:, None]).T @ a
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            try:
                cov_a = np.linalg.pinv(info)
            except np.linalg.LinAlgError:
                cov_a = np.full((active.sum(), active.sum()), np.nan)
        idx = np.flatnonzero(active)
        cov[np.ix_(idx, idx)] = cov_a
    # an inactive term's bound: its marginal information alone
    contrib = design * c
    share = contrib / np.maximum(model, 1e-300)[:, None]
    terms: dict[str, dict] = {}
    for j, (name, unit, slope) in enumerate(_TERMS):
        scale = _SCALE[j]
        if active[j]:
            sd = math.sqrt(max(cov[j, j], 0.0)) if np.isfinite(cov[j, j]) else math.inf
        else:
            sd = 1.0 / math.sqrt(float(np.sum(w2 * design[:, j] ** 2)))
        cj = float(c[j])
        reached = bool(np.any(share[:, j] >= dominance))
        significant = cj > 0 and sd < math.inf and cj >= min_significance * sd
        upper = math.sqrt(cj + 2.0 * sd) / scale if math.isfinite(sd) else None
        entry = {'unit': unit, 'adev_slope': slope, 'value': None, 'ci_low': None,
                 'ci_high': None, 'supported': False, 'reason': None,
                 'upper_bound_95': upper,
                 'estimate': math.sqrt(cj) / scale}
        if cj <= 0:
            entry['reason'] = 'fit gives zero: no evidence of this term in the measured taus'
        elif not reached:
            frac = float(share[:, j].max())
            entry['reason'] = (f'slope region not reached: the term never dominates for tau in '
                               f'[{tau[0]:.3g}, {tau[-1]:.3g}] s (max share {frac:.0%})')
        elif not significant:
            entry['reason'] = f'not significant: c/sd = {cj / sd:.2f} < {min_significance}'
        else:
            entry.update(value=math.sqrt(cj) / scale,
                         ci_low=math.sqrt(max(cj - sd, 0.0)) / scale,
                         ci_high=math.sqrt(cj + sd) / scale, supported=True)
        terms[name] = entry
    full_model = np.sqrt(np.maximum(_design(np.asarray(result.tau_s, dtype=np.float64)) @ c,
                                    0.0))
    return Ieee952Fit(terms, np.asarray(result.tau_s, dtype=np.float64), full_model,
                      readoff_values(result))


def readoff_values(result: AllanResult) -> dict:
    """Classical graphical read-offs (PHYSICS.md / IEEE Std 952 Annex C), for comparison
    with data sheets: N = ADEV(1 s)/60 (log-log interpolation, None outside the measured
    τ), B = min ADEV / 0.664 at ``tau_min_s``, K = ADEV(3 s)·60 (meaningful only where the
    +½ slope holds there; the fit terms say whether it does)."""
    tau = np.asarray(result.tau_s, dtype=np.float64)
    adev = np.asarray(result.adev, dtype=np.float64)
    ok = np.isfinite(adev) & (adev > 0)
    tau, adev = tau[ok], adev[ok]

    def at(t):
        if tau.size < 2 or not tau[0] <= t <= tau[-1]:
            return None
        return float(np.exp(np.interp(np.log(t), np.log(tau), np.log(adev))))

    n1, k3 = at(1.0), at(3.0)
    kmin = int(np.argmin(adev)) if adev.size else None
    return {
        'arw_deg_rt_h_at_1s': None if n1 is None else n1 / 60.0,
        'rrw_dph_rt_h_at_3s': None if k3 is None else k3 * 60.0,  # ADEV(3 s) = K/60
        'bi_dph_from_min': None if kmin is None else float(adev[kmin] / BI_FLOOR_FACTOR),
        'tau_min_s': None if kmin is None else float(tau[kmin]),
    }


# ---------------------------------------------------------------------------------------------
# Kalibr


def _kalibr_terms(fits, keys, factors, notes) -> dict:
    out = {}
    for key, name, factor in zip(keys, ('arw_deg_rt_h', 'rrw_dph_rt_h'), factors, strict=True):
        vals = []
        for fit in fits:
            term = fit.terms[name]
            if term['value'] is not None:
                vals.append(term['value'])
            elif term['upper_bound_95'] is not None:
                vals.append(term['upper_bound_95'])
                notes.append(f'{key}: {name} not supported by the data ({term["reason"]}); '
                             'its 95 % upper bound is used')
        out[key] = max(vals) * factor if vals else None
    return out


def kalibr_gyro_noise(fits: list[Ieee952Fit]) -> dict:
    """Kalibr gyroscope noise terms (SI) from per-axis fits: the largest over the axes.

    ``gyroscope_noise_density`` = N in rad/s/√Hz (N[°/√h]·(π/180)/60);
    ``gyroscope_random_walk`` = K in rad/s²/√Hz (K[(°/h)/√h]·(π/180)/3600/60).
    Unsupported terms use their 95 % upper bound (reported in ``notes``).
    """
    notes: list[str] = []
    out = _kalibr_terms(fits, ('gyroscope_noise_density', 'gyroscope_random_walk'),
                        (math.pi / 180.0 / 60.0, math.pi / 180.0 / 3600.0 / 60.0), notes)
    out['notes'] = notes
    return out


def kalibr_accel_noise(fits: list[Ieee952Fit]) -> dict:
    """Kalibr accelerometer terms from fits of accelerations *in m/s²* (not deg/h).

    The fit names its terms in gyro units; for an input in m/s² the white-noise coefficient
    is ``arw·60`` in m/s²·√s = m/s²/√Hz (``accelerometer_noise_density``) and the random walk
    ``rrw/60`` in m/s³/√Hz (``accelerometer_random_walk``).
    """
    notes: list[str] = []
    out = _kalibr_terms(fits, ('accelerometer_noise_density', 'accelerometer_random_walk'),
                        (60.0, 1.0 / 60.0), notes)
    out['notes'] = notes
    return out


def kalibr_imu_yaml(fits: list[Ieee952Fit], rate_hz: float, topic: str,
                    accel_fits: list[Ieee952Fit] | None = None) -> str:
    """Text of a Kalibr ``imu.yaml``; accelerometer entries when ``accel_fits`` are given
    (fits of the linear acceleration in m/s²), else null with a note."""
    noise = kalibr_gyro_noise(fits)
    acc = kalibr_accel_noise(accel_fits) if accel_fits else {
        'accelerometer_noise_density': None, 'accelerometer_random_walk': None,
        'notes': ['accelerometer terms not estimated (no usable linear acceleration)']}
    lines = ['# Kalibr IMU noise model from fogdc allan (IEEE Std 952 fits, largest over axes).']
    lines += [f'# note: {n}' for n in dict.fromkeys(acc['notes'] + noise['notes'])]

    def fmt(v):
        return 'null' if v is None else f'{v:.6e}'

    lines += [f'accelerometer_noise_density: {fmt(acc["accelerometer_noise_density"])}'
              '  # m/s^2/sqrt(Hz)',
              f'accelerometer_random_walk: {fmt(acc["accelerometer_random_walk"])}'
              '  # m/s^3/sqrt(Hz)',
              f'gyroscope_noise_density: {fmt(noise["gyroscope_noise_density"])}'
              '  # rad/s/sqrt(Hz)',
              f'gyroscope_random_walk: {fmt(noise["gyroscope_random_walk"])}'
              '  # rad/s^2/sqrt(Hz)',
              f'rostopic: {topic}', f'update_rate: {rate_hz:.6g}  # Hz', '']
    return '\n'.join(lines)
