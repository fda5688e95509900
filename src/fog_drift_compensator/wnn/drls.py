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

Shared step (``normalised=2``, ``DRLS(shared_step=True)``, not in the paper): eq. (15) gives
every weight the whole error, so with P weights that see the same excitation the combined
step is P times the least-squares one and the estimate is noisier than the mean of the
same targets. The step is then divided by max(1, s, sqrt(P)), P = s^2 / sum_a x_a^2
(x_a = U_a h_a^2; P = the number of weights sharing the error: L for equal x_a, 1 for one
dominant weight). sqrt(P), not P: a compromise between that noise and tracking a drift
that changes within the forgetting memory (with P, tests/test_compensator.py's
exponential + ramp is tracked to 1.0-1.2 %, not < 1 %). It leaves the fixed point of (15)
unchanged and only slows the steps.

Two implementations: ``*_reference`` in plain numpy (the readable twin) and numba-compiled
kernels ``drls_run`` / ``train_batch``; a test checks they agree to 1e-12.

:class:`DRLS` is the estimator object (state ``w``, ``U``, ``lam``; ``update``, ``predict``,
``update_predict``, ``get_state`` / ``set_state``) that the online compensator holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.jit import njit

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
                          normalised: bool | int = False) -> float:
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
        x = U_new * h * h
        s = float(np.cumsum(x)[-1])
        den = s
        if normalised == 2:  # shared step (module docstring)
            s2 = float(np.cumsum(x * x)[-1])
            if s2 > 0.0:
                den = max(s, np.sqrt(s * s / s2))
        if den > 1.0:
            e_step = e / den  # step divided by max(1, s) (or max(1, s, sqrt P))
            w += U_new * h * e_step
            U[:] = U_new
            return e
    w += U_new * h * e  # (15a) with U(k)
    U[:] = U_new
    return e


