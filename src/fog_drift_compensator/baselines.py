"""Gyro-bias baselines the compensator is compared with (``benchmarks/compensation.py``).

Every baseline is causal (the estimate at sample k uses samples <= k) and returns the bias
estimate b(k) (N, 3) rad/s; the corrected rate is omega - b. Implemented here, from their
published descriptions:

- :func:`no_compensation` — b = 0.
- :func:`startup_bias` — mean of the first ``duration_s`` seconds (the usual "keep the IMU
  still at power-on" calibration); the running mean is used while it accumulates.
- :func:`imu_tools_steady_state` — the steady-state exponential bias estimator of the
  imu_tools complementary filter (CCNYRoboticsLab/imu_tools,
  ``imu_complementary_filter/src/complementary_filter.cpp``, ``checkState`` and
  ``updateBiases``; Valenti, Dryanovski, Xiao, "Keeping a Good Attitude: A
  Quaternion-Based Orientation Filter for IMUs and MARGs", Sensors 2015, 15(8), 19302):
  steady state when | |a| - 9.81 | <= 0.1 m/s^2 (kAccelerationThreshold), every
  |omega_i(k) - omega_i(k-1)| <= 0.01 rad/s (kDeltaAngularVelocityThreshold) and every
  |omega_i(k) - b_i| <= 0.2 rad/s (kAngularVelocityThreshold); then
  b += bias_alpha (omega - b) with bias_alpha = 0.01. The first sample only initialises
  the filter (no bias update), as in ``ComplementaryFilter::update``.
- :func:`last_stationary_window` — bias held from the mean of the last window that a
  rest detector accepted (zero-velocity updates in their simplest form).
- :func:`kalman_random_walk` — per-axis Kalman filter with a random-walk bias state,
  b(k) = b(k-1) + w, w ~ N(0, q dt) (q from the bias instability), measured only at rest:
  z = omega = b + v, v ~ N(0, r) (r from the angle random walk); predict P += q dt;
  update K = P / (P + r), b += K (z - b), P = (1 - K) P (Kalman 1960; Groves, "Principles
  of GNSS, Inertial, and Multisensor Integrated Navigation Systems", 2nd ed., ch. 3).

And two real peers, run from their packages (not re-implemented):

- :func:`vqf_bias` — VQF (Laidig & Seel, "VQF: Highly Accurate IMU Orientation Estimation
  with Bias Estimation and Magnetic Disturbance Rejection", Information Fusion 91, 2023;
  package ``vqf``), online ``VQF(Ts).updateBatch(gyr, acc)['bias']``: rest detection and
  gyro bias estimation at rest and in motion, default parameters.
- :func:`fusion_bias` — x-io Technologies Fusion (``imufusion``), ``imufusion.Bias``
  (FusionBias: stationary when every axis stays below ``stationary_threshold`` deg/s for
  ``stationary_period`` s, then the offset follows the gyro through a 0.02 Hz low-pass);
  defaults 3 deg/s and 3 s.

The rest detector of the last two own baselines, :func:`stationary_mask`, uses the same
rule and thresholds as the compensator's (``Compensator._stationary``: per-axis gyro std,
|mean| and std of |a| over a trailing window) so that the comparison is about the model,
not about the detector.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.jit import njit

__all__ = [
    'BASELINES',
    'PEERS',
    'fusion_bias',
    'imu_tools_steady_state',
    'kalman_random_walk',
    'last_stationary_window',
    'no_compensation',
    'run_all',
    'startup_bias',
    'stationary_mask',
    'vqf_bias',
]

#: imu_tools complementary_filter.cpp constants.
IMU_TOOLS_GRAVITY = 9.81
IMU_TOOLS_ANGULAR_VELOCITY_THRESHOLD = 0.2
IMU_TOOLS_ACCELERATION_THRESHOLD = 0.1
IMU_TOOLS_DELTA_ANGULAR_VELOCITY_THRESHOLD = 0.01
IMU_TOOLS_BIAS_ALPHA = 0.01


def _inputs(gyro_radps: ArrayLike, accel_mps2: ArrayLike | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    g = np.ascontiguousarray(gyro_radps, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 3:
        raise ConfigError(f'gyro must be (N, 3) rad/s, got shape {g.shape}')
    if accel_mps2 is None:
        a = np.tile([0.0, 0.0, IMU_TOOLS_GRAVITY], (g.shape[0], 1))
    else:
        a = np.ascontiguousarray(accel_mps2, dtype=np.float64)
        if a.shape != g.shape:
            raise ConfigError(f'accel must be (N, 3) like gyro, got shape {a.shape}')
    return g, a


def no_compensation(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None
                    ) -> np.ndarray:
    """b = 0."""
    g, _ = _inputs(gyro_radps, accel_mps2)
    return np.zeros_like(g)


def startup_bias(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None,
                 duration_s: float = 10.0) -> np.ndarray:
    """Mean of the first ``duration_s`` seconds, held afterwards (running mean before)."""
    g, _ = _inputs(gyro_radps, accel_mps2)
    m = max(1, min(g.shape[0], int(round(duration_s * rate_hz))))
    cs = np.cumsum(g[:m], axis=0) / np.arange(1, m + 1)[:, None]
    out = np.empty_like(g)
    out[:m] = cs
    out[m:] = cs[-1]
    return out


@njit(cache=True)
def _imu_tools(g, a, alpha, th_w, th_a, th_dw, grav):
    n = g.shape[0]
    out = np.zeros((n, 3))
    bx = by = bz = 0.0
    px = py = pz = 0.0
    for k in range(n):
        if k > 0:  # ComplementaryFilter::update: the first sample only initialises
            wx, wy, wz = g[k, 0], g[k, 1], g[k, 2]
            am = np.sqrt(a[k, 0] ** 2 + a[k, 1] ** 2 + a[k, 2] ** 2)
            steady = abs(am - grav) <= th_a
            if steady and (abs(wx - px) > th_dw or abs(wy - py) > th_dw or abs(wz - pz) > th_dw):
                steady = False
            if steady and (abs(wx - bx) > th_w or abs(wy - by) > th_w or abs(wz - bz) > th_w):
                steady = False
            if steady:
                bx += alpha * (wx - bx)
                by += alpha * (wy - by)
                bz += alpha * (wz - bz)
            px, py, pz = wx, wy, wz
        out[k, 0], out[k, 1], out[k, 2] = bx, by, bz
    return out


def imu_tools_steady_state(gyro_radps: ArrayLike, rate_hz: float,
                           accel_mps2: ArrayLike | None = None,
                           bias_alpha: float = IMU_TOOLS_BIAS_ALPHA) -> np.ndarray:
    """imu_tools complementary filter bias estimator (see module docstring)."""
    if not 0.0 <= bias_alpha <= 1.0:
        raise ConfigError(f'bias_alpha must be in [0, 1], got {bias_alpha}')
    g, a = _inputs(gyro_radps, accel_mps2)
    return _imu_tools(g, a, float(bias_alpha), IMU_TOOLS_ANGULAR_VELOCITY_THRESHOLD,
                      IMU_TOOLS_ACCELERATION_THRESHOLD,
                      IMU_TOOLS_DELTA_ANGULAR_VELOCITY_THRESHOLD, IMU_TOOLS_GRAVITY)


def _rolling(x: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trailing-window mean and std over the last m samples (fewer at the start)."""
    cs = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])
    cs2 = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x * x, axis=0)])
    idx = np.arange(1, x.shape[0] + 1)
    start = np.maximum(idx - m, 0)
    cnt = (idx - start).reshape((-1,) + (1,) * (x.ndim - 1))
    mean = (cs[idx] - cs[start]) / cnt
    var = np.maximum((cs2[idx] - cs2[start]) / cnt - mean * mean, 0.0)
    return mean, np.sqrt(var), idx - start


