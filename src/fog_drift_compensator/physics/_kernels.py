"""Compiled inner loops of the catalog (numba); each has a plain-numpy twin in the tests."""

from __future__ import annotations

import numpy as np

from fog_drift_compensator.jit import njit


@njit(cache=True, nogil=True)
def _lag_recursion_nb(x: np.ndarray, a: np.ndarray) -> np.ndarray:  # pragma: no cover
    y = np.empty(x.shape[0])
    y[0] = x[0]
    for k in range(1, x.shape[0]):
        y[k] = a[k - 1] * y[k - 1] + (1.0 - a[k - 1]) * x[k]
    return y


def lag_recursion(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """y_0 = x_0, y_k = a_{k−1}·y_{k−1} + (1 − a_{k−1})·x_k: a first-order lag with per-step
    factors a (N−1,) = exp(−Δt/lag), exact for an input held over each step."""
    x = np.asarray(x, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    if x.shape[0] == 0:
        return x.copy()
    return np.asarray(_lag_recursion_nb(x, a))