def drls_run_reference(H: ArrayLike, d: ArrayLike, w: np.ndarray, U: np.ndarray, lam: float,
                       gain_limit: float = DEFAULT_GAIN_LIMIT,
                       normalised: bool | int = False) -> np.ndarray:
    """Run eq. (15) over samples H (N, L), d (N,); updates w, U in place; returns e (N,)."""
    H = np.asarray(H, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    e = np.empty(H.shape[0])
    for k in range(H.shape[0]):
        e[k] = drls_update_reference(w, U, H[k], d[k], lam, gain_limit, normalised)
    return e


# ---------------------------------------------------------------------------- compiled kernels

@njit(cache=True, fastmath=False, error_model='numpy', inline='always')
def _drls_step(w, U, h, d, lam, gain_limit, normalised):
    # Loop order chosen for speed, arithmetic unchanged (every product and sum in the same
    # order as before, so the results are bit for bit those of the fused loop): the
    # a-priori error first (a strict left-to-right sum, the one serial chain), then (15b)
    # for every weight in a loop without a reduction, which LLVM vectorises (vdivpd: the
    # 30 divisions were the cost), then the normalisation sums, then (15a).
    # error_model='numpy': IEEE division instead of numba's ZeroDivisionError check, whose
    # branch kept the division loop scalar; no denominator here can be 0 (1 + U h^2 with
    # U > 0; den > 1; lam > 0), so nothing else changes. inline='always': inlined into the
    # per-sample loops (no call and no row-view construction per sample; 64 -> 54 ns).
    L = w.shape[0]
    y = 0.0
    for i in range(L):
        y += w[i] * h[i]
    e = d - y  # (15c); NaN/Inf anywhere in h or d makes e non-finite
    if not np.isfinite(e):
        return np.nan  # state untouched
    _drls_gain_step(w, U, h, e, lam, gain_limit, normalised)
    return e


@njit(cache=True, fastmath=False, error_model='numpy', inline='always')
def _drls_gain_step(w, U, h, e, lam, gain_limit, normalised):
    """Eqs. (15b) and (15a) of :func:`_drls_step` for a given finite a-priori error e (for
    a caller that has the prediction w . h already). Returns how far the step moved the
    output at h, sum_i (w_new[i] - w[i]) h[i] = g sum_i U[i] h[i]^2 (g the applied error:
    e, or e / den with the normalised step), computed from that sum, not as the difference
    of two dot products (which would cancel)."""
    L = w.shape[0]
    inv_lam = 1.0 / lam
    for i in range(L):
        hi = h[i]
        up = U[i] * inv_lam
        un = up / (1.0 + up * hi * hi)  # (15b)
        U[i] = gain_limit if un > gain_limit else un  # bound (NaN stays NaN, as before)
    if normalised:
        s = 0.0
        den = 0.0
        if normalised == 2:  # shared step: also by the number of weights sharing e
            s2 = 0.0
            for i in range(L):
                x = U[i] * h[i] * h[i]
                s += x
                s2 += x * x
            den = s
            if s2 > 0.0:
                den = max(s, np.sqrt(s * s / s2))
        else:
            for i in range(L):
                s += U[i] * h[i] * h[i]
            den = s
        g = e / den if den > 1.0 else e
        for i in range(L):
            w[i] += U[i] * h[i] * g  # (15a), step divided by max(1, s) (or max(1, s, sqrt P))
        return g * s
    for i in range(L):
        w[i] += U[i] * h[i] * e  # (15a)
    s = 0.0
    for i in range(L):
        s += U[i] * h[i] * h[i]
    return e * s


@njit(cache=True, error_model='numpy')
def drls_run(H: np.ndarray, d: np.ndarray, w: np.ndarray, U: np.ndarray, lam: float,
             gain_limit: float, normalised: bool | int = False) -> np.ndarray:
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


def train_batch(H: ArrayLike, d: ArrayLike, w: ArrayLike | None = None,
                U: ArrayLike | None = None, lam: float = 0.63, initial_gain: float = 1.0e3,
                gain_limit: float = DEFAULT_GAIN_LIMIT, tolerance: float = 1e-3,
                max_epochs: int = 50, normalised: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


@njit(cache=True, error_model='numpy', nogil=True)
def _update_predict(w, U, H_src, rows, d_upd, at, H_pred, lam, gain_limit, normalised, y, e,
                    sse, n_errors):
    """Compiled core of :meth:`DRLS.update_predict` for one output: w, U (L,) in place;
    returns the new (sse, n_errors) of the finite a-priori errors, summed in order."""
    m = at.shape[0]
    n = H_pred.shape[0]
    L = w.shape[0]
    u = 0
    for i in range(n):
        while u < m and at[u] <= i:  # the updates due before prediction i
            eu = _drls_step(w, U, H_src[rows[u]], d_upd[u], lam, gain_limit, normalised)  # (15)
            e[u] = eu
            if np.isfinite(eu):
                sse += eu * eu
                n_errors += 1.0
            u += 1
        acc = 0.0
        for a in range(L):
            acc += w[a] * H_pred[i, a]  # (4): y(i) = sum_a w_a h_a(i)
        y[i] = acc
    while u < m:  # the updates due after the last prediction
        eu = _drls_step(w, U, H_src[rows[u]], d_upd[u], lam, gain_limit, normalised)
        e[u] = eu
        if np.isfinite(eu):
            sse += eu * eu
            n_errors += 1.0
        u += 1
    return sse, n_errors


@dataclass
class DRLSState:
    """Copy of the estimator state (shapes as the :class:`DRLS` attributes)."""

    w: np.ndarray
    U: np.ndarray
    sse: np.ndarray
    n_errors: np.ndarray


class DRLS:
    """Recursive estimator of the output weights of the wavelet network (eq. 15).

    The shape of a recursive estimator (as filterpy's, with ``w`` / ``U`` in the place of
    ``x`` / ``P``): the state is named after the paper, :meth:`update` applies eq. (15) to
    (h, d) samples, :meth:`predict` evaluates eq. (4), :meth:`update_predict` interleaves
    the two as an online compensator needs, :meth:`get_state` / :meth:`set_state` copy the
    state out and in.

    Parameters
    ----------
    n_units : int
        Length L of the wavelon vector h (and of every weight vector).
    lam, initial_gain, gain_limit, normalised
        Forgetting factor lambda in (0, 1], U_a(0), bound of every U_a, step normalisation
        (module docstring).
    n_outputs : int, optional
        None (default): one network output, ``w`` and ``U`` have shape (L,). An integer m:
        m independent outputs i (eq. 15's w_ia, e.g. one per gyro axis), ``w`` and ``U``
        have shape (m, L) and every per-output method takes ``output=i``.

    Attributes
    ----------
    w : (L,) or (m, L) output weights w_a (w_ia).
    U : (L,) or (m, L) per-weight gains U_a = S_a^-1 (15b); one row per output, since the
        outputs may be trained on different samples.
    sse : () or (m,) sum of the squared a-priori errors e (15c) of every update so far
        (non-finite samples, which are skipped, not counted).
    n_errors : () or (m,) number of those errors (float64).
    lam : forgetting factor lambda.
    gain_limit : upper bound of every U_a.
    normalised : step divided by max(1, sum_a U_a h_a^2).
    shared_step : with ``normalised``, also divided by the number of weights sharing the
        error (module docstring).
    """

    def __init__(self, n_units: int, lam: float = 0.999, initial_gain: float = 1.0e3,
                 gain_limit: float = DEFAULT_GAIN_LIMIT, normalised: bool = False,
                 n_outputs: int | None = None, shared_step: bool = False) -> None:
        if not isinstance(n_units, (int, np.integer)) or n_units < 1:
            raise ConfigError(f'hidden_neurons (L) must be an integer >= 1, got {n_units!r}')
        if n_outputs is not None and (not isinstance(n_outputs, (int, np.integer))
                                      or n_outputs < 1):
            raise ConfigError(f'n_outputs must be None or an integer >= 1, got {n_outputs!r}')
        self.n_units = int(n_units)
        self.n_outputs = None if n_outputs is None else int(n_outputs)
        self.initial_gain = check_gain('initial_gain', initial_gain)
        self.lam = check_forgetting_factor(lam)
        self.gain_limit = check_gain('gain_limit', gain_limit)
        self.normalised = bool(normalised)
        self.shared_step = bool(shared_step)
        if self.initial_gain > self.gain_limit:
            raise ConfigError(
                f'initial_gain ({self.initial_gain}) must not exceed '
                f'gain_limit ({self.gain_limit})'
            )
        self.w: np.ndarray
        self.U: np.ndarray
        self.sse: np.ndarray
        self.n_errors: np.ndarray
        self.reset()

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of ``w`` and ``U``: (L,) or (m, L)."""
        L = self.n_units
        return (L,) if self.n_outputs is None else (self.n_outputs, L)

    def reset(self) -> None:
        """A fresh estimator: w = 0, U = initial_gain, no errors counted."""
        self.w = np.zeros(self.shape)
        self.U = np.full(self.shape, self.initial_gain)
        self.sse = np.zeros(self.shape[:-1])
        self.n_errors = np.zeros(self.shape[:-1])

    def restart(self, output: int | None = None) -> None:
        """w = 0, U = initial_gain for one output (all if None), e.g. after a divergence;
        the error sums are kept (they describe the updates made so far)."""
        w, U = self._row(output) if output is not None else (self.w, self.U)
        w[...] = 0.0
        U[...] = self.initial_gain

    def set_parameters(self, *, lam: float | None = None, gain_limit: float | None = None,
                       normalised: bool | None = None, shared_step: bool | None = None
                       ) -> None:
        """Change lambda, the gain bound or the normalisation; they apply to the next update.

        Validated before anything changes (ConfigError names the parameter).
        """
        new_lam = self.lam if lam is None else check_forgetting_factor(lam)
        new_limit = (self.gain_limit if gain_limit is None
                     else check_gain('gain_limit', gain_limit))
        self.lam, self.gain_limit = new_lam, new_limit
        if normalised is not None:
            self.normalised = bool(normalised)
        if shared_step is not None:
            self.shared_step = bool(shared_step)

    @property
    def step_mode(self) -> int:
        """The kernels' normalisation code: 0 eq. (15), 1 normalised, 2 shared step."""
        return (2 if self.shared_step else 1) if self.normalised else 0

    def _index(self, output: int | None) -> tuple[int, ...] | int:
        """Index of one output's row: () for a single-output estimator."""
        if self.n_outputs is None:
            if output not in (None, 0):
                raise IndexError(f'single-output DRLS has no output {output!r}')
            return ()
        if output is None:
            raise TypeError('a multi-output DRLS needs output=i for this operation')
        if not -self.n_outputs <= output < self.n_outputs:
            raise IndexError(f'DRLS has {self.n_outputs} outputs, no output {output!r}')
        return int(output)

    def _row(self, output: int | None) -> tuple[np.ndarray, np.ndarray]:
        """Views (w, U) of one output: the whole state for a single-output estimator."""
        i = self._index(output)
        return self.w[i], self.U[i]

    def update(self, H: ArrayLike, d: ArrayLike, output: int | None = None) -> np.ndarray:
        """Train on samples H (N, L), d (N,) in order (eq. 15); returns the a-priori errors
        e (N,) (15c). A non-finite sample leaves the state untouched and gives e = NaN."""
        H = np.ascontiguousarray(np.atleast_2d(H), dtype=np.float64)
        d = np.atleast_1d(d)
        _, e = self.update_predict(H, d, np.zeros(d.shape[0], dtype=np.int64),
                                   np.zeros((0, self.n_units)), output=output)
        return e

    def predict(self, H: ArrayLike, output: int | None = None) -> np.ndarray:
        """Network output y = sum_a w_a h_a (eq. 4 without e) for H (N, L) -> (N,); a
        multi-output estimator without ``output`` gives (N, m)."""
        H = np.atleast_2d(np.asarray(H, dtype=np.float64))
        if self.n_outputs is not None and output is None:
            return H @ self.w.T
        w, _ = self._row(output)
        return H @ w

    def update_predict(self, H_upd: ArrayLike, d_upd: ArrayLike, at: ArrayLike,
                       H_pred: ArrayLike, output: int | None = None,
                       rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Updates interleaved with predictions, in one compiled pass.

        For every prediction row i = 0 .. N-1: first every update u with ``at[u] <= i`` not
        applied yet, in order (eq. 15 on h = H_upd[u], d = d_upd[u]), then
        y(i) = w . H_pred[i] (eq. 4) with the weights as they are then; updates with
        ``at[u] >= N`` are applied after the last prediction. ``at`` must not decrease.
        With ``rows`` (M,), update u uses h = H_upd[rows[u]] (no copy of the rows).
        Sums run left to right, so the result does not depend on how a stream is cut into
        calls.

        Returns
        -------
        y : (N,) predictions.
        e : (M,) a-priori errors of the updates (15c; NaN where a non-finite sample was
            skipped); :attr:`sse` and :attr:`n_errors` count the finite ones.
        """
        L = self.n_units
        H_src = np.ascontiguousarray(H_upd, dtype=np.float64)
        Hp = np.ascontiguousarray(H_pred, dtype=np.float64)
        if H_src.ndim != 2 or H_src.shape[1] != L or Hp.ndim != 2 or Hp.shape[1] != L:
            raise ValueError(f'update_predict needs H_upd and H_pred of shape (., {L}), got '
                             f'{H_src.shape} and {Hp.shape}')
        du = np.ascontiguousarray(d_upd, dtype=np.float64).reshape(-1)
        au = np.ascontiguousarray(at, dtype=np.int64).reshape(-1)
        if rows is None:
            ru = np.arange(du.shape[0], dtype=np.int64)
            if H_src.shape[0] != du.shape[0]:
                raise ValueError('update_predict needs H_upd (M, L) and d_upd (M,)')
        else:
            ru = np.ascontiguousarray(rows, dtype=np.int64).reshape(-1)
            if ru.size and (ru.min() < 0 or ru.max() >= H_src.shape[0]):
                raise ValueError('update_predict: rows out of range of H_upd')
        if not (ru.shape[0] == du.shape[0] == au.shape[0]):
            raise ValueError('update_predict needs d_upd (M,), at (M,) and rows (M,)')
        if au.size > 1 and np.any(au[1:] < au[:-1]):
            raise ValueError('update_predict needs a non-decreasing at')
        i = self._index(output)
        y = np.empty(Hp.shape[0])
        e = np.empty(au.shape[0])
        self.sse[i], self.n_errors[i] = _update_predict(
            self.w[i], self.U[i], H_src, ru, du, au, Hp, self.lam, self.gain_limit,
            self.step_mode, y, e, float(self.sse[i]), float(self.n_errors[i]))
        return y, e

    def get_state(self) -> DRLSState:
        """A copy of the state."""
        return DRLSState(self.w.copy(), self.U.copy(), self.sse.copy(), self.n_errors.copy())

    def set_state(self, w: ArrayLike, U: ArrayLike, sse: ArrayLike | None = None,
                  n_errors: ArrayLike | None = None) -> None:
        """Replace the state by copies of the given arrays (e.g. from a state file); error
        sums not given start at 0.

        Raises ConfigError (state untouched) unless every array has its attribute's shape,
        is finite, every gain is > 0 and the error sums are >= 0.
        """
        w_new = np.array(w, dtype=np.float64)
        U_new = np.array(U, dtype=np.float64)
        zero = np.zeros(self.shape[:-1])
        s_new = zero.copy() if sse is None else np.array(sse, dtype=np.float64)
        n_new = zero.copy() if n_errors is None else np.array(n_errors, dtype=np.float64)
        if (w_new.shape != self.shape or U_new.shape != self.shape
                or s_new.shape != zero.shape or n_new.shape != zero.shape):
            raise ConfigError(f'DRLS state must have w, U of shape {self.shape} and error '
                              f'sums of shape {zero.shape}, got w {w_new.shape}, U '
                              f'{U_new.shape}, sse {s_new.shape}, n_errors {n_new.shape}')
        if not (np.all(np.isfinite(w_new)) and np.all(np.isfinite(U_new))
                and np.all(U_new > 0.0)):
            raise ConfigError('DRLS state needs finite weights and finite gains > 0')
        if not (np.all(np.isfinite(s_new)) and np.all(s_new >= 0.0)
                and np.all(np.isfinite(n_new)) and np.all(n_new >= 0.0)):
            raise ConfigError('DRLS error sums must be finite and >= 0')
        self.w, self.U, self.sse, self.n_errors = w_new, U_new, s_new, n_new