def stationary_mask(gyro_radps: ArrayLike, accel_mps2: ArrayLike | None = None,
                    window: int = 100, gyro_std_radps: float = 0.01,
                    gyro_max_radps: float = 0.02, accel_std_mps2: float = 0.1) -> np.ndarray:
    """Causal rest detector (the compensator's rule and default thresholds).

    True at k when the trailing ``window`` samples have every gyro axis std below
    ``gyro_std_radps``, every |mean| below ``gyro_max_radps`` and std(|a|) below
    ``accel_std_mps2``.
    """
    g, a = _inputs(gyro_radps, accel_mps2)
    mean, std, cnt = _rolling(g, window)
    ok = (cnt >= window) & np.all(std < gyro_std_radps, axis=1)
    ok &= np.all(np.abs(mean) < gyro_max_radps, axis=1)
    if accel_mps2 is not None:
        _, sa, _ = _rolling(np.linalg.norm(a, axis=1), window)
        ok &= sa < accel_std_mps2
    return ok


def last_stationary_window(gyro_radps: ArrayLike, rate_hz: float,
                           accel_mps2: ArrayLike | None = None, window_s: float = 1.0,
                           stationary: ArrayLike | None = None,
                           detector: dict[str, float] | None = None) -> np.ndarray:
    """Bias = mean gyro of the last trailing window accepted by the rest detector, held.

    ``detector``: thresholds for :func:`stationary_mask` (``gyro_std_radps``,
    ``gyro_max_radps``, ``accel_std_mps2``); ``stationary`` overrides the detector.
    """
    g, a = _inputs(gyro_radps, accel_mps2)
    m = max(2, int(round(window_s * rate_hz)))
    mean, _, _ = _rolling(g, m)
    stat = (stationary_mask(g, accel_mps2, m, **(detector or {})) if stationary is None
            else np.asarray(stationary, bool))
    # index of the last stationary sample at or before k (forward fill)
    last = np.where(stat, np.arange(g.shape[0]), -1)
    last = np.maximum.accumulate(last)
    return np.where(last[:, None] >= 0, mean[np.maximum(last, 0)], 0.0)


