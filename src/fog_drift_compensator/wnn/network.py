"""Wavelet neural network, seed paper section 4.1, eqs. (4)-(5).

    d_i(k) = sum_l w_il h_l(k) + e_i(k)                      (4)
    h_l(k) = phi( sum_j a_lj x_j(k) - b_l )                  (5)

with the Mexican hat psi(t) = (1 - t^2) exp(-t^2 / 2) (the paper's choice) or the Gaussian
phi(t) = exp(-t^2 / 2) as activation. The dilations ``a`` and translations ``b`` are fixed
after initialisation; only the linear output weights ``w`` are trained (by DRLS, eq. 15).

Input normalisation: every input j is mapped affinely from its range [lo_j, hi_j] onto
[-1, 1] before eq. (5); values outside the range extrapolate linearly (the wavelons then
fade out, which is why a constant ``bias_unit`` is offered).

Initialisation (documented, deterministic): ``layout='additive'`` gives each input j an
equal share of the L wavelons (round robin), with centres c evenly spaced on [-1, 1] and
dilation 1/s, s = centre spacing, so that wavelon l responds to one input only:
h_l = psi((z_j - c_l) / s_j), i.e. a_lj = 1/s_j, b_l = c_l/s_j. ``layout='ridge'`` gives
every wavelon a fixed pseudo-random unit direction u_l (seed 0) and a centre c_l on a
Halton sequence in the cube, a_l = g u_l, b_l = g u_l . c_l with g = L^(1/n)/2: ridge
wavelons that couple the inputs (eq. 5 in its general form).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.jit import njit

ACTIVATIONS = ('mexican_hat', 'gaussian')
LAYOUTS = ('additive', 'ridge')


def mexican_hat(t: np.ndarray) -> np.ndarray:
    """psi(t) = (1 - t^2) exp(-t^2/2), section 5."""
    t2 = t * t
    return (1.0 - t2) * np.exp(-0.5 * t2)


def gaussian(t: np.ndarray) -> np.ndarray:
    """phi(t) = exp(-t^2/2), section 5."""
    return np.exp(-0.5 * t * t)


@njit(cache=True, inline='always')
def _wavelon(t, mexican):
    """One wavelon's output for its argument t (eq. 5): psi(t) = (1 - t^2) exp(-t^2 / 2)
    (mexican hat) or phi(t) = exp(-t^2 / 2); the compiled layouts and the one-sample path
    share it, so they compute it alike."""
    t2 = t * t
    e = np.exp(-0.5 * t2)
    return (1.0 - t2) * e if mexican else e


@njit(cache=True, nogil=True)
def _hidden_additive(x, owner, gain, bias, mexican, bias_unit):
    """Compiled eq. (5) for the additive layout: t_l = gain_l x_owner(l) + bias_l."""
    n = x.shape[0]
    L = owner.shape[0]
    h = np.empty((n, L + (1 if bias_unit else 0)))
    for k in range(n):
        for m in range(L):
            h[k, m] = _wavelon(x[k, owner[m]] * gain[m] + bias[m], mexican)
        if bias_unit:
            h[k, L] = 1.0
    return h


@njit(cache=True, nogil=True)
def _hidden_ridge(x, scale, offset, a, b, mexican, bias_unit):
    """Compiled eq. (5) for the ridge layout: t_l = sum_j a_lj (scale_j x_j + offset_j) - b_l,
    summed left to right in every row, so that a row's h does not depend on how many rows
    come with it (a BLAS product does: one sample per call and one array call differed by
    1e-20)."""
    n = x.shape[0]
    L, m = a.shape
    h = np.empty((n, L + (1 if bias_unit else 0)))
    for k in range(n):
        for l_ in range(L):
            t = 0.0
            for j in range(m):
                t += (x[k, j] * scale[j] + offset[j]) * a[l_, j]
            h[k, l_] = _wavelon(t - b[l_], mexican)
        if bias_unit:
            h[k, L] = 1.0
    return h


def _halton(n_points: int, dim: int) -> np.ndarray:
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:dim]
    out = np.empty((n_points, dim))
    for j, p in enumerate(primes):
        for i in range(n_points):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= p
                r += f * (k % p)
                k //= p
            out[i, j] = r
    return out


class WaveletNetwork:
    """n inputs, L wavelons, one linear output (the drift of one axis).

    Parameters
    ----------
    input_low, input_high : array_like (n,)
        Range of every input used by the normalisation onto [-1, 1].
    hidden : int
        Number of wavelons L (paper: 30).
    activation : {'mexican_hat', 'gaussian'}
    layout : {'additive', 'ridge'}
        Initialisation of ``a`` and ``b`` (module docstring).
    bias_unit : bool
        Append a constant unit h = 1 (weight = a bias). Not in the paper.

    Attributes
    ----------
    a : (L, n) dilations (eq. 5, applied to normalised inputs).
    b : (L,) translations.
    n_units : L (+1 with the bias unit): length of ``h`` and of the weight vector.
    """

    def __init__(self, input_low: ArrayLike, input_high: ArrayLike, hidden: int = 30,
                 activation: str = 'mexican_hat', layout: str = 'additive',
                 bias_unit: bool = False) -> None:
        lo = np.atleast_1d(np.asarray(input_low, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(input_high, dtype=np.float64))
        if lo.shape != hi.shape or lo.ndim != 1 or lo.size < 1:
            raise ConfigError('input_low and input_high must be 1-D arrays of equal length >= 1')
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ConfigError(f'every input range must be finite with high > low, got {lo}..{hi}')
        if not isinstance(hidden, (int, np.integer)) or hidden < 1:
            raise ConfigError(f'hidden_neurons must be an integer >= 1, got {hidden!r}')
        if activation not in ACTIVATIONS:
            raise ConfigError(f'activation must be one of {ACTIVATIONS}, got {activation!r}')
        if layout not in LAYOUTS:
            raise ConfigError(f'layout must be one of {LAYOUTS}, got {layout!r}')
        self.n_inputs = lo.size
        self.hidden = int(hidden)
        self.activation = activation
        self.layout = layout
        self.bias_unit = bool(bias_unit)
        self.input_low, self.input_high = lo, hi
        self._scale = 2.0 / (hi - lo)
        self._offset = -1.0 - lo * self._scale
        n, L = self.n_inputs, self.hidden
        a = np.zeros((L, n))
        b = np.zeros(L)
        if layout == 'additive':
            owner = np.arange(L) % n
            for j in range(n):
                units = np.flatnonzero(owner == j)
                m = units.size
                if m == 0:
                    continue
                centres = np.linspace(-1.0, 1.0, m) if m > 1 else np.zeros(1)
                s = 2.0 / (m - 1) if m > 1 else 1.0
                a[units, j] = 1.0 / s
                b[units] = centres / s
        else:
            # ridge: direction u_l (unit vector, fixed pseudo-random with seed 0), centre c_l on
            # a Halton sequence in the cube; h_l = psi(dil * (u_l . z - u_l . c_l))
            centres = 2.0 * _halton(L, n) - 1.0
            u = np.random.default_rng(0).standard_normal((L, n))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            dil = max(L ** (1.0 / n) / 2.0, 0.5)
            a = dil * u
            b = dil * np.einsum('lj,lj->l', u, centres)
        self.a = a
        self.b = b
        self.n_units = L + (1 if self.bias_unit else 0)
        # additive layout: one input per wavelon, so eq. (5) reduces to an affine map of that
        # input; fold the normalisation in (same values, no matrix product on the hot path)
        self._owner = None
        if layout == 'additive':
            self._owner = (np.argmax(a != 0.0, axis=1) if n > 1
                           else np.zeros(L, dtype=np.int64)).astype(np.int64)
            a_own = a[np.arange(L), self._owner]
            self._gain = a_own * self._scale[self._owner]
            self._bias = a_own * self._offset[self._owner] - b

    def normalise(self, x: ArrayLike) -> np.ndarray:
        """Map inputs (N, n) onto [-1, 1] per input."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.n_inputs)
        return x * self._scale + self._offset

    def hidden_output(self, x: ArrayLike) -> np.ndarray:
        """h(k) of eq. (5) for inputs x (N, n) -> (N, n_units)."""
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, self.n_inputs)
        mexican = self.activation == 'mexican_hat'
        if self._owner is not None:
            # sum_j a_lj x_j(k) - b_l with one non-zero a_lj, then psi or phi (compiled)
            return _hidden_additive(x, self._owner, self._gain, self._bias, mexican,
                                    self.bias_unit)
        # sum_j a_lj x_j(k) - b_l over the normalised inputs, then psi or phi (compiled)
        return _hidden_ridge(x, self._scale, self._offset, np.ascontiguousarray(self.a),
                             np.ascontiguousarray(self.b), mexican, self.bias_unit)

    def predict(self, x: ArrayLike, w: ArrayLike) -> np.ndarray:
        """Network output y(k) = sum_l w_l h_l(k), eq. (4) without e."""
        return self.hidden_output(x) @ np.asarray(w, dtype=np.float64)

    def init_weights_from_data(self, x: ArrayLike, d: ArrayLike, ridge: float = 1e-6
                               ) -> np.ndarray:
        """Initial weights from measured data (paper section 5): ridge least squares of d on h.

        Returns the weight vector (n_units,). The paper initialises with measured data so the
        output approaches the target quickly; we use the least-squares solution.
        """
        h = self.hidden_output(x)
        d = np.asarray(d, dtype=np.float64).reshape(-1)
        g = h.T @ h
        g += ridge * (np.trace(g) / g.shape[0] + 1e-300) * np.eye(g.shape[0])
        return np.linalg.solve(g, h.T @ d)
