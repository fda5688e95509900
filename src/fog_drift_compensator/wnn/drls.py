"""Per-weight recursive least squares with forgetting factor (DRLS), seed paper eq. (15).

For every output weight w_a of the wavelet network, with all other weights held at their
previous estimates (eq. 6), the scalar least-squares problem J = sum_j e^2(j) lam^(k-j)
(eq. 8) is solved recursively without any matrix operation:

    e(k)   = d(k) - sum_l w_l(k-1) h_l(k)                              (15c)
    U_a(k) = lam^-1 U_a(k-1) [1 + lam^-1 U_a(k-1) h_a^2(k)]^-1          (15b)
    w_a(k) = w_a(k-1) + U_a(k) h_a(k) e(k)                             (15a)

U_a = S_a^-1 is the inverse of the exponentially weighted excitation S_a = sum lam^(k-j) h_a^2.

Safety (not in the paper): with lam < 1 and an inactive wavelon (h_a = 0), (15b) gives
U_a(k) = lam^-k U_a(0), which overflows after ~ 700 / ln(1/lam) samples (a few thousand at
lam = 0.999 ... a few hundred at the paper's 0.63). Every U_a is therefore clipped to
``gain_limit`` after (15b): U_a(k) = min(U_a(k), gain_limit). A wavelon that becomes active
again after a long pause then takes a step of at most gain_limit h_a e.

Step normalisation (``normalised=True``, not in the paper): eq. (15) updates all weights
simultaneously with the same error, so the a-posteriori error is e(k) (1 - s(k)) with
s(k) = sum_a U_a(k) h_a^2(k). Each term is < 1, but with overlapping wavelons the sum
exceeds 2 and the recursion diverges (measured: the paper's own lam = 0.63 with 30 Mexican
hats overflows to NaN within 10^5 samples). With ``normalised=True`` the weight step is
divided by max(1, s(k)), which leaves eq. (15) untouched whenever s <= 1 and guarantees
|e+| <= |e| otherwise.

Two implementations: ``*_reference`` in plain numpy (the readable twin) and numba-compiled
kernels ``drls_run`` / ``train_batch``; a test checks they agree to 1e-12.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fog_drift_compensator.errors import ConfigError

DEFAULT_GAIN_LIMIT = 1.0e6


def check_forgetting_factor(lam: float) -> float:
    lam = float(lam)
    if not (0.0 < lam <= 1.0) or not np.isfinite(lam):
        raise ConfigError(f'forgetting_factor (lambda) must be in (0, 1], got {lam!r}')
    return lam


def check_gain(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0.0):
        raise ConfigError(f'{name} must be a finite number > 0, got {value!r}')
    return value


# --------------------------------------------------------------------------- reference (numpy)

def drls_update_reference(w: np.ndarray, U: np.ndarray, h: np.ndarray, d: float, lam: float,
                          gain_limit: float = DEFAULT_GAIN_LIMIT,
                          normalised: bool = False) -> float:
    """One step of eq. (15) for one output, in place on ``w`` (L,) and ``U`` (L,).

    Returns the a-priori error e(k) (15c). A non-finite h or d leaves the state untouched and
    returns NaN.
    """
    # sums taken left to right (cumsum) so the compiled twin reproduces them bit for bit
    e = d - float(np.cumsum(w * h)[-1])  # (15c) with w(k-1)
    if not np.isfinite(e):
        return float('nan')
    up = U * (1.0 / lam)
    U_new = up / (1.0 + up * h * h)  # (15b)
    np.minimum(U_new, gain_limit, out=U_new)  # bound, see module docstring
    if normalised:
        s = float(np.cumsum(U_new * h * h)[-1])
        if s > 1.0:
            e_step = e / s  # step divided by max(1, s)
            w += U_new * h * e_step
            U[:] = U_new
            return e
    w += U_new * h * e  # (15a) with U(k)
    U[:] = U_new
    return e


def drls_run_reference(H, d, w, U, lam, gain_limit=DEFAULT_GAIN_LIMIT, normalised=False):
    """Run eq. (15) over samples H (N, L), d (N,); updates w, U in place; returns e (N,)."""
    H = np.asarray(H, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    e = np.empty(H.shape[0])
    for k in range(H.shape[0]):
        e[k] = drls_update_reference(w, U, H[k], d[k], lam, gain_limit, normalised)
    return e


# ---------------------------------------------------------------------------- compiled kernels

@njit(cache=True, fastmath=False)
def _drls_step(w, U, h, d, lam, gain_limit, normalised):
    L = w.shape[0]
    y = 0.0
    for i in range(L):
        y += w[i] * h[i]
    e = d - y  # (15c); NaN/Inf anywhere in h or d makes e non-finite
    if not np.isfinite(e):
        return np.nan
    inv_lam = 1.0 / lam
    if normalised:
        s = 0.0
        for i in range(L):
            hi = h[i]
            up = U[i] * inv_lam
            un = up / (1.0 + up * hi * hi)  # (15b)
            if un > gain_limit:
                un = gain_limit
            U[i] = un
            s += un * hi * hi
        g = e / s if s > 1.0 else e
        for i in range(L):
            w[i] += U[i] * h[i] * g  # (15a), step divided by max(1, s)
    else:
        for i in range(L):
            hi = h[i]
            up = U[i] * inv_lam
            un = up / (1.0 + up * hi * hi)  # (15b)
            if un > gain_limit:
                un = gain_limit
            U[i] = un
            w[i] += un * hi * e  # (15a)
    return e


@njit(cache=True)
def drls_run(H, d, w, U, lam, gain_limit, normalised=False):
    """Compiled twin of :func:`drls_run_reference`."""
    n = H.shape[0]
    e = np.empty(n)
    for k in range(n):
        e[k] = _drls_step(w, U, H[k], d[k], lam, gain_limit, normalised)
    return e


@njit(cache=True)
def _train_epochs(H, d, w, U, lam, gain_limit, tol, max_epochs, d_rms, normalised):
    hist = np.full(max_epochs, np.nan)
    n = H.shape[0]
    for ep in range(max_epochs):
        s = 0.0
        for k in range(n):
            e = _drls_step(w, U, H[k], d[k], lam, gain_limit, normalised)
            if np.isfinite(e):
                s += e * e
            else:  # a non-finite sample or a diverged network: never 'converged'
                s = np.inf
        hist[ep] = np.sqrt(s / n) / d_rms
        if hist[ep] <= tol:
            return hist[:ep + 1]
    return hist


def train_batch(H, d, w=None, U=None, lam=0.63, initial_gain=1.0e3,
                gain_limit=DEFAULT_GAIN_LIMIT, tolerance=1e-3, max_epochs=50, normalised=False):
    """Batch training (paper section 5): epochs of eq. (15) until the training error
    RMS(e)/RMS(d) over an epoch is <= ``tolerance`` (paper: 0.001) or ``max_epochs``.

    Returns ``(w, U, history)`` where history holds the relative training error per epoch.
    """
    lam = check_forgetting_factor(lam)
    H = np.ascontiguousarray(H, dtype=np.float64)
    d = np.ascontiguousarray(d, dtype=np.float64).reshape(-1)
    if H.ndim != 2 or H.shape[0] != d.shape[0] or H.shape[0] < 1:
        raise ConfigError('train_batch needs H (N, L) and d (N,) with N >= 1')
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(d))):
        raise ConfigError('train_batch needs finite H and d (drop non-finite samples first)')
    L = H.shape[1]
    w = np.zeros(L) if w is None else np.array(w, dtype=np.float64)
    U = np.full(L, check_gain('initial_gain', initial_gain)) if U is None else np.array(U, float)
    d_rms = float(np.sqrt(np.mean(d * d))) or 1.0
    hist = _train_epochs(H, d, w, U, lam, check_gain('gain_limit', gain_limit),
                         float(tolerance), int(max_epochs), d_rms, bool(normalised))
    return w, U, hist


class DRLS:
    """Recursive estimator of the output weights of one wavelet network output (eq. 15).

    Attributes
    ----------
    w : (L,) output weights.
    U : (L,) per-weight gains U_a = S_a^-1.
    lam : forgetting factor lambda in (0, 1].
    """

    def __init__(self, n_units: int, lam: float = 0.999, initial_gain: float = 1.0e3,
                 gain_limit: float = DEFAULT_GAIN_LIMIT, normalised: bool = False):
        if not isinstance(n_units, (int, np.integer)) or n_units < 1:
            raise ConfigError(f'hidden_neurons (L) must be an integer >= 1, got {n_units!r}')
        self.n_units = int(n_units)
        self.lam = check_forgetting_factor(lam)
        self.initial_gain = check_gain('initial_gain', initial_gain)
        self.gain_limit = check_gain('gain_limit', gain_limit)
        self.normalised = bool(normalised)
        if self.initial_gain > self.gain_limit:
            raise ConfigError(
                f'initial_gain ({self.initial_gain}) must not exceed '
                f'gain_limit ({self.gain_limit})'
            )
        self.reset()

    def reset(self) -> None:
        self.w = np.zeros(self.n_units)
        self.U = np.full(self.n_units, self.initial_gain)

    def update(self, H, d) -> np.ndarray:
        """Train on samples H (N, L), d (N,) in order; returns the a-priori errors."""
        H = np.ascontiguousarray(np.atleast_2d(H), dtype=np.float64)
        d = np.ascontiguousarray(np.atleast_1d(d), dtype=np.float64)
        return drls_run(H, d, self.w, self.U, self.lam, self.gain_limit, self.normalised)

    def predict(self, H) -> np.ndarray:
        return np.atleast_2d(H) @ self.w
