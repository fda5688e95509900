"""Attitude and heading metrics: gyro-only strapdown integration and the heading error.

What a rate error costs in navigation: a residual drift integrates into an attitude error,
the heading error being the part that gravity cannot observe (the seed paper's motivation
for drift compensation). The quaternion algebra is ``frames.py``'s; the strapdown loop is a
numba kernel compiling :func:`fog_drift_compensator.frames.hamilton_product` itself, checked
against ``scipy.spatial.transform.Rotation`` in ``tests/test_rotations.py``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.frames import (
    hamilton_product,
    quat_conjugate,
    quat_multiply,
    yaw_twist_deg,
)
from fog_drift_compensator.jit import njit

__all__ = ['block_mean', 'heading_error_deg', 'rms', 'strapdown']

_hamilton = njit(inline='always')(hamilton_product)


@njit(cache=True)
def _strapdown(q0, w, dt):  # pragma: no cover - compiled
    n = w.shape[0]
    q = np.empty((n, 4))
    x, y, z, s = q0[0], q0[1], q0[2], q0[3]
    for k in range(n):
        ax, ay, az = w[k, 0] * dt[k], w[k, 1] * dt[k], w[k, 2] * dt[k]
        th = np.sqrt(ax * ax + ay * ay + az * az)
        if th > 1e-12:
            f = np.sin(0.5 * th) / th
            c = np.cos(0.5 * th)
        else:
            f, c = 0.5, 1.0
        # q <- q (x) exp(omega dt / 2), body-frame increment on the right
        nx, ny, nz, ns = _hamilton(x, y, z, s, ax * f, ay * f, az * f, c)
        nn = np.sqrt(nx * nx + ny * ny + nz * nz + ns * ns)
        x, y, z, s = nx / nn, ny / nn, nz / nn, ns / nn
        q[k, 0], q[k, 1], q[k, 2], q[k, 3] = x, y, z, s
    return q


def strapdown(q0_xyzw: ArrayLike, rate_radps: ArrayLike, dt_s: ArrayLike) -> np.ndarray:
    """Gyro-only attitude integration q(k) = q(k-1) (x) exp(omega(k) dt(k) / 2).

    Parameters
    ----------
    q0_xyzw : (4,) sensor->navigation start orientation [x, y, z, w].
    rate_radps : (N, 3) body rates, rad/s.
    dt_s : (N,) step to each sample, s (0 for the first).

    Returns
    -------
    (N, 4) unit quaternions [x, y, z, w] (renormalised every step).
    """
    return _strapdown(np.asarray(q0_xyzw, dtype=np.float64),
                      np.ascontiguousarray(rate_radps, dtype=np.float64),
                      np.ascontiguousarray(dt_s, dtype=np.float64))


def heading_error_deg(q_est_xyzw: ArrayLike, q_true_xyzw: ArrayLike) -> np.ndarray:
    """Heading error: the twist about the vertical (navigation z) of the error rotation
    q_est (x) q_true^-1, 2 atan2(q_z, q_w), wrapped to [-180, 180) deg."""
    return yaw_twist_deg(quat_multiply(q_est_xyzw, quat_conjugate(q_true_xyzw)))


def rms(x: ArrayLike, axis: int = 0) -> np.ndarray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def block_mean(x: np.ndarray, m: int) -> np.ndarray:
    """Means of consecutive blocks of ``m`` rows (a trailing partial block is dropped)."""
    n = (x.shape[0] // m) * m
    return x[:n].reshape((n // m, m) + x.shape[1:]).mean(axis=1)