@njit(cache=True)
def _kalman(g, stat, dt, q, r, p0):
    n = g.shape[0]
    out = np.zeros((n, 3))
    b = np.zeros(3)
    P = np.full(3, p0)
    for k in range(n):
        for i in range(3):
            P[i] += q * dt[k]  # predict: random-walk bias
            if stat[k]:
                K = P[i] / (P[i] + r)  # gain
                b[i] += K * (g[k, i] - b[i])  # update with z = omega (true rate 0 at rest)
                P[i] = (1.0 - K) * P[i]
            out[k, i] = b[i]
    return out


def kalman_random_walk(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None,
                       t_s: ArrayLike | None = None, bias_instability_dph: float = 1.0,
                       bias_tau_s: float = 100.0, arw_deg_rt_h: float | None = None,
                       initial_sigma_dph: float = 1.0e4, stationary: ArrayLike | None = None,
                       detector: dict[str, float] | None = None) -> np.ndarray:
    """Per-axis Kalman filter, random-walk bias, measured at rest (see module docstring).

    q = B^2 / tau (rad/s)^2/s, the random walk that reaches the bias instability B over
    tau; r = the per-sample white-noise variance, from ``arw_deg_rt_h`` (IEEE Std 952:
    sigma = N sqrt(f_s)) or, when None, estimated from the first rest window.
    """
    g, a = _inputs(gyro_radps, accel_mps2)
    n = g.shape[0]
    d2r = 1.0 / DPH_PER_RADPS  # rad/s per deg/h
    stat = (stationary_mask(g, accel_mps2, max(2, int(round(rate_hz))), **(detector or {}))
            if stationary is None else np.asarray(stationary, bool))
    if arw_deg_rt_h is None:
        idx = np.flatnonzero(stat)
        seg = g[idx[:max(2, int(rate_hz * 10))]] if idx.size > 2 else g[:max(2, int(rate_hz))]
        r = float(np.mean(np.var(np.diff(seg, axis=0), axis=0) / 2.0))
    else:
        r = float((arw_deg_rt_h * 60.0 * np.sqrt(rate_hz) * d2r) ** 2)
    r = max(r, 1e-18)
    q = float((bias_instability_dph * d2r) ** 2 / bias_tau_s)
    dt = (np.full(n, 1.0 / rate_hz) if t_s is None
          else np.concatenate([[1.0 / rate_hz], np.diff(np.asarray(t_s, float))]))
    return _kalman(g, stat, np.ascontiguousarray(dt), q, r, (initial_sigma_dph * d2r) ** 2)


def vqf_bias(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None,
             **params: float) -> np.ndarray:
    """VQF online bias estimate, ``vqf.VQF(1/rate).updateBatch(gyr, acc)['bias']``."""
    import vqf

    g, a = _inputs(gyro_radps, accel_mps2)
    f = vqf.VQF(1.0 / rate_hz, **params)
    return np.asarray(f.updateBatch(g, a)['bias'], dtype=np.float64)


def fusion_bias(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None,
                stationary_threshold_dps: float = 3.0,
                stationary_period_s: float = 3.0) -> np.ndarray:
    """x-io Fusion gyroscope offset, ``imufusion.Bias`` (deg/s inside), per sample."""
    import imufusion

    g, _ = _inputs(gyro_radps, accel_mps2)
    b = imufusion.Bias()
    b.set_settings(imufusion.BiasSettings(float(rate_hz), float(stationary_threshold_dps),
                                          float(stationary_period_s)))
    gd = np.rad2deg(g)
    out = np.empty_like(g)
    for k in range(g.shape[0]):
        b.update(gd[k])
        out[k] = b.get_offset()
    return np.deg2rad(out)


#: name -> function(gyro_radps, rate_hz, accel_mps2) -> (N, 3) bias, rad/s
BASELINES: dict[str, Callable[..., np.ndarray]] = {
    'none': no_compensation,
    'startup_bias_10s': startup_bias,
    'imu_tools_steady_state': imu_tools_steady_state,
    'last_stationary_window': last_stationary_window,
    'kalman_random_walk': kalman_random_walk,
}
PEERS: dict[str, Callable[..., np.ndarray]] = {
    'vqf': vqf_bias,
    'imufusion_bias': fusion_bias,
}


def run_all(gyro_radps: ArrayLike, rate_hz: float, accel_mps2: ArrayLike | None = None,
            include_peers: bool = True) -> dict[str, np.ndarray]:
    """Every baseline (and peer) on one recording: name -> (N, 3) bias estimate, rad/s."""
    out = {name: fn(gyro_radps, rate_hz, accel_mps2) for name, fn in BASELINES.items()}
    if include_peers:
        out.update({name: fn(gyro_radps, rate_hz, accel_mps2) for name, fn in PEERS.items()})
    return out
