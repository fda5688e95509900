"""The online drift compensator: one object, driven sample by sample by the ROS node and by
whole arrays in ``fogdc replay`` — the same arithmetic either way.

:meth:`Compensator.process` runs five named stages on every chunk of N samples, per gyro
axis (DESIGN.md data flow):

1. **validate** (:meth:`Compensator._validate`): non-finite, out-of-range, frozen samples and
   stamps that do not increase are rejected before anything else and never touch the state.
2. **gate** (:meth:`Compensator._gate`): raw training gate g(k) from ``training_mode``
   (reference fresh, own or external rest detector) and the training source

       s(k) = omega(k) - known(k)      known = reference rate when training against it,
                                       else Earth rate if latitude and orientation are
                                       known, else 0

3. **targets** (:meth:`Compensator._targets`): StreamingDenoiser(W, H, D) gives the
   denoising target d(j) = wavelet-thresholded s at j (eq. 1), ready at the hop end
   k in [j+D, j+D+H-1]; the gate is eroded by the denoiser support so that a target never
   mixes in samples where training was not allowed.
4. **train/predict** (:meth:`Compensator._train_predict`): features x(k) from the inputs
   (time, temperature, dT/dt, rate) give the wavelons h(k) (eq. 5); at each hop end the
   :class:`~fog_drift_compensator.wnn.drls.DRLS` estimator (one output per axis) takes
   eq. (15) on every gated (h(j), d(j)) that became ready, then drift(k) = w . h(k)
   (eq. 4, current weights).
4b. **aid** (:meth:`Compensator._aid`, ``accel_aiding``): in motion, the drift's components
   perpendicular to gravity corrected from the tilt of a gravity-direction tracker against
   the accelerometer (:mod:`fog_drift_compensator.aiding`); faded at rest.
5. **carry** (:meth:`Compensator._carry`): the wavelons and gate of the last W samples are
   kept for the targets of the next chunk; corrected(k) = omega(k) - drift(k).

Causality: drift(k) uses only samples <= k (targets are ready only after their window is
complete).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.aiding import AidingState, _aiding_kernel
from fog_drift_compensator.config import (
    GRADE_PRESETS,
    PARAMETER_SPECS,
    RUNTIME_PARAMETERS,
    SENSOR_GRADES,
    CompensatorConfig,
    ParamSpec,
)
from fog_drift_compensator.denoise.streaming import StreamingDenoiser
from fog_drift_compensator.denoise.wavelet import support_radius
from fog_drift_compensator.errors import ConfigError, StateFileError
from fog_drift_compensator.fileio import atomic_path
from fog_drift_compensator.frames import DPH_PER_RADPS, G0, earth_rate_sensor
from fog_drift_compensator.jit import njit
from fog_drift_compensator.wnn.drls import DRLS, _drls_gain_step
from fog_drift_compensator.wnn.network import WaveletNetwork, _wavelon

__all__ = [
    'PARAMETER_SPECS',
    'RUNTIME_PARAMETERS',
    'CompensationResult',
    'Compensator',
    'CompensatorConfig',
    'ParamSpec',
]

_AXIS_INDEX = {'x': 0, 'y': 1, 'z': 2}
_F64 = np.dtype(np.float64)
_BOOL = np.dtype(np.bool_)
_NO_ACCEL = np.empty((0, 3))  # the accelerations of :func:`_validate_kernel` when absent
STATE_VERSION = 1

#: Growth of the rest detector's noise floor per completed window (it doubles in ~350
#: windows without a quieter one), so that it follows a sensor that becomes noisier.
FLOOR_RISE = 1.002
#: Preset table in the kernel's layout (grades in SENSOR_GRADES order, 'auto' excluded).
_GRADES = [g for g in SENSOR_GRADES if g != 'auto']
_GRADE_ARW = np.array([GRADE_PRESETS[g]['arw_below_deg_rt_h'] for g in _GRADES])
_GRADE_STD = np.array([GRADE_PRESETS[g]['gyro_std_radps'] for g in _GRADES])
_GRADE_MAX = np.array([GRADE_PRESETS[g]['gyro_max_radps'] for g in _GRADES])
_GRADE_ACC = np.array([GRADE_PRESETS[g]['accel_std_mps2'] for g in _GRADES])
_GRADE_AID_TAU = np.array([GRADE_PRESETS[g]['accel_aiding_tau_s'] for g in _GRADES])


def _explicit(v: float) -> float:
    """An explicit rest threshold (> 0), or NaN for 0 = from ``sensor_grade``."""
    return float(v) if v > 0.0 else math.nan


def chi2_window_factor(m: int, z: float = 3.09) -> float:
    """Variance ratio s^2 / sigma_floor^2 below which a window of m samples is at rest.

    The chi-square quantile chi2_{m-1}(1 - alpha) / (m - 1) (Wilson-Hilferty, z = 3.09:
    alpha = 1e-3) of the window variance of white noise, divided by the expected smallest
    ratio over many windows, 1 - 2.5 sqrt(2 / (m - 1)) (at least 0.3), since the floor
    sigma_floor^2 is the smallest window variance seen. m = 100: 2.32 (std ratio 1.52).
    """
    nu = max(int(m) - 1, 1)
    q = (1.0 - 2.0 / (9.0 * nu) + z * math.sqrt(2.0 / (9.0 * nu))) ** 3
    return q / max(0.3, 1.0 - 2.5 * math.sqrt(2.0 / nu))


@dataclass
class CompensationResult:
    """Output of :meth:`Compensator.process` for N input samples."""

    drift_radps: np.ndarray  # (N, 3)
    corrected_radps: np.ndarray  # (N, 3)
    valid: np.ndarray  # (N,) bool
    training: np.ndarray  # (N,) bool, raw gate decision per sample
    drift_std_radps: np.ndarray  # (3,)


# ---------------------------------------------------------------------------- kernel state

@dataclass
class TemperatureFilterState:
    """Causal smoothing of the temperature and of its rate (network inputs, eq. 5)."""

    have: bool = False  # a finite temperature has been seen
    T_filtered_degC: float = 0.0
    rate_filtered_degC_per_min: float = 0.0
    t_prev_s: float = 0.0
    T_last_degC: float = math.nan  # last finite T, held over non-finite samples


@dataclass
class StationaryDetectorState:
    """Rolling window of the rest detector (:func:`_stationary_kernel`) over m samples, with
    the sensor's own noise floor tracked over completed windows (self-calibration)."""

    ring_g: np.ndarray  # (m, 3) gyro, rad/s
    ring_a: np.ndarray  # (m,) |accel|, m/s^2
    sum_g: np.ndarray  # (3,) sum of the gyro samples in the ring
    sum_gg: np.ndarray  # (3,) sum of their squares
    floor_g: np.ndarray  # (3,) noise floor: smallest window variance per gyro axis, (rad/s)^2
    best: np.ndarray  # (4,) closest approach to rest: [max ratio, std, |mean|, accel ratios]
    sum_a: float = 0.0  # sum of |accel| in the ring
    sum_aa: float = 0.0  # sum of its squares
    pos: int = 0  # next ring slot
    count: int = 0  # samples in the ring (<= m)
    pushes: int = 0  # samples pushed so far (the sums are recomputed every m)
    accel_seen: bool = False
    floor_a: float = math.inf  # noise floor of |accel| (smallest window variance), (m/s^2)^2
    have_floor: bool = False
    t_mark_s: float = math.nan  # stamp of the sample after the last completed window
    dt_s: float = math.nan  # sample interval measured over the last completed window
    grade: int = -1  # inferred grade, index into _GRADES (-1 = not yet known)

    @classmethod
    def empty(cls, m: int) -> StationaryDetectorState:
        best = np.array([math.inf, math.inf, math.inf, math.inf])
        return cls(np.zeros((m, 3)), np.zeros(m), np.zeros(3), np.zeros(3),
                   np.full(3, math.inf), best)

    @property
    def window(self) -> int:
        return int(self.ring_a.shape[0])

    @property
    def arw_deg_rt_h(self) -> float:
        """Angle random walk of the quietest gyro axis from the noise floor, deg/sqrt(h)
        (NaN before the first window; constant axes, without a gyro, left out)."""
        if not (self.have_floor and np.isfinite(self.dt_s) and self.dt_s > 0):
            return math.nan
        live = self.floor_g[self.floor_g > CONSTANT_AXIS_VAR]
        if live.size == 0:
            return math.nan
        return float(math.sqrt(float(np.min(live)) * self.dt_s) * DPH_PER_RADPS / 60.0)


@dataclass
class FrozenDetectorState:
    """Run of bit-identical gyro triads (:func:`_frozen_kernel`)."""

    # previous accepted triad, then the repeat statistics and the limit in force
    last: np.ndarray = field(default_factory=lambda: np.zeros(FROZEN_STATE_SIZE))
    run: int = 0  # repetitions of ``last`` so far
    have_last: bool = False


@dataclass
class CarriedHistory:
    """Rows of the last ``cap`` valid samples, kept for targets that become ready later."""

    H: np.ndarray  # (R, n, L) wavelons h (R = 3 with per-axis features, else 1)
    gate: np.ndarray  # (n,) raw training gate
    cap: int  # = window_size W
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) stamps, s
    noise: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (n, 4) measured noise


@dataclass
class StreamState:
    """Bookkeeping of the valid input stream: time base, last training, health, held drift."""

    t0_s: float | None = None  # stamp of the first valid sample (origin of the time input)
    t_last_s: float = -math.inf  # stamp of the last valid sample
    dt_ema_s: float = math.nan  # smoothed sample interval
    last_train_index: int = -1  # global index of the last hop end that trained
    degraded: bool = False
    drift_last: np.ndarray = field(default_factory=lambda: np.zeros(3))  # of the last valid
    # training support: range of the network inputs over the samples with the gate open,
    # per feature matrix (R, n_inputs); +inf / -inf before any
    support_lo: np.ndarray | None = None
    support_hi: np.ndarray | None = None


@dataclass
class TrainingEvidence:
    """What the training gate saw (sums over the stream: the same for arrays and samples);
    :meth:`Compensator.warnings` reads it."""

    gate_open: int = 0  # samples with the raw training gate open
    gate_run: int = 0  # current run of open-gate samples
    gate_run_max: int = 0  # longest run of open-gate samples
    reference_seen: int = 0  # samples that came with a reference input
    reference_fresh: int = 0  # ... of which fresh (finite)
    targets_gated: int = 0  # denoised targets inside the eroded gate (finite)
    targets_implausible: int = 0  # ... of which |d| >= drift_max_radps on some axis
    implausible_max_radps: float = 0.0  # the largest such |d|


@dataclass
class _Inputs:
    """The N samples of one :meth:`Compensator.process` call (optional channels None)."""

    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray | None  # (N, 3) m/s^2
    temperature: np.ndarray | None  # (N,) degC, NaN = not available
    orientation: np.ndarray | None  # (N, 4) xyzw, sensor -> ENU
    reference: np.ndarray | None  # (N, 3) rad/s, NaN rows = not fresh
    stationary: np.ndarray | None  # (N,) bool, external zero-velocity flag

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    def take(self, rows: np.ndarray) -> _Inputs:
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[rows]
        return _Inputs(self.t[rows], self.gyro[rows], pick(self.accel),
                       pick(self.temperature), pick(self.orientation), pick(self.reference),
                       pick(self.stationary))


@dataclass
class _Targets:
    """Training targets that became ready in this chunk, in the order they are trained.

    Rows index the carried history followed by the chunk (row ``n_hist`` = first sample of
    the chunk).
    """

    rows: np.ndarray  # (M,) row of sample j
    at: np.ndarray  # (M,) chunk index of the hop end at which d(j) is ready
    d: np.ndarray  # (M, 3) denoised training source d(j) (eq. 1)
    gated: np.ndarray  # (M,) eroded training gate at j
    gate_all: np.ndarray  # (n_hist + n,) raw gate of history + chunk
    n_hist: int


# ---------------------------------------------------------------------------- compiled kernels

#: a window variance at or below this, (rad/s)^2, is an axis without a gyro (constant, e.g.
#: the zeros a single-axis unit's driver fills in): std 1e-12 rad/s, 2e-7 deg/h, far below
#: the white noise of any gyro over a window
CONSTANT_AXIS_VAR = 1e-24


@njit(cache=True)
def _quietest(v0, v1, v2):
    """Smallest of three per-axis noise variances above CONSTANT_AXIS_VAR (NaN if none):
    an axis without a gyro must not make the sensor look navigation-grade."""
    q = np.inf
    for v in (v0, v1, v2):
        if v > CONSTANT_AXIS_VAR and v < q:
            q = v
    return q if np.isfinite(q) else np.nan


@njit(cache=True, inline='always')
def _floor_update(floor, var, mean, have, rise):
    """The noise floor after a completed window of variance ``var`` and mean ``mean``: the
    smallest window variance, rising by ``rise`` per window. A window that does not vary
    (every value the same, to rounding: a dead axis, or a live one quantized coarser than
    its noise between two changes of its output) says nothing of the noise: it sets the
    floor only when there is none yet (1e-30, an axis that is constant so far) and leaves it
    as it is otherwise; a varying window replaces such a constant floor."""
    varies = var > CONSTANT_AXIS_VAR + 1e-12 * mean * mean
    if not have:
        return var if varies else 1e-30
    if not varies:
        return floor
    if floor <= CONSTANT_AXIS_VAR:
        return var
    return min(floor * rise, var)


@njit(cache=True, nogil=True)
def _stationary_kernel(t, g, an, ring_g, ring_a, sum_g, sum_gg, floor_g, best, sum_a, sum_aa,
                       pos, count, pushes, accel_seen, floor_a, have_floor, t_mark, dt_w,
                       grade, std_g, max_g, std_a, fixed_grade, chi2_factor, floor_rise,
                       grade_arw, grade_std, grade_max, grade_acc, out, noise):
    """Rolling rest detector over the last m = len(ring_a) samples (causal).

    t (n,) stamps, g (n, 3) gyro, an (n,) |accel| (NaN = not available: the last value is
    held). out[k] = over a full window, every axis std_j < T_std_j and |mean_j| < T_max
    (and, once an accelerometer has been seen, std |a| < T_acc). Thresholds: an explicit
    value (std_g, max_g, std_a finite) wins; otherwise the preset of the grade (fixed_grade
    >= 0, else the grade inferred from the measured noise). For the std tests the preset is
    only a cap: the test is a chi-square test of the window variance against the sensor's
    own white-noise level,

        s_j^2 / sigma_j^2 < chi2_factor   (chi2_{m-1} quantile / (m-1), corrected for the
                                           floor being a minimum over windows)

    with sigma_j^2 the noise floor: the smallest variance of a completed window (every m
    pushes), rising by floor_rise per window so that it follows a noisier sensor. The grade
    is inferred from the angle random walk sqrt(min_j sigma_j^2 dt): the first of
    grade_arw (deg/sqrt(h)) that it is below. Sums are recomputed exactly from the ring every
    m pushes. best[:] keeps the closest approach to the thresholds (largest of the three
    ratios, then each ratio at that sample). noise[k] = [sigma_x^2, sigma_y^2, sigma_z^2, dt]
    as they stand after sample k (NaN before the first completed window). Returns the
    scalar state.
    """
    m = ring_a.shape[0]
    ngr = grade_arw.shape[0]
    for k in range(g.shape[0]):
        if not np.isfinite(t_mark):
            t_mark = t[k]
        a = an[k]
        if np.isfinite(a):
            accel_seen = True
        else:
            a = ring_a[(pos - 1) % m] if count > 0 else 0.0
        if count == m:
            for j in range(3):
                old = ring_g[pos, j]
                sum_g[j] -= old
                sum_gg[j] -= old * old
            olda = ring_a[pos]
            sum_a -= olda
            sum_aa -= olda * olda
        for j in range(3):
            v = g[k, j]
            ring_g[pos, j] = v
            sum_g[j] += v
            sum_gg[j] += v * v
        ring_a[pos] = a
        sum_a += a
        sum_aa += a * a
        pos = (pos + 1) % m
        if count < m:
            count += 1
        pushes += 1
        if pushes % m == 0:  # exact refresh; a completed window updates the noise floor
            for j in range(3):
                sum_g[j] = 0.0
                sum_gg[j] = 0.0
            sum_a = 0.0
            sum_aa = 0.0
            for i in range(count):
                for j in range(3):
                    v = ring_g[i, j]
                    sum_g[j] += v
                    sum_gg[j] += v * v
                sum_a += ring_a[i]
                sum_aa += ring_a[i] * ring_a[i]
            if count == m:
                for j in range(3):
                    mean = sum_g[j] / m
                    var = max(sum_gg[j] / m - mean * mean, 1e-30)
                    floor_g[j] = _floor_update(floor_g[j], var, mean, have_floor, floor_rise)
                ma = sum_a / m
                va = max(sum_aa / m - ma * ma, 1e-30)
                if accel_seen:
                    floor_a = min(floor_a * floor_rise, va) if np.isfinite(floor_a) else va
                have_floor = True
                if t[k] > t_mark:
                    dt_w = (t[k] - t_mark) / (m - 1)
                t_mark = np.inf  # the next sample starts the next window
                fl = _quietest(floor_g[0], floor_g[1], floor_g[2])
                if np.isfinite(dt_w) and dt_w > 0.0 and np.isfinite(fl):
                    arw = np.sqrt(fl * dt_w) * (180.0 / np.pi) * 60.0
                    grade = ngr - 1
                    for i in range(ngr - 1):
                        if arw < grade_arw[i]:
                            grade = i
                            break
        gi = fixed_grade if fixed_grade >= 0 else grade
        ok = count == m and (gi >= 0 or (np.isfinite(std_g) and np.isfinite(max_g)))
        if ok:
            r_std = 0.0
            r_mean = 0.0
            tmax = max_g if np.isfinite(max_g) else grade_max[gi]
            for j in range(3):
                mean = sum_g[j] / m
                var = sum_gg[j] / m - mean * mean
                if var < 0.0:
                    var = 0.0
                if np.isfinite(std_g):
                    tv = std_g * std_g
                elif fixed_grade < 0:
                    tv = min(chi2_factor * floor_g[j], grade_std[gi] * grade_std[gi])
                else:
                    tv = grade_std[gi] * grade_std[gi]
                r = var / tv if tv > 0.0 else np.inf
                r_std = max(r_std, np.sqrt(r))
                r_mean = max(r_mean, abs(mean) / tmax if tmax > 0.0 else np.inf)
            r_acc = 0.0
            if accel_seen:
                ma = sum_a / m
                va = sum_aa / m - ma * ma
                if va < 0.0:
                    va = 0.0
                if np.isfinite(std_a):
                    ta = std_a * std_a
                elif fixed_grade < 0 and np.isfinite(floor_a):
                    ta = min(chi2_factor * floor_a, grade_acc[gi] * grade_acc[gi])
                else:
                    ta = grade_acc[gi] * grade_acc[gi]
                r_acc = np.sqrt(va / ta) if ta > 0.0 else np.inf
            worst = max(r_std, max(r_mean, r_acc))
            if worst < best[0]:
                best[0] = worst
                best[1] = r_std
                best[2] = r_mean
                best[3] = r_acc
            ok = worst < 1.0
        out[k] = ok
        if have_floor:
            for j in range(3):
                noise[k, j] = floor_g[j]
            noise[k, 3] = dt_w
        else:
            for j in range(4):
                noise[k, j] = np.nan
    return (sum_a, sum_aa, pos, count, pushes, accel_seen, floor_a, have_floor, t_mark,
            dt_w, grade)


@njit(cache=True, nogil=True)
def _shrink_kernel(pred, e, at, sse, n, n_cap, kappa, out):
    """out[i] = pred[i] p^2 / (p^2 + s_b^2) with s_b^2 = kappa (sse / n) / min(n, n_cap)
    from the finite a-priori errors e[u] of the updates with at[u] <= i, summed in order
    onto (sse, n) (:meth:`Compensator._shrink`)."""
    m = at.shape[0]
    u = 0
    for i in range(pred.shape[0]):
        while u < m and at[u] <= i:
            if np.isfinite(e[u]):
                sse += e[u] * e[u]
                n += 1.0
            u += 1
        p = pred[i]
        var_b = 0.0
        if n > 0.0:
            var_b = kappa * (sse / max(n, 1.0)) / max(min(n, n_cap), 1.0)
        p2 = p * p
        out[i] = p * (p2 / (p2 + var_b)) if p2 + var_b > 0.0 else p


@njit(cache=True, nogil=True)
def _support_kernel(X, gate, lo, hi, clamp, Xc, changed):
    """Training support of the network inputs over a chunk (``input_support``): lo, hi
    (n_in,) the range of the inputs over the samples with the training gate open so far,
    extended in place by the chunk's gated rows X (n, n_in); with ``clamp`` every row
    clipped to the support as it is at that row (including the row itself), Xc, and
    ``changed`` where the clip moved an input. Returns False (nothing changed) if X holds a
    non-finite value (the caller then follows numpy's NaN rules)."""
    n, m = X.shape
    inside = True
    for k in range(n):
        for j in range(m):
            x = X[k, j]
            if not np.isfinite(x):
                return False
            if not (x >= lo[j] and x <= hi[j]):
                inside = False
    clip = clamp and not inside
    for k in range(n):
        if gate[k]:
            for j in range(m):
                x = X[k, j]
                if x < lo[j]:
                    lo[j] = x
                if x > hi[j]:
                    hi[j] = x
        if not clip:
            continue
        for j in range(m):
            x = X[k, j]
            xc = x
            if np.isfinite(lo[j]) and np.isfinite(hi[j]):
                xc = min(max(x, lo[j]), hi[j])
            Xc[k, j] = xc
            if xc != x:
                changed[k] = True
    return True


#: Prior log-odds, nats, of the random walk alone against the bias-rate model in the
#: model selection of :func:`_bias_state_kernel` (``bias_state_rate_select_s``): the rate
#: model carries the output where its forgotten evidence exceeds the walk's by more than
#: this. 0 (even odds: the evidence alone decides) among 0, 0.5, 1, 2 and 5, with 10 s of
#: forgetting (30 s lost the ramp unit test, test_rate_state_follows_a_ramp_without_lag, as
#: did 2 and 5 nats): the lowest mean absolute heading contribution over the six scenarios
#: of benchmarks/heading_budget.py (two generators, seeds 21-26); 1 nat, the first choice
#: made on the project simulator's records alone, leaned toward the walk on the larger
#: warm-up of the independent generator (docs/heading_budget.md).
RATE_PRIOR_NATS = 0.0
#: Samples of one :meth:`Compensator.process` call computed at once; a longer call is run
#: in pieces of this many (the same result, bounded memory).
MAX_CALL_SAMPLES = 1 << 17
#: Largest sample interval, s, taken for a gyro's (below 0.5 Hz): above it the stamps are
#: most likely not seconds (milliseconds or nanoseconds given as ``t_s``), and
#: :meth:`Compensator.warnings` says so.
MAX_PLAUSIBLE_INTERVAL_S = 2.0
#: A drift estimate beyond this many times ``drift_max_radps`` (the plausibility bound of
#: the training targets), or a non-finite one, is a diverged network (eq. 15 with a small
#: forgetting factor, ``config/paper.yaml``: outputs of 1e299 rad/s, finite): the sample
#: gets 0 and the axis restarts from its initial state (``Compensator._train_predict``, the
#: one-sample path alike).
DIVERGED_FACTOR = 10.0
#: Columns of the bias state per axis (``Compensator._bias_kf``): b, P00, t_last, r, P01,
#: P11 (the bias-rate model), acc_prev (the network output at the previous sample), b_w,
#: P_w (the random walk alone), llr (the rate model's forgotten log-likelihood ratio).
BIAS_KF_COLUMNS = 10


@njit(cache=True, inline='always')
def _rate_weight(llr):
    """Weight of the bias-rate model in the output: its posterior probability against the
    random walk alone, from their log-likelihood ratio ``llr`` and the prior odds
    ``RATE_PRIOR_NATS``."""
    return 1.0 / (1.0 + np.exp(RATE_PRIOR_NATS - llr))


@njit(cache=True)
def _bias_output_var(kf, select):
    """Variance of the bias state's output (one axis' ``kf`` row): P00, or with the model
    selection the mixture's, p P00 + (1 - p) P_w + p (1 - p) (b - b_w)^2."""
    if not select:
        return kf[1]
    p = _rate_weight(kf[9])
    d = kf[0] - kf[7]
    return p * kf[1] + (1.0 - p) * kf[8] + p * (1.0 - p) * d * d


# error_model='numpy' as for the DRLS step it inlines (its division loop then vectorises);
# no denominator here can be 0 (P + sigma^2 > 0, tau > 0 by the configuration's range).
@njit(cache=True, nogil=True, error_model='numpy')
def _bias_state_kernel(w, U, H_src, rows, d_upd, at, H_pred, src, gate, t, noise, lam,
                       gain_limit, step_mode, sse, n_errors, shrink, n_cap, kappa, level, tau,
                       tau_r, plaus, kf, y, e, anchor, tau_sel):
    """Network (eq. 15) and random-walk bias state b of one axis over the n samples of a
    chunk. For every sample i: first the network updates due (targets u with at[u] <= i, in
    order, as :meth:`DRLS.update_predict`; those with at[u] >= n after the last sample)

        y_u = w . h(j_u);  eq. (15) on (h(j_u), d_u)
        level only: b -= w' . h(j_u) - y_u   (w' after the step: the output at the trained
                                              inputs does not move; the difference as the
                                              step's own sum, :func:`_drls_gain_step`)

    then, with the training gate open at i, a Kalman update of b on the training source
    s(i) itself (no denoiser lag; its white noise is what the rest detector measured):

        P += q (t(i) - t_last),  q = sigma^2 dt / tau^2        random walk since the last
        K  = P / (P + sigma^2),  b += K (s(i) - w . h(i) - b),  P = (1 - K) P

    With ``tau_r`` > 0 the state is [b, r], bias and bias rate (an integrated random walk
    beside the random walk, the usual INS model of a bias with a trend: a warm-up or a
    temperature ramp is followed without the lag r tau of a random walk alone):

        D = t(i) - t_last,  S = sigma^2 dt / tau_r^4
        b += r D,  P = F P F' + [[q D + S D^3/3, S D^2/2], [S D^2/2, S D]],  F = [[1, D], [0, 1]]
        K = P[:, 0] / (P00 + sigma^2),  [b, r] += K (s(i) - w . h(i) - b),  P -= K P[0, :]

    Between gated samples nothing is propagated: the output holds b (no extrapolation with
    r while the gate is closed; the trend only enters through the next update).

    With ``anchor`` (and ``level``), at a gated sample the change of the network output
    since the previous sample is taken out of b first, b -= w . h(i) - acc_prev (acc_prev
    moved with the network updates as b is): at rest the output is the bias state's own
    filter of s(i), not disturbed by the network's variation with its inputs (which the
    bias state would otherwise follow with its lag); while the gate is closed the output is
    the last rest's level plus the network's change since (the network bridges motion).

    With ``tau_sel`` > 0 (and ``tau_r`` > 0) a random walk alone, [b_w, P_w], runs beside
    the bias-rate model on the same innovations, and the output mixes the two by the rate
    model's posterior weight p = 1 / (1 + exp(RATE_PRIOR_NATS - llr)), llr their
    predictive log-likelihood ratio forgotten over tau_sel,

        llr = llr exp(-D / tau_sel) + log N(s - w.h - b; P + sigma^2)
                                    - log N(s - w.h - b_w; P_w + sigma^2),
        z = w . h(i) + p b + (1 - p) b_w,  P_out = p P + (1 - p) P_w + p (1 - p) (b - b_w)^2

    (a two-model selection without state mixing): the rate model where the drift has a
    trend the walk lags (a warm-up ramp), the walk where it has none (a level, whose slow
    curvature the rate model over- and undershoots: docs/heading_budget.md).

    (skipped where |s(i)| >= plaus + 5 sigma: beyond the plausibility bound), and the output
    y[i] = z z^2 / (z^2 + V), z = w . h(i) + b (with ``shrink``, else z): shrunk toward 0 by
    its own variance V, the bias state's P plus, without ``level``, the network's s_b^2 of
    :func:`_shrink_kernel`. With ``level`` the bias state carries the drift level and the
    network only how the drift varies with its inputs (for constant inputs the output is the
    bias state alone); without, b is the running residual of the network (its lag and
    estimation noise pass into the output). sigma^2 is the quietest axis' white-noise
    variance (an axis that moves in every window, e.g. one trained against a reference,
    would count its motion as noise). kf = [b, P00, t_last, r, P01, P11, acc_prev, b_w, P_w,
    llr] in place (``BIAS_KF_COLUMNS``); e (M,) the network's a-priori errors. Returns the
    new (sse, n_errors)."""
    m = at.shape[0]
    n = H_pred.shape[0]
    L = w.shape[0]
    b = kf[0]
    P = kf[1]
    t_last = kf[2]
    rb = kf[3]
    P01 = kf[4]
    P11 = kf[5]
    acc_prev = kf[6]
    bw = kf[7]
    Pw = kf[8]
    llr = kf[9]
    anchored = anchor and level
    select = tau_sel > 0.0 and tau_r > 0.0
    D_last = -1.0
    fade = 1.0
    u = 0
    for i in range(n + 1):
        while u < m and (i == n or at[u] <= i):
            r = rows[u]
            yu = 0.0
            for a in range(L):
                yu += w[a] * H_src[r, a]
            eu = d_upd[u] - yu  # (15c), the sum of _drls_step (computed once)
            moved = 0.0
            if np.isfinite(eu):
                # (15b, a); moved = w_new . h - w . h, the output's change at the trained inputs
                moved = _drls_gain_step(w, U, H_src[r], eu, lam, gain_limit, step_mode)
            else:
                eu = np.nan  # state untouched
            e[u] = eu
            if np.isfinite(eu):
                sse += eu * eu
                n_errors += 1.0
                if level:
                    b -= moved
                    bw -= moved
                    acc_prev += moved  # NaN stays NaN (no sample yet)
            u += 1
        if i == n:
            break
        acc = 0.0
        for a in range(L):
            acc += w[a] * H_pred[i, a]
        var = _quietest(noise[i, 0], noise[i, 1], noise[i, 2])
        dt = noise[i, 3]
        si = src[i]
        if (gate[i] and np.isfinite(si) and np.isfinite(var) and var > 0.0
                and np.isfinite(dt) and dt > 0.0 and abs(si) < plaus + 5.0 * np.sqrt(var)):
            if anchored and np.isfinite(acc_prev):
                b -= acc - acc_prev
                bw -= acc - acc_prev
            if np.isfinite(t_last) and t[i] > t_last:
                D = t[i] - t_last
                q = var * dt / (tau * tau) * D
                P += q
                Pw += q
                if tau_r > 0.0:
                    S = var * dt / (tau_r * tau_r * tau_r * tau_r)
                    b += rb * D
                    P += D * (2.0 * P01 + D * P11) + S * D * D * D / 3.0
                    P01 += D * P11 + 0.5 * S * D * D
                    P11 += S * D
                if select:
                    if D != D_last:  # uniform sampling: one exp per chunk
                        fade = np.exp(-D / tau_sel)
                        D_last = D
                    llr *= fade
            t_last = t[i]
            K = P / (P + var)
            inn = si - acc - b
            if select:
                S1 = P + var
                S0 = Pw + var
                inw = si - acc - bw
                llr -= 0.5 * (inn * inn / S1 - inw * inw / S0 + np.log(S1 / S0))
                Kw = Pw / S0
                bw += Kw * inw
                Pw = (1.0 - Kw) * Pw
            b += K * inn
            if tau_r > 0.0:
                K1 = P01 / (P + var)
                rb += K1 * inn
                P11 -= K1 * P01
                P01 = (1.0 - K) * P01
            P = (1.0 - K) * P
            if not select:  # the walk alone follows the output (ready if selection starts)
                bw = b
                Pw = P
                llr = 0.0
        acc_prev = acc
        if select:
            p = _rate_weight(llr)
            tot = acc + p * b + (1.0 - p) * bw
            v = p * P + (1.0 - p) * Pw + p * (1.0 - p) * (b - bw) * (b - bw)
        else:
            tot = acc + b
            v = P
        if shrink:  # Wiener gain by the output's own variance
            if not level and n_errors > 0.0:
                v += kappa * (sse / max(n_errors, 1.0)) / max(min(n_errors, n_cap), 1.0)
            t2 = tot * tot
            if t2 + v > 0.0:
                tot = tot * (t2 / (t2 + v))
        y[i] = tot
    kf[0] = b
    kf[1] = P
    kf[2] = t_last
    kf[3] = rb
    kf[4] = P01
    kf[5] = P11
    kf[6] = acc_prev
    kf[7] = bw
    kf[8] = Pw
    kf[9] = llr
    return sse, n_errors


#: Per-sample forgetting of the repeat statistics of :func:`_frozen_kernel` (a memory of
#: 20 000 samples: 200 s at 100 Hz).
FROZEN_FORGET = 1.0 - 1.0 / 20000.0
#: Probability, under the sensor's own repeat rate, that a live run of identical triads
#: reaches the frozen limit (:func:`_frozen_kernel`).
FROZEN_FALSE_ALARM = 1e-6
#: Size of ``FrozenDetectorState.last``: the previous triad, then R, N and the limit in force.
FROZEN_STATE_SIZE = 6


@njit(cache=True, nogil=True)
def _frozen_kernel(g, ok, last, run, have_last, lim, out):
    """out[k] = sample k repeats the previous accepted gyro triad bit for bit, from the
    L-th repetition on, L the limit in force: ``lim`` (``frozen_samples``) for a sensor whose
    triads change from sample to sample, and longer for one whose output repeats as it lives
    (a gyro quantized coarser than its noise):

        L = max(lim, 1 + ceil(ln(FROZEN_FALSE_ALARM) / ln p)),   p = R / N,

    p the probability that a repeat is followed by another, from the runs that ended before
    (a run of r >= 1 repeats adds r - 1 to R and r to N; both forgotten by FROZEN_FORGET per
    sample; a run that reached the limit was judged frozen and adds nothing), so that a live
    run that has started reaches L with probability FROZEN_FALSE_ALARM. last
    (FROZEN_STATE_SIZE,) = [previous triad, R, N, L] in place (L = 0 before the first run
    ends: lim); returns (run, have_last)."""
    lim_cur = last[5] if last[5] > 0.0 else float(lim)
    for k in range(g.shape[0]):
        if not ok[k]:
            continue
        same = have_last
        if same:
            for j in range(3):
                if g[k, j] != last[j]:
                    same = False
                    break
        if same:
            run += 1
        else:
            if have_last:  # a run of run + 1 samples ended: into the repeat statistics
                f = FROZEN_FORGET ** (run + 1)
                last[3] *= f
                last[4] *= f
                if 1 <= run < lim_cur:
                    last[3] += run - 1
                    last[4] += run
                lim_cur = float(lim)
                if last[4] > 0.0 and last[3] > 0.0:
                    need = 1.0 + np.ceil(np.log(FROZEN_FALSE_ALARM)
                                         / np.log(last[3] / last[4]))
                    if need > lim_cur:
                        lim_cur = min(need, 1e15)
                last[5] = lim_cur
            run = 0
            for j in range(3):
                last[j] = g[k, j]
            have_last = True
        out[k] = run >= lim_cur
    return run, have_last


@njit(cache=True, inline='always')
def _row_check(x, k, bound):
    """(every element finite, every |element| < bound) of the three columns of row k."""
    fin = True
    inr = True
    for j in range(3):
        v = x[k, j]
        if not np.isfinite(v):
            fin = False
        if not abs(v) < bound:
            inr = False
    return fin, inr


@njit(cache=True, nogil=True)
def _validate_kernel(t, g, a, has_a, max_rate, max_accel, t_last, frz_last, frz_run,
                     frz_have, lim, valid, frozen, counts):
    """Stage 1 over a chunk (:meth:`Compensator._validate`) in one compiled pass: finite
    (stamp, gyro and, with ``has_a``, accelerations), in range (|gyro| < max_rate, |accel| <
    max_accel; a non-finite sample counts as non-finite only), not frozen
    (:func:`_frozen_kernel` on the finite in-range samples, from the lim-th repetition; none
    if lim is 0), and stamped after every earlier valid sample (the running maximum from
    t_last, NaN propagating as in ``np.maximum``). valid, frozen (n,) and counts (4,) =
    rejections per reason of ``_REJECT`` written; returns the new (frz_run, frz_have)."""
    n = t.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    n_fin = 0
    n_rng = 0
    for k in range(n):
        fin, inr = _row_check(g, k, max_rate)
        fin = fin and np.isfinite(t[k])
        if has_a:
            fin_a, inr_a = _row_check(a, k, max_accel)
            fin = fin and fin_a
            inr = inr and inr_a
        if not fin:
            n_fin += 1
        elif not inr:
            n_rng += 1
        ok[k] = fin and inr
        frozen[k] = False
    if lim > 0 and n > 0:
        frz_run, frz_have = _frozen_kernel(g, ok, frz_last, frz_run, frz_have, lim, frozen)
    n_frz = 0
    n_ord = 0
    m = t_last
    for k in range(n):
        v0 = ok[k] and not frozen[k]
        tv = t[k] if v0 else -np.inf
        inc = tv > m
        if np.isnan(m) or np.isnan(tv):
            m = np.nan
        elif tv > m:
            m = tv
        if frozen[k]:
            n_frz += 1
        if v0 and not inc:
            n_ord += 1
        valid[k] = v0 and inc
    counts[0] = n_fin
    counts[1] = n_rng
    counts[2] = n_frz
    counts[3] = n_ord
    return frz_run, frz_have


@njit(cache=True, inline='always')
def _temperature_step(tk, Tk, tau, have, T_f, rate_f, t_prev, T_last):
    """One sample of :func:`_temperature_features`: (temp, rate) and the new state."""
    if not np.isfinite(Tk):
        Tk = T_last
    else:
        T_last = Tk
    if not have:
        if np.isfinite(Tk):
            have = True
            T_f = Tk
            rate_f = 0.0
        t_prev = tk
    else:
        dt = tk - t_prev
        t_prev = tk
        if dt > 0.0 and np.isfinite(Tk):
            a = 1.0 - np.exp(-dt / tau)
            tf_new = T_f + a * (Tk - T_f)
            r = (tf_new - T_f) / dt * 60.0
            T_f = tf_new
            rate_f += a * (r - rate_f)
    return T_f if have else np.nan, rate_f, have, T_f, rate_f, t_prev, T_last


@njit(cache=True)
def _hidden_row(x, owner, gain, bias, mexican, bias_unit, h):
    """Eq. (5) for one input row x (n,) of the additive layout into h (L',): the arithmetic
    of :func:`~fog_drift_compensator.wnn.network._hidden_additive`, without its array."""
    L = owner.shape[0]
    for m in range(L):
        h[m] = _wavelon(x[owner[m]] * gain[m] + bias[m], mexican)
    if bias_unit:
        h[L] = 1.0


@njit(cache=True, nogil=True)
def _temperature_features(t, T, tau, have, T_f, rate_f, t_prev, T_last):
    """Causal smoothed temperature and its rate (degC/min).

    First-order lag T_f(k) = T_f + a (T(k) - T_f), a = 1 - exp(-dt / tau), and the same lag
    on its rate (T_f(k) - T_f(k-1)) / dt. A non-finite T holds the last valid value.
    Returns (temp, rate) and the new scalar state (have, T_f, rate_f, t_prev, T_last).
    """
    n = t.shape[0]
    temp = np.empty(n)
    rate = np.empty(n)
    for k in range(n):
        temp[k], rate[k], have, T_f, rate_f, t_prev, T_last = _temperature_step(
            t[k], T[k], tau, have, T_f, rate_f, t_prev, T_last)
    return temp, rate, have, T_f, rate_f, t_prev, T_last


# ---------------------------------------------------------------------------- one-sample path
# Packed scalar state of the one-sample path (:meth:`Compensator._process_one`): float64
# ``fs`` and int64 ``iv`` slots, written back into the state dataclasses on demand.
(_F_SUM_A, _F_SUM_AA, _F_FLOOR_A, _F_T_MARK, _F_DT_W, _F_T_FILT, _F_RATE_FILT, _F_T_PREV,
 _F_T_HELD, _F_T0, _F_T_LAST, _F_DT_EMA, _F_IMPL_MAX, _F_DRIFT_LAST) = range(14)
_NF = _F_DRIFT_LAST + 3
(_I_POS, _I_COUNT, _I_PUSHES, _I_ACCEL_SEEN, _I_HAVE_FLOOR, _I_GRADE, _I_FRZ_RUN,
 _I_FRZ_HAVE, _I_T_HAVE, _I_T0_SET, _I_LAST_TRAIN, _I_DEGRADED, _I_SEEN, _I_TRAINED,
 _I_GAPS, _I_GATE_OPEN, _I_GATE_RUN, _I_GATE_RUN_MAX, _I_TG_GATED, _I_TG_IMPL, _I_DEN_LEN,
 _I_DEN_SEEN, _I_HB_LEN) = range(23)
_NI = _I_HB_LEN + 1
# configuration, float64 ``cf`` and int64 ``ci``
(_C_MAX_RATE, _C_MAX_ACCEL, _C_STD_G, _C_MAX_G, _C_STD_A, _C_CHI2, _C_FLOOR_RISE,
 _C_TEMP_TAU, _C_T_MID, _C_DRIFT_MAX, _C_LAM, _C_GAIN_LIMIT, _C_N_CAP, _C_KAPPA, _C_TAU_B,
 _C_INIT_GAIN, _C_TAU_R, _C_TAU_SEL) = range(18)
_NC = _C_TAU_SEL + 1
(_K_FROZEN_LIM, _K_FIXED_GRADE, _K_MODE, _K_STEP_MODE, _K_SHRINK, _K_LEVEL, _K_CLAMP, _K_W,
 _K_H, _K_D, _K_E, _K_MEXICAN, _K_BIAS_UNIT, _K_TEMP, _K_ANCHOR) = range(15)
_NK = _K_ANCHOR + 1
#: training_mode codes of the one-sample kernels
_MODE_CODE = {'auto': 0, 'stationary': 1, 'always': 2, 'never': 3, 'reference': 4}
#: reasons of a rejected sample, by the (negative) status of :func:`_one_front`
_REJECT = ('non_finite', 'out_of_range', 'frozen', 'non_increasing_stamp')
#: What each rejection reason means, for :meth:`Compensator.warnings`.
_REJECT_WHY = {
    'non_finite': 'NaN or inf in the stamp, the rate or the acceleration',
    'out_of_range': ('|rate| >= max_rate_radps ({c.max_rate_radps:g} rad/s) or |acceleration| '
                     '>= max_accel_mps2 ({c.max_accel_mps2:g} m/s^2): saturated or wrong units'),
    'frozen': ('the same rate triad repeated bit for bit beyond the frozen limit '
               '(frozen_samples = {c.frozen_samples}, raised by itself where the live output '
               'repeats): a stuck sensor, or a gyro quantized far coarser than its noise '
               '(then raise frozen_samples)'),
    'non_increasing_stamp': ('stamp not after the previous sample\'s (header stamps zero or '
                             'repeated, or out of order)'),
}
#: Share of the temperature samples given to :meth:`Compensator.process` (the model using
#: temperature) that must be NaN, missing or stale, for :meth:`Compensator.warnings` to say so.
TEMPERATURE_MISSING_WARN_FRACTION = 0.5
#: Temperatures outside this range, degC, are no gyro's (operating ranges reach about -55 to
#: +125 degC): at least REJECTED_WARN_FRACTION of them is said (Kelvin or Fahrenheit?).
TEMPERATURE_PLAUSIBLE_DEGC = (-80.0, 150.0)
#: Share of the samples given with ``latitude_deg`` set that must lack an orientation for
#: :meth:`Compensator.warnings` to say that the Earth rate is not removed there.
ORIENTATION_MISSING_WARN_FRACTION = 0.05
#: Share of the samples given to the compensator that one rejection reason must reach to be
#: warned about (``Compensator.warnings``; each rejection is also counted in ``stats``).
REJECTED_WARN_FRACTION = 0.01


#: A gyro |mean| above this (rad/s; 5.7 deg/s, beyond a consumer MEMS gyro's 1-5 deg/s
#: bias) while the accelerometer is at rest gets the units hint (:func:`_units_hint`):
#: rates in deg/s read as rad/s are 57 times too large.
UNITS_HINT_BIAS_RADPS = 0.1


def _bias_bound_hint(th: dict, c: CompensatorConfig) -> str:
    """The "never stationary" warning's hint when only the |mean| bound failed at the
    window closest to rest (its noise and the accelerometer passed): a sensor at rest whose
    bias exceeds the bound (a consumer MEMS gyro's 1-5 deg/s)."""
    std, mean, acc = (float(th[k]) for k in ('closest_std_ratio', 'closest_mean_ratio',
                                             'closest_accel_ratio'))
    if not (std < 1.0 and acc < 1.0 and mean >= 1.0 and np.isfinite(mean)):
        return ''
    bias = mean * float(th['gyro_max_threshold_radps'])
    return (f'; only the |mean| bound failed there: if the sensor was at rest, its bias '
            f'(about {bias:.3g} rad/s) exceeds it, and stationary_gyro_max_radps and '
            f'drift_max_radps ({c.drift_max_radps:.3g}) must be set above it')


def _units_hint(th: dict) -> str:
    """The "never stationary" warning's hint when the accelerometer was at rest at the
    window closest to rest but the gyro's |mean| there is beyond any gyro's bias
    (:data:`UNITS_HINT_BIAS_RADPS`): rates in deg/s read as rad/s."""
    mean, acc = float(th['closest_mean_ratio']), float(th['closest_accel_ratio'])
    bias = mean * float(th['gyro_max_threshold_radps'])
    if not (acc < 1.0 and np.isfinite(bias) and bias > UNITS_HINT_BIAS_RADPS):
        return ''
    return (f'; the accelerometer was at rest there and the gyro read {bias:.3g} rad/s '
            f'({math.degrees(bias):.3g} deg/s), beyond even a consumer MEMS gyro\'s bias: '
            'check that the rates are in rad/s (REP 103), not deg/s')


def rejection_warnings(rejected: dict, given: int, config: CompensatorConfig,
                       where: str = '') -> list[str]:
    """One ``input rejected: ...`` line per rejection reason of ``_REJECT`` with at least 10
    and at least ``REJECTED_WARN_FRACTION`` of the ``given`` samples (``where`` says over
    what, e.g. ' in the last 1.0 s'); the counts are also in ``Compensator.stats``."""
    out = []
    for reason in _REJECT:
        k = int(rejected.get(reason, 0))
        if k >= 10 and k >= REJECTED_WARN_FRACTION * given:
            out.append(f'input rejected: {k} of {given} samples{where} '
                       f'({100.0 * k / given:.3g} %), {_REJECT_WHY[reason].format(c=config)}')
    return out


@njit(cache=True)
def _one_front(t, g, a, T, st, has_a, has_T, has_st, fs, iv, cf, ci, ring_g, ring_a, sum_g,
               sum_gg, floor_g, best, frz_last, bools, sc, owner, gain, bias, in_code, x, xc,
               sup_lo, sup_hi, hp, hb_H, hb_gate, hb_t, hb_noise, den):
    """Stages 1-3 of :meth:`Compensator.process` for one sample, the same arithmetic as the
    array path (the same kernels, or their steps for n = 1): validation, time base, rest
    detector, gate and its evidence, temperature features, wavelons (eq. 5), training
    support; the sample is appended to the denoiser's store and to the carried history.
    Returns -1..-4 for a rejected sample (``_REJECT``), 1 for an accepted one, 2 when it
    also ends a denoiser hop (the window is then to be denoised before :func:`_one_back`)."""
    tk = t[0]
    finite = np.isfinite(tk)
    in_range = True
    for j in range(3):
        v = g[0, j]
        if not np.isfinite(v):
            finite = False
        if not abs(v) < cf[_C_MAX_RATE]:
            in_range = False
    if has_a:
        for j in range(3):
            v = a[0, j]
            if not np.isfinite(v):
                finite = False
            if not abs(v) < cf[_C_MAX_ACCEL]:
                in_range = False
    if not finite:
        in_range = True  # counted once, as non-finite
    frozen = False
    lim = ci[_K_FROZEN_LIM]
    if lim > 0:
        bools[0] = finite and in_range
        bools[1] = False
        run, have = _frozen_kernel(g, bools[0:1], frz_last, iv[_I_FRZ_RUN],
                                   iv[_I_FRZ_HAVE] != 0, lim, bools[1:2])
        iv[_I_FRZ_RUN] = run
        iv[_I_FRZ_HAVE] = 1 if have else 0
        frozen = bools[1]
    if not finite:
        return -1
    if not in_range:
        return -2
    if frozen:
        return -3
    if not tk > fs[_F_T_LAST]:
        return -4
    # time base
    if iv[_I_T0_SET] == 0:
        fs[_F_T0] = tk
        iv[_I_T0_SET] = 1
    tl = fs[_F_T_LAST]
    if np.isfinite(tl):
        med = tk - tl
        if not np.isfinite(fs[_F_DT_EMA]):
            fs[_F_DT_EMA] = med
        if med > 0:
            if med > 5.0 * fs[_F_DT_EMA]:
                iv[_I_GAPS] += 1
            fs[_F_DT_EMA] += min(1.0, 1 / 200.0) * (med - fs[_F_DT_EMA])
    fs[_F_T_LAST] = tk
    # carried history: row r of the buffers (compacted to its last W rows when full)
    W = ci[_K_W]
    hl = iv[_I_HB_LEN]
    if hl == hb_gate.shape[0]:
        for i in range(W):
            src = hl - W + i
            hb_H[i] = hb_H[src]
            hb_gate[i] = hb_gate[src]
            hb_t[i] = hb_t[src]
            hb_noise[i] = hb_noise[src]
        hl = W
    r = hl
    iv[_I_HB_LEN] = hl + 1
    # rest detector (always run), |a| summed in the order of np.einsum('ij,ij->i')
    if has_a:
        sc[0] = np.sqrt((a[0, 0] * a[0, 0] + a[0, 2] * a[0, 2]) + a[0, 1] * a[0, 1])
    else:
        sc[0] = np.nan
    (fs[_F_SUM_A], fs[_F_SUM_AA], iv[_I_POS], iv[_I_COUNT], iv[_I_PUSHES], accel_seen,
     fs[_F_FLOOR_A], have_floor, fs[_F_T_MARK], fs[_F_DT_W], iv[_I_GRADE]) = _stationary_kernel(
        t, g, sc[0:1], ring_g, ring_a, sum_g, sum_gg, floor_g, best, fs[_F_SUM_A],
        fs[_F_SUM_AA], iv[_I_POS], iv[_I_COUNT], iv[_I_PUSHES], iv[_I_ACCEL_SEEN] != 0,
        fs[_F_FLOOR_A], iv[_I_HAVE_FLOOR] != 0, fs[_F_T_MARK], fs[_F_DT_W], iv[_I_GRADE],
        cf[_C_STD_G], cf[_C_MAX_G], cf[_C_STD_A], ci[_K_FIXED_GRADE], cf[_C_CHI2],
        cf[_C_FLOOR_RISE], _GRADE_ARW, _GRADE_STD, _GRADE_MAX, _GRADE_ACC, bools[2:3],
        hb_noise[r:r + 1])
    iv[_I_ACCEL_SEEN] = 1 if accel_seen else 0
    iv[_I_HAVE_FLOOR] = 1 if have_floor else 0
    own = bools[2]
    mode = ci[_K_MODE]
    stat = False
    if mode == 0 or mode == 1:
        stat = st[0] if has_st else own
    if mode == 2:
        gate = True
    elif mode == 3 or mode == 4:  # no reference on this path: never fresh
        gate = False
    else:
        gate = stat
    if gate:
        iv[_I_GATE_OPEN] += 1
        iv[_I_GATE_RUN] += 1
    else:
        iv[_I_GATE_RUN_MAX] = max(iv[_I_GATE_RUN_MAX], iv[_I_GATE_RUN])
        iv[_I_GATE_RUN] = 0
    iv[_I_GATE_RUN_MAX] = max(iv[_I_GATE_RUN_MAX], iv[_I_GATE_RUN])
    # network inputs (eq. 5)
    temp = 0.0
    rate = 0.0
    if ci[_K_TEMP] != 0:
        (tb, rate, have, fs[_F_T_FILT], fs[_F_RATE_FILT], fs[_F_T_PREV],
         fs[_F_T_HELD]) = _temperature_step(
            tk, T[0] if has_T else np.nan, cf[_C_TEMP_TAU], iv[_I_T_HAVE] != 0,
            fs[_F_T_FILT], fs[_F_RATE_FILT], fs[_F_T_PREV], fs[_F_T_HELD])
        iv[_I_T_HAVE] = 1 if have else 0
        temp = tb if np.isfinite(tb) else cf[_C_T_MID]
    nin = in_code.shape[0]
    for j in range(nin):
        code = in_code[j]
        x[0, j] = tk - fs[_F_T0] if code == 0 else (temp if code == 1 else rate)
    mex = ci[_K_MEXICAN] != 0
    bu = ci[_K_BIAS_UNIT] != 0
    _hidden_row(x[0], owner, gain, bias, mex, bu, hb_H[r])
    hp[0] = hb_H[r]
    # training support and the clamped prediction inputs (Compensator._supported, R = 1)
    lo_c = sup_lo[0]
    hi_c = sup_hi[0]
    inside = True
    for j in range(nin):
        if not (x[0, j] >= lo_c[j] and x[0, j] <= hi_c[j]):
            inside = False
    if inside:
        if gate:
            for j in range(nin):
                lo_c[j] = np.minimum(lo_c[j], x[0, j])
                hi_c[j] = np.maximum(hi_c[j], x[0, j])
    else:
        if gate:
            for j in range(nin):
                lo_c[j] = np.minimum(x[0, j], lo_c[j])
                hi_c[j] = np.maximum(x[0, j], hi_c[j])
        if ci[_K_CLAMP] != 0:
            changed = False
            for j in range(nin):
                v = x[0, j]
                if np.isfinite(lo_c[j]) and np.isfinite(hi_c[j]):
                    v = np.minimum(np.maximum(x[0, j], lo_c[j]), hi_c[j])
                xc[0, j] = v
                if v != x[0, j]:
                    changed = True
            if changed:
                _hidden_row(xc[0], owner, gain, bias, mex, bu, hp[0])
    hb_gate[r] = gate
    hb_t[r] = tk
    # denoiser store (StreamingDenoiser.push of one sample: the same compaction rule)
    dl = iv[_I_DEN_LEN]
    if dl + 1 > den.shape[0]:
        keep = min(dl, W - 1)
        for i in range(keep):
            den[i] = den[dl - keep + i]
        dl = keep
    for j in range(3):
        den[dl, j] = g[0, j]  # training source s = omega - known, known = 0 on this path
    iv[_I_DEN_LEN] = dl + 1
    k = iv[_I_DEN_SEEN]
    iv[_I_DEN_SEEN] = k + 1
    if k >= W - 1 and (k - (W - 1)) % ci[_K_H] == 0:
        return 2
    return 1


@njit(cache=True)
def _one_back(has_targets, vals, g, drift, corrected, valid, training, std, fs, iv, cf, ci, hp,
              hb_H, hb_gate, hb_t, hb_noise, w, U, sse, n_err, bias_kf, axis_idx, tr_rows,
              tr_d, tr_gated, tr_at, sc2, e_buf):
    """Stages 3-5 for the sample :func:`_one_front` accepted: the targets that became ready
    at its hop end (``vals`` (H, 3) from the denoiser, when ``has_targets``), with the gate
    eroded by the denoiser support, their evidence, then per axis the network and the bias
    state (:func:`_bias_state_kernel`) and the drift of this sample; drift, corrected (1, 3),
    valid, training (1,) and std (3,) (:attr:`Compensator.drift_std_radps`) written."""
    W = ci[_K_W]
    Hh = ci[_K_H]
    D = ci[_K_D]
    E = ci[_K_E]
    dmax = cf[_C_DRIFT_MAX]
    k = iv[_I_DEN_SEEN] - 1  # global index of this sample
    r = iv[_I_HB_LEN] - 1
    n_hist = min(W, iv[_I_SEEN])
    m_all = n_hist + 1
    start = r - n_hist  # buffer row of the first history row
    base = k - n_hist
    M = 0
    if has_targets:
        always = ci[_K_MODE] == 2
        for q in range(Hh):
            rr = k - D - Hh + 1 + q - base
            if rr < 0 or rr >= m_all:
                continue
            ok = hb_gate[start + rr]
            if ok and not always:
                if rr - E < 0 or rr + E >= m_all:
                    ok = False
                else:
                    for i in range(rr - E, rr + E + 1):
                        if not hb_gate[start + i]:
                            ok = False
                            break
            tr_rows[M] = start + rr
            for j in range(3):
                tr_d[M, j] = vals[q, j]
            tr_gated[M] = ok
            if ok:  # evidence over the compensated axes
                fin = True
                big = False
                for ax in axis_idx:
                    v = tr_d[M, ax]
                    if not np.isfinite(v):
                        fin = False
                    elif abs(v) >= dmax:
                        big = True
                if fin:
                    iv[_I_TG_GATED] += 1
                    if big:
                        iv[_I_TG_IMPL] += 1
                        for ax in axis_idx:
                            fs[_F_IMPL_MAX] = max(fs[_F_IMPL_MAX], abs(tr_d[M, ax]))
            M += 1
    for j in range(3):
        drift[0, j] = 0.0
    first = True
    for ax in axis_idx:
        mu = 0
        for u in range(M):
            v = tr_d[u, ax]
            if tr_gated[u] and np.isfinite(v) and abs(v) < dmax:
                tr_rows[Hh + mu] = tr_rows[u]
                sc2[mu] = v
                mu += 1
        before = n_err[ax]
        sc2[Hh] = g[0, ax]
        sse[ax], n_err[ax] = _bias_state_kernel(
            w[ax], U[ax], hb_H, tr_rows[Hh:Hh + mu], sc2[:mu], tr_at[:mu], hp, sc2[Hh:Hh + 1],
            hb_gate[r:r + 1], hb_t[r:r + 1], hb_noise[r:r + 1], cf[_C_LAM], cf[_C_GAIN_LIMIT],
            ci[_K_STEP_MODE], sse[ax], n_err[ax], ci[_K_SHRINK] != 0, cf[_C_N_CAP],
            cf[_C_KAPPA], ci[_K_LEVEL] != 0, cf[_C_TAU_B], cf[_C_TAU_R], dmax, bias_kf[ax],
            sc2[Hh + 1:Hh + 2], e_buf[:mu], ci[_K_ANCHOR] != 0, cf[_C_TAU_SEL])
        pred = sc2[Hh + 1]
        trained = int(n_err[ax] - before)
        ok = abs(pred) <= DIVERGED_FACTOR * dmax  # False for NaN: DIVERGED_FACTOR
        for i in range(w.shape[1]):
            if not np.isfinite(w[ax, i]):
                ok = False
        if not ok:  # cannot happen with finite inputs and bounded gains; never emit NaN
            iv[_I_DEGRADED] = 1
            for i in range(w.shape[1]):
                w[ax, i] = 0.0
                U[ax, i] = cf[_C_INIT_GAIN]
            tau_r = cf[_C_TAU_R]
            bias_kf[ax, 0] = 0.0
            bias_kf[ax, 1] = dmax ** 2
            bias_kf[ax, 2] = np.nan
            bias_kf[ax, 3] = 0.0
            bias_kf[ax, 4] = 0.0
            bias_kf[ax, 5] = (dmax / tau_r) ** 2 if tau_r > 0.0 else 0.0  # _bias_kf0
            bias_kf[ax, 6] = np.nan
            bias_kf[ax, 7] = 0.0
            bias_kf[ax, 8] = dmax ** 2
            bias_kf[ax, 9] = 0.0
            pred = 0.0
        drift[0, ax] = pred
        if first:
            iv[_I_TRAINED] += trained
            if trained:
                iv[_I_LAST_TRAIN] = k
            first = False
    iv[_I_SEEN] += 1
    valid[0] = True
    training[0] = hb_gate[r]
    sel = cf[_C_TAU_SEL] > 0.0 and cf[_C_TAU_R] > 0.0
    for j in range(3):
        fs[_F_DRIFT_LAST + j] = drift[0, j]
        c = g[0, j] - drift[0, j]
        corrected[0, j] = c if np.isfinite(c) else 0.0
        # Compensator.drift_std_radps with a bias state (this path always has one)
        std[j] = np.sqrt((sse[j] / n_err[j] if n_err[j] > 0 else 1.0e-6)
                         + _bias_output_var(bias_kf[j], sel))


@njit(cache=True)
def _aid_one_kernel(t_s, gyro, accel, drift, corrected, training, hb_noise, r, mask, q, alp,
                    delta, P, Fs, f, bias_tau, tilt_std, tau_b, plaus, p0, fixed_grade,
                    grade_arw, grade_tau, scale_std, rot_rw, tilt_rate, out, fs):
    """Stage 4b on the one-sample path: :func:`~fog_drift_compensator.aiding._aiding_kernel`
    on the sample (measured noise of history row r), then drift, corrected (non-finite as
    0) and the packed held drift replaced by its output, in place."""
    _aiding_kernel(t_s, gyro, accel, drift, training, gyro, hb_noise[r:r + 1], mask, q, alp,
                   delta, P, Fs, f, bias_tau, tilt_std, tau_b, plaus, p0, fixed_grade,
                   grade_arw, grade_tau, scale_std, rot_rw, tilt_rate, out)
    for j in range(3):
        drift[0, j] = out[0, j]
        cj = gyro[0, j] - out[0, j]
        corrected[0, j] = cj if np.isfinite(cj) else 0.0
        fs[_F_DRIFT_LAST + j] = out[0, j]


@njit(cache=True)
def _one_step(t, g, a, T, st, has_a, has_T, has_st, drift, corrected, valid, training, std,
              fs, iv, cf, ci, ring_g, ring_a, sum_g, sum_gg, floor_g, best, frz_last, bools, sc,
              owner, gain, bias, in_code, x, xc, sup_lo, sup_hi, hp, hb_H, hb_gate, hb_t,
              hb_noise, den, w, U, sse, n_err, bias_kf, axis_idx, tr_rows, tr_d, tr_gated,
              tr_at, sc2, e_buf, vals):
    """:func:`_one_front`, then, unless the sample was rejected or ends a hop,
    :func:`_one_back` without targets: one call for most samples. Returns the status of
    :func:`_one_front`."""
    status = _one_front(t, g, a, T, st, has_a, has_T, has_st, fs, iv, cf, ci, ring_g, ring_a,
                        sum_g, sum_gg, floor_g, best, frz_last, bools, sc, owner, gain, bias,
                        in_code, x, xc, sup_lo, sup_hi, hp, hb_H, hb_gate, hb_t, hb_noise, den)
    if status == 1:
        _one_back(False, vals, g, drift, corrected, valid, training, std, fs, iv, cf, ci, hp,
                  hb_H, hb_gate, hb_t, hb_noise, w, U, sse, n_err, bias_kf, axis_idx, tr_rows,
                  tr_d, tr_gated, tr_at, sc2, e_buf)
    return status


class _OnePath:
    """Buffers of the one-sample path: packed scalar state and configuration, the carried
    history as a linear store (the last W rows before the current sample are contiguous,
    compacted in place every 3 W samples), scratch, and the kernels' argument tuples."""

    def __init__(self, W: int, H: int, L: int, nin: int) -> None:
        cap = 4 * W
        self.fs = np.zeros(_NF)
        self.iv = np.zeros(_NI, dtype=np.int64)
        self.cf = np.zeros(_NC)
        self.ci = np.zeros(_NK, dtype=np.int64)
        self.hb_H = np.zeros((cap, L))
        self.hb_gate = np.zeros(cap, dtype=np.bool_)
        self.hb_t = np.zeros(cap)
        self.hb_noise = np.zeros((cap, 4))
        self.bools = np.zeros(3, dtype=np.bool_)
        self.sc = np.zeros(2)
        self.x = np.zeros((1, nin))
        self.xc = np.zeros((1, nin))
        self.hp = np.zeros((1, L))
        self.vals = np.zeros((H, 3))
        self.tr_rows = np.zeros(2 * H, dtype=np.int64)
        self.tr_d = np.zeros((H, 3))
        self.tr_gated = np.zeros(H, dtype=np.bool_)
        self.tr_at = np.zeros(H, dtype=np.int64)
        self.sc2 = np.zeros(H + 2)
        self.e_buf = np.zeros(H)
        self.no_a = np.full((1, 3), math.nan)
        self.no_T = np.full(1, math.nan)
        self.no_st = np.zeros(1, dtype=np.bool_)
        self.in_code = np.zeros(nin, dtype=np.int64)
        self.den = np.zeros((0, 3))
        self.front: tuple[Any, ...] = ()
        self.back: tuple[Any, ...] = ()
        self.step: tuple[Any, ...] = ()


# ---------------------------------------------------------------------------- the compensator

class Compensator:
    """Online FOG drift identification and compensation (seed paper method, eqs. 1, 4-5, 15).

    Parameters
    ----------
    config : CompensatorConfig
        Settings; ``CompensatorConfig()`` gives the defaults.

    Attributes
    ----------
    net : WaveletNetwork shared by all axes (fixed a, b; eq. 5).
    drls : DRLS estimator of the output weights, one output per gyro axis (eq. 15).
    w : (3, L') output weights per axis (``drls.w``; rows of axes not compensated stay 0).
    U : (3, L') DRLS gains per axis (``drls.U``).
    samples_seen, samples_trained, gaps : counters; rejected : count per rejection reason.
    """

    def __init__(self, config: CompensatorConfig | None = None) -> None:
        self.config = config if config is not None else CompensatorConfig()
        self._build()

    # ------------------------------------------------------------------ set-up and state
    def _build(self) -> None:
        c = self.config
        lo: list[float] = []
        hi: list[float] = []
        for name in c.inputs:
            if name == 'time':
                lo.append(0.0)
                hi.append(c.time_horizon_s)
            elif name == 'temperature':
                lo.append(c.temperature_min_degC)
                hi.append(c.temperature_max_degC)
            elif name == 'temperature_rate':
                r = c.temperature_rate_max_degC_per_min
                lo.append(-r)
                hi.append(r)
            else:  # rate, deg/h
                lo.append(-c.rate_max_dph)
                hi.append(c.rate_max_dph)
        self.net = WaveletNetwork(lo, hi, c.hidden_neurons, c.activation, c.layout,
                                  c.bias_unit)
        self.denoiser = StreamingDenoiser(c.window_size, c.window_hop, c.window_lag, 3,
                                          c.wavelet, c.decomposition_level, c.threshold_mode)
        self.erosion = support_radius(c.wavelet, c.decomposition_level)
        self.axis_idx = np.array([_AXIS_INDEX[a] for a in c.axes], dtype=np.int64)
        # the axes passed through (not in ``axes``): a non-finite value there goes in as 0
        self._through_idx = np.array([j for j in range(3) if j not in self.axis_idx],
                                     dtype=np.int64)
        self._per_axis_features = 'rate' in c.inputs
        self.drls = DRLS(self.net.n_units, lam=c.forgetting_factor,
                         initial_gain=c.initial_gain, gain_limit=c.gain_limit,
                         normalised=c.drls_normalised, n_outputs=3,
                         shared_step=c.drls_shared_step)
        self.reset()

    @staticmethod
    def warm_up(config: CompensatorConfig, *, temperature: bool = True,
                reference: bool = False, stationary: bool = False,
                max_batch: int = 64) -> None:
        """Build (or load from numba's cache) every compiled kernel that a live stream of
        :meth:`process` calls uses, on a scratch instance that is then thrown away.

        numba compiles a kernel, or loads it from its cache (20-40 ms each on the
        development machine), on the first call with each combination of argument types;
        a node calls this before it subscribes so that those pauses stay out of the stream.
        The calls: one sample per call (the one-sample path) past several denoiser hop
        ends, then batches of 2 and ``max_batch`` (the array path), each with and without an
        orientation, with the optional inputs the caller will give (``temperature``,
        ``reference``, ``stationary``; absent inputs are passed as None, as live), on noisy
        synthetic input (a constant one is rejected as a frozen sensor, and nothing after
        the validation would run). Training is forced on (``training_mode: always``) so
        that the training kernels run too.
        """
        cfg = config.replace(training_mode='always')
        scratch = Compensator(cfg)
        n_one = cfg.window_size + 3 * cfg.window_hop
        max_batch = max(2, int(max_batch))
        n = n_one + 4 * (2 + max_batch) + 2 * cfg.window_size
        t = np.arange(n) * 1e-3
        rng = np.random.default_rng(0)
        gyro = 1e-5 * rng.standard_normal((n, 3))
        accel = np.array([0.0, 0.0, G0]) + 1e-3 * rng.standard_normal((n, 3))
        temp = np.full(n, 20.0) if temperature else None
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        ref = np.zeros((n, 3)) if reference else None
        stat = np.ones(n, dtype=bool) if stationary else None

        def call(sl: slice, with_quat: bool) -> None:
            scratch.process(t[sl], gyro[sl], accel_mps2=accel[sl],
                            temperature_degC=None if temp is None else temp[sl],
                            orientation_xyzw=quat[sl] if with_quat else None,
                            reference_radps=None if ref is None else ref[sl],
                            stationary=None if stat is None else stat[sl])

        for k in range(n_one):
            call(slice(k, k + 1), k % 2 == 1)
        k = n_one
        for size in (2, max_batch):
            for with_quat in (False, True, False, True):
                call(slice(k, k + size), with_quat)
                k += size
        call(slice(k, n), False)

    def reset(self) -> None:
        """Forget everything learned and seen (weights, gains, buffers, statistics)."""
        c = self.config
        self._one: _OnePath | None = getattr(self, '_one', None)
        self.drls.reset()
        self.denoiser.reset()
        rows = 3 if self._per_axis_features else 1
        self._history = CarriedHistory(np.zeros((rows, 0, self.net.n_units)),
                                       np.zeros(0, dtype=bool), c.window_size,
                                       np.zeros(0), np.zeros((0, 4)))
        self._stream = StreamState()
        self._temperature = TemperatureFilterState()
        self._rest = StationaryDetectorState.empty(c.stationary_window)
        self._frozen_state = FrozenDetectorState()
        self._evidence = TrainingEvidence()
        # bias state per axis: [b rad/s, P00 (rad/s)^2, stamp of its last update s,
        # r rad/s^2, P01 rad^2/s^3, P11 (rad/s^2)^2] (r, P01, P11 used with a rate state)
        self._bias_kf = np.tile(self._bias_kf0(), (3, 1))
        self._aiding = AidingState()
        self._samples_seen = 0
        # temperature given to process() while the model uses it, and how much was NaN
        self._temp_given = 0
        self._temp_missing = 0
        self._temp_outside = 0  # outside TEMPERATURE_PLAUSIBLE_DEGC
        self._temp_example = math.nan  # the last such value
        # samples given with latitude_deg set, and those without an orientation
        self._q_given = 0
        self._q_missing = 0
        self._samples_trained = 0
        self.rejected: dict[str, int] = {}
        self._gaps = 0
        # one-sample path (_process_one): its packed state is ahead of the dataclasses above
        # while ``_one_dirty``; ``_one_live`` = the packed state may be used as it stands
        self._one_live = False
        self._one_dirty = False

    @property
    def samples_seen(self) -> int:
        """Valid samples processed so far."""
        self._one_sync()
        return self._samples_seen

    @samples_seen.setter
    def samples_seen(self, value: int) -> None:
        self._leave_one()
        self._samples_seen = value

    @property
    def samples_trained(self) -> int:
        """Targets trained on so far (first compensated axis)."""
        self._one_sync()
        return self._samples_trained

    @samples_trained.setter
    def samples_trained(self, value: int) -> None:
        self._leave_one()
        self._samples_trained = value

    @property
    def gaps(self) -> int:
        """Gaps in the stamps (> 5 smoothed intervals) so far."""
        self._one_sync()
        return self._gaps

    @gaps.setter
    def gaps(self, value: int) -> None:
        self._leave_one()
        self._gaps = value

    @property
    def w(self) -> np.ndarray:
        """(3, L') output weights per axis (the DRLS estimator's ``w``)."""
        return self.drls.w

    @property
    def U(self) -> np.ndarray:
        """(3, L') DRLS gains per axis (the DRLS estimator's ``U``)."""
        return self.drls.U

    def set_runtime(self, **changes: object) -> None:
        """Change runtime-tunable parameters; they apply from the next sample."""
        unknown = [k for k in changes if k not in PARAMETER_SPECS]
        if unknown:
            raise ConfigError(f'unknown compensator parameter(s): {", ".join(sorted(unknown))}')
        bad = [k for k in changes if k not in RUNTIME_PARAMETERS]
        if bad:
            raise ConfigError(f'not runtime-tunable (structural): {", ".join(sorted(bad))}; '
                              'build a new Compensator to change them')
        self._leave_one()
        self.config = c = self.config.replace(**changes)
        self.drls.set_parameters(lam=c.forgetting_factor, gain_limit=c.gain_limit,
                                 normalised=c.drls_normalised,
                                 shared_step=c.drls_shared_step)

    # ------------------------------------------------------------------ main entry
    def process(self, t_s: ArrayLike, gyro_radps: ArrayLike, *,
                accel_mps2: ArrayLike | None = None,
                temperature_degC: ArrayLike | None = None,
                orientation_xyzw: ArrayLike | None = None,
                reference_radps: ArrayLike | None = None,
                stationary: ArrayLike | None = None) -> CompensationResult:
        """Compensate N samples (N >= 1) in stamp order; see the module docstring.

        Parameters are arrays of N samples: ``t_s`` (N,) s, ``gyro_radps`` (N, 3) rad/s,
        ``accel_mps2`` (N, 3), ``temperature_degC`` (N,) (NaN = not available),
        ``orientation_xyzw`` (N, 4) sensor->ENU, ``reference_radps`` (N, 3) true rate from
        the INS stack (NaN rows = not fresh), ``stationary`` (N,) external zero-velocity flag.

        One sample given as float64 arrays (``t_s`` (1,), ``gyro_radps`` (1, 3), ...), as
        the node passes it, takes the one-sample path (:meth:`_process_one`): the same
        arithmetic in two compiled kernels, bit-identical to the array path.

        Raises ValueError, naming the argument, for an input of another shape (a
        transposed (3, N) array, another length than ``t_s``, a 2-D ``t_s``): nothing is
        reshaped into the wrong order. One sample may also be given as (3,) / (4,) / a
        scalar.
        """
        if np.ndim(t_s) == 1 and np.shape(t_s)[0] > MAX_CALL_SAMPLES:
            return self._process_long(t_s, gyro_radps, accel_mps2, temperature_degC,
                                      orientation_xyzw, reference_radps, stationary)
        if temperature_degC is not None and self._uses_temperature:
            self._count_temperature(temperature_degC)
        if math.isfinite(self.config.latitude_deg):
            self._count_orientation(orientation_xyzw, np.shape(t_s)[0] if np.ndim(t_s) else 1)
        if (reference_radps is None and type(t_s) is np.ndarray and t_s.shape == (1,)
                and self._one_ok):
            res = self._process_one(t_s, gyro_radps, accel_mps2, temperature_degC,
                                    orientation_xyzw, stationary)
            if res is not None:
                return res
        self._leave_one()
        x = self._as_inputs(t_s, gyro_radps, accel_mps2, temperature_degC, orientation_xyzw,
                            reference_radps, stationary)
        th = self._through_idx
        if th.size and not np.all(np.isfinite(x.gyro[:, th])):
            # an axis passed through may carry no gyro (NaN): it goes in as 0, as the node's
            # gyro_axes gate passes it, so it neither refuses the sample nor reaches the
            # rest test; its corrected rate is then 0 (NaN as 0)
            g = x.gyro.copy()
            sub = g[:, th]
            g[:, th] = np.where(np.isfinite(sub), sub, 0.0)
            x = replace(x, gyro=g)
        valid = self._validate(x)  # 1. validate
        sel = np.flatnonzero(valid)
        drift = np.empty((x.n, 3))
        training = np.zeros(x.n, dtype=bool)
        if sel.size:
            v = x if sel.size == x.n else x.take(sel)
            self._track_time(v.t)
            gate, source, noise = self._gate(v)  # 2. gate and training source
            training[sel] = gate
            X = self._features(v)
            H = [self.net.hidden_output(f) for f in X]  # eq. (5)
            Hp = self._supported(X, H, gate)  # predict inside the training support
            g0 = self.denoiser.n_seen
            tg = self._targets(source, gate)  # 3. targets (eq. 1)
            Hcat = [np.concatenate([self._history.H[r], H[r]], axis=0) for r in range(len(H))]
            tcat = np.concatenate([self._history.t, v.t])
            ncat = np.concatenate([self._history.noise, noise], axis=0)
            drift_v = self._train_predict(Hp, Hcat, tg, g0, source, tcat, ncat)  # 4. (15), (4)
            if self.config.accel_aiding:  # 4b. accelerometer-aided bias in motion
                drift_v = self._aid(v, drift_v, gate, source, noise)
            self._carry(Hcat, tg.gate_all, tcat, ncat)  # 5. carry
            self._samples_seen += sel.size
            drift[sel] = drift_v
        self._hold_invalid(drift, valid, sel)  # before drift_last moves on to this chunk
        if sel.size:
            self._stream.drift_last = drift[sel[-1]].copy()
        corrected = np.where(valid[:, None], x.gyro - drift, np.nan)
        corrected = np.where(np.isfinite(corrected), corrected, 0.0)
        return CompensationResult(drift, corrected, valid, training, self.drift_std_radps)

    # ------------------------------------------------------------------ one-sample path
    @property
    def _one_ok(self) -> bool:
        """The configuration has a one-sample path: additive wavelons without the rate input
        (one feature matrix for all axes) and a bias state (its kernel carries the output)."""
        c = self.config
        return (not self._per_axis_features and self.net._owner is not None
                and c.bias_state != 'off')

    @property
    def _uses_temperature(self) -> bool:
        inputs = self.config.inputs
        return 'temperature' in inputs or 'temperature_rate' in inputs

    def _count_temperature(self, temp: Any) -> None:
        """Count the temperature samples given and those NaN (missing or stale), for the
        warning of :meth:`warnings`."""
        lo, hi = TEMPERATURE_PLAUSIBLE_DEGC
        if type(temp) is np.ndarray and temp.shape == (1,):
            self._temp_given += 1
            v = temp[0]
            if not math.isfinite(v):
                self._temp_missing += 1
            elif not lo <= v <= hi:
                self._temp_outside += 1
                self._temp_example = float(v)
            return
        T = np.asarray(temp, dtype=np.float64).reshape(-1)
        self._temp_given += T.size
        fin = np.isfinite(T)
        self._temp_missing += int(T.size - np.count_nonzero(fin))
        out = fin & ((T < lo) | (T > hi))
        if out.any():
            self._temp_outside += int(np.count_nonzero(out))
            self._temp_example = float(T[out][-1])

    def _count_orientation(self, q: Any, n: int) -> None:
        """With ``latitude_deg`` set: count the samples given and those without an
        orientation (None, or a non-finite row), where the Earth rate cannot be removed."""
        self._q_given += n
        if q is None:
            self._q_missing += n
            return
        Q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
        self._q_missing += int(Q.shape[0] - np.count_nonzero(np.all(np.isfinite(Q), axis=1)))

    def _process_long(self, t_s: ArrayLike, gyro_radps: ArrayLike,
                      accel_mps2: ArrayLike | None, temperature_degC: ArrayLike | None,
                      orientation_xyzw: ArrayLike | None, reference_radps: ArrayLike | None,
                      stationary: ArrayLike | None) -> CompensationResult:
        """:meth:`process` of more than ``MAX_CALL_SAMPLES`` samples, in pieces of that
        many: the same result as one call (a stream gives the same result however it is
        cut into calls, a tested property), with the memory of one piece (the intermediate
        arrays of one call are about 500 B per sample: 2 GB for 3.6 M samples in one)."""
        x = self._as_inputs(t_s, gyro_radps, accel_mps2, temperature_degC, orientation_xyzw,
                            reference_radps, stationary)  # checked whole, then cut
        m = MAX_CALL_SAMPLES
        parts = []
        for i in range(0, x.n, m):
            def cut(a: np.ndarray | None, i: int = i) -> np.ndarray | None:
                return None if a is None else a[i:i + m]
            parts.append(self.process(x.t[i:i + m], x.gyro[i:i + m], accel_mps2=cut(x.accel),
                                      temperature_degC=cut(x.temperature),
                                      orientation_xyzw=cut(x.orientation),
                                      reference_radps=cut(x.reference),
                                      stationary=cut(x.stationary)))
        return CompensationResult(np.concatenate([p.drift_radps for p in parts]),
                                  np.concatenate([p.corrected_radps for p in parts]),
                                  np.concatenate([p.valid for p in parts]),
                                  np.concatenate([p.training for p in parts]),
                                  parts[-1].drift_std_radps)

    def _process_one(self, t_s: np.ndarray, gyro: Any, accel: Any, temp: Any,
                     orientation: Any, stationary: Any) -> CompensationResult | None:
        """:meth:`process` of one sample: :func:`_one_front`, at a hop end the window's
        denoising (:meth:`StreamingDenoiser.denoise_window`), :func:`_one_back`. None when
        the inputs are not float64 arrays of one sample (or need the Earth rate): the
        array path takes them."""
        f64 = _F64
        if not (type(gyro) is np.ndarray and gyro.dtype is f64 and gyro.shape == (1, 3)
                and t_s.dtype is f64):
            return None
        if self._through_idx.size and not np.all(np.isfinite(gyro[0, self._through_idx])):
            return None  # a passed-through axis without a gyro: the array path's rule
        if accel is not None and not (type(accel) is np.ndarray and accel.dtype is f64
                                      and accel.shape == (1, 3)):
            return None
        if temp is not None and not (type(temp) is np.ndarray and temp.dtype is f64
                                     and temp.shape == (1,)):
            return None
        if stationary is not None and not (type(stationary) is np.ndarray
                                           and stationary.dtype is _BOOL
                                           and stationary.shape == (1,)):
            return None
        if orientation is not None and (math.isfinite(self.config.latitude_deg)
                                        or type(orientation) is not np.ndarray
                                        or orientation.shape != (1, 4)):
            return None  # (the array path refuses a wrong shape, unused or not)
        if not self._one_live:
            self._one_pull()
        f = self._one
        assert f is not None
        self._one_dirty = True
        has_a = accel is not None
        has_T = temp is not None
        has_st = stationary is not None
        drift = np.empty((1, 3))
        corrected = np.empty((1, 3))
        valid = np.zeros(1, dtype=np.bool_)
        training = np.zeros(1, dtype=np.bool_)
        std = np.empty(3)
        status = _one_step(t_s, gyro, accel if has_a else f.no_a, temp if has_T else f.no_T,
                           stationary if has_st else f.no_st, has_a, has_T, has_st, drift,
                           corrected, valid, training, std, *f.step)
        if status > 0:
            if status == 2:  # hop end: denoise the window ending at this sample
                dl = int(f.iv[_I_DEN_LEN])
                W = self.denoiser.window
                vals = self.denoiser.denoise_window(f.den[dl - W:dl])
                _one_back(True, vals, gyro, drift, corrected, valid, training, std, *f.back)
            if self.config.accel_aiding:  # stage 4b, the same kernel as the array path
                self._aid_one(t_s, gyro, accel if accel is not None else f.no_a, drift,
                              corrected, training, f)
        else:
            reason = _REJECT[-status - 1]
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            drift[0] = f.fs[_F_DRIFT_LAST:_F_DRIFT_LAST + 3]
            corrected[0] = 0.0
            std[:] = self.drift_std_radps
        return CompensationResult(drift, corrected, valid, training, std)

    def _aid_one(self, t_s: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                 drift: np.ndarray, corrected: np.ndarray, training: np.ndarray,
                 f: _OnePath) -> None:
        """Stage 4b (:meth:`_aid`) for the one sample :func:`_one_back` compensated: drift,
        corrected and the held drift of the packed state replaced, in place (the training
        source is the gyro on this path: no reference, no Earth rate). One compiled call
        (:func:`_aid_one_kernel`); its arguments that depend only on the configuration are
        built once per configuration."""
        c = self.config
        cached = getattr(self, '_aid_one_args', None)
        if cached is None or cached[0] is not c:  # frozen: a change is a new object
            key = c
            mask = np.zeros(3, dtype=np.bool_)
            mask[self.axis_idx] = True
            grade = -1 if c.sensor_grade == 'auto' else _GRADES.index(c.sensor_grade)
            cached = (key, mask, (c.accel_aiding_tau_s, c.accel_aiding_tilt_std_rad,
                                  c.bias_state_tau_s, c.drift_max_radps,
                                  c.drift_max_radps ** 2, grade, _GRADE_ARW, _GRADE_AID_TAU,
                                  c.accel_aiding_scale_std, c.accel_aiding_rotation_rw,
                                  c.accel_aiding_tilt_rate_radps), np.empty((1, 3)))
            self._aid_one_args = cached
        _key, mask, params, out = cached
        s = self._aiding
        tail = (*params, out, f.fs)
        _aid_one_kernel(t_s, gyro, accel, drift, corrected, training, f.hb_noise,
                        int(f.iv[_I_HB_LEN]) - 1, mask, s.q, s.alp, s.delta, s.P, s.Fs, s.f,
                        *tail)

    def _one_pull(self) -> None:
        """Enter the one-sample path: its packed state and configuration from the state
        dataclasses, the carried history into its store, the kernels' argument tuples."""
        c = self.config
        W, H = c.window_size, c.window_hop
        L, nin = self.net.n_units, len(c.inputs)
        f = self._one
        if f is None or f.hb_H.shape != (4 * W, L) or f.x.shape != (1, nin) \
                or f.vals.shape != (H, 3):
            f = self._one = _OnePath(W, H, L, nin)
        if self._rest.window != c.stationary_window:
            self._rest = StationaryDetectorState.empty(c.stationary_window)
        st = self._stream
        if st.support_lo is None or st.support_lo.shape != (1, nin):
            st.support_lo = np.full((1, nin), np.inf)
            st.support_hi = np.full((1, nin), -np.inf)
        assert st.support_hi is not None
        lam = c.forgetting_factor
        cf, ci = f.cf, f.ci
        cf[_C_MAX_RATE] = c.max_rate_radps
        cf[_C_MAX_ACCEL] = c.max_accel_mps2
        cf[_C_STD_G] = _explicit(c.stationary_gyro_std_radps)
        cf[_C_MAX_G] = _explicit(c.stationary_gyro_max_radps)
        cf[_C_STD_A] = _explicit(c.stationary_accel_std_mps2)
        cf[_C_CHI2] = chi2_window_factor(c.stationary_window)
        cf[_C_FLOOR_RISE] = FLOOR_RISE
        cf[_C_TEMP_TAU] = c.temperature_rate_tau_s
        cf[_C_T_MID] = 0.5 * (c.temperature_min_degC + c.temperature_max_degC)
        cf[_C_DRIFT_MAX] = c.drift_max_radps
        cf[_C_LAM] = self.drls.lam
        cf[_C_GAIN_LIMIT] = self.drls.gain_limit
        cf[_C_N_CAP] = 1.0 / (1.0 - lam) if lam < 1.0 else math.inf
        cf[_C_KAPPA] = float(2 ** (c.decomposition_level + 1) * self.net.n_units)
        cf[_C_TAU_B] = c.bias_state_tau_s
        cf[_C_TAU_R] = c.bias_state_rate_tau_s
        cf[_C_TAU_SEL] = c.bias_state_rate_select_s
        cf[_C_INIT_GAIN] = self.drls.initial_gain
        ci[_K_FROZEN_LIM] = c.frozen_samples
        ci[_K_FIXED_GRADE] = -1 if c.sensor_grade == 'auto' else _GRADES.index(c.sensor_grade)
        ci[_K_MODE] = _MODE_CODE[c.training_mode]
        ci[_K_STEP_MODE] = self.drls.step_mode
        ci[_K_SHRINK] = bool(c.evidence_shrink)
        ci[_K_LEVEL] = c.bias_state == 'level'
        ci[_K_ANCHOR] = bool(c.bias_state_anchor)
        ci[_K_CLAMP] = c.input_support == 'clamp'
        ci[_K_W], ci[_K_H], ci[_K_D], ci[_K_E] = W, H, c.window_lag, self.erosion
        ci[_K_MEXICAN] = self.net.activation == 'mexican_hat'
        ci[_K_BIAS_UNIT] = self.net.bias_unit
        ci[_K_TEMP] = 'temperature' in c.inputs or 'temperature_rate' in c.inputs
        f.in_code[:] = [{'time': 0, 'temperature': 1, 'temperature_rate': 2}[n]
                        for n in c.inputs]
        fs, iv = f.fs, f.iv
        s = self._rest
        fs[_F_SUM_A], fs[_F_SUM_AA], fs[_F_FLOOR_A] = s.sum_a, s.sum_aa, s.floor_a
        fs[_F_T_MARK], fs[_F_DT_W] = s.t_mark_s, s.dt_s
        iv[_I_POS], iv[_I_COUNT], iv[_I_PUSHES] = s.pos, s.count, s.pushes
        iv[_I_ACCEL_SEEN], iv[_I_HAVE_FLOOR], iv[_I_GRADE] = s.accel_seen, s.have_floor, s.grade
        fr = self._frozen_state
        iv[_I_FRZ_RUN], iv[_I_FRZ_HAVE] = fr.run, fr.have_last
        tf = self._temperature
        iv[_I_T_HAVE] = tf.have
        fs[_F_T_FILT], fs[_F_RATE_FILT] = tf.T_filtered_degC, tf.rate_filtered_degC_per_min
        fs[_F_T_PREV], fs[_F_T_HELD] = tf.t_prev_s, tf.T_last_degC
        iv[_I_T0_SET] = st.t0_s is not None
        fs[_F_T0] = st.t0_s if st.t0_s is not None else 0.0
        fs[_F_T_LAST], fs[_F_DT_EMA] = st.t_last_s, st.dt_ema_s
        iv[_I_LAST_TRAIN], iv[_I_DEGRADED] = st.last_train_index, st.degraded
        fs[_F_DRIFT_LAST:_F_DRIFT_LAST + 3] = st.drift_last
        ev = self._evidence
        iv[_I_GATE_OPEN], iv[_I_GATE_RUN], iv[_I_GATE_RUN_MAX] = (ev.gate_open, ev.gate_run,
                                                                 ev.gate_run_max)
        iv[_I_TG_GATED], iv[_I_TG_IMPL] = ev.targets_gated, ev.targets_implausible
        fs[_F_IMPL_MAX] = ev.implausible_max_radps
        iv[_I_SEEN], iv[_I_TRAINED], iv[_I_GAPS] = (self._samples_seen, self._samples_trained,
                                                    self._gaps)
        d = self.denoiser
        iv[_I_DEN_LEN], iv[_I_DEN_SEEN] = d._len, d.n_seen
        f.den = d._store
        h = self._history
        nh = h.gate.shape[0]
        f.hb_H[:nh] = h.H[0]
        f.hb_gate[:nh] = h.gate
        f.hb_t[:nh] = h.t
        f.hb_noise[:nh] = h.noise
        iv[_I_HB_LEN] = nh
        net = self.net
        f.front = (fs, iv, cf, ci, s.ring_g, s.ring_a, s.sum_g, s.sum_gg, s.floor_g, s.best,
                   self._frozen_state.last, f.bools, f.sc, net._owner, net._gain, net._bias,
                   f.in_code, f.x, f.xc, st.support_lo, st.support_hi, f.hp, f.hb_H,
                   f.hb_gate, f.hb_t, f.hb_noise, f.den)
        f.back = (fs, iv, cf, ci, f.hp, f.hb_H, f.hb_gate, f.hb_t, f.hb_noise, self.drls.w,
                  self.drls.U, self.drls.sse, self.drls.n_errors, self._bias_kf,
                  self.axis_idx, f.tr_rows, f.tr_d, f.tr_gated, f.tr_at, f.sc2, f.e_buf)
        f.step = f.front + (self.drls.w, self.drls.U, self.drls.sse, self.drls.n_errors,
                            self._bias_kf, self.axis_idx, f.tr_rows, f.tr_d, f.tr_gated,
                            f.tr_at, f.sc2, f.e_buf, f.vals)
        self._one_live = True
        self._one_dirty = False

    def _one_sync(self) -> None:
        """Write the one-sample path's packed state back into the state dataclasses (before
        anything reads them); the packed state stays usable."""
        if not self._one_dirty:
            return
        self._one_dirty = False
        f = self._one
        assert f is not None
        fs, iv = f.fs, f.iv
        s = self._rest
        s.sum_a, s.sum_aa, s.floor_a = float(fs[_F_SUM_A]), float(fs[_F_SUM_AA]), float(
            fs[_F_FLOOR_A])
        s.t_mark_s, s.dt_s = float(fs[_F_T_MARK]), float(fs[_F_DT_W])
        s.pos, s.count, s.pushes = int(iv[_I_POS]), int(iv[_I_COUNT]), int(iv[_I_PUSHES])
        s.accel_seen, s.have_floor = bool(iv[_I_ACCEL_SEEN]), bool(iv[_I_HAVE_FLOOR])
        s.grade = int(iv[_I_GRADE])
        fr = self._frozen_state
        fr.run, fr.have_last = int(iv[_I_FRZ_RUN]), bool(iv[_I_FRZ_HAVE])
        tf = self._temperature
        tf.have = bool(iv[_I_T_HAVE])
        tf.T_filtered_degC = float(fs[_F_T_FILT])
        tf.rate_filtered_degC_per_min = float(fs[_F_RATE_FILT])
        tf.t_prev_s, tf.T_last_degC = float(fs[_F_T_PREV]), float(fs[_F_T_HELD])
        st = self._stream
        st.t0_s = float(fs[_F_T0]) if iv[_I_T0_SET] else None
        st.t_last_s, st.dt_ema_s = float(fs[_F_T_LAST]), float(fs[_F_DT_EMA])
        st.last_train_index, st.degraded = int(iv[_I_LAST_TRAIN]), bool(iv[_I_DEGRADED])
        st.drift_last = fs[_F_DRIFT_LAST:_F_DRIFT_LAST + 3].copy()
        ev = self._evidence
        ev.gate_open, ev.gate_run = int(iv[_I_GATE_OPEN]), int(iv[_I_GATE_RUN])
        ev.gate_run_max = int(iv[_I_GATE_RUN_MAX])
        ev.targets_gated, ev.targets_implausible = int(iv[_I_TG_GATED]), int(iv[_I_TG_IMPL])
        ev.implausible_max_radps = float(fs[_F_IMPL_MAX])
        self._samples_seen, self._samples_trained = int(iv[_I_SEEN]), int(iv[_I_TRAINED])
        self._gaps = int(iv[_I_GAPS])
        d = self.denoiser
        d._len, d.n_seen = int(iv[_I_DEN_LEN]), int(iv[_I_DEN_SEEN])
        hl = int(iv[_I_HB_LEN])
        nh = min(self.config.window_size, self._samples_seen)
        self._history = CarriedHistory(f.hb_H[None, hl - nh:hl].copy(),
                                       f.hb_gate[hl - nh:hl].copy(), self._history.cap,
                                       f.hb_t[hl - nh:hl].copy(), f.hb_noise[hl - nh:hl].copy())

    def _leave_one(self) -> None:
        """Leave the one-sample path before the array path (or a state change) runs: its
        state written back; it is read again on the next one-sample call."""
        if self._one_live:
            self._one_sync()
            self._one_live = False

    # ------------------------------------------------------------------ 1. validate
    @staticmethod
    def _as_inputs(t_s: ArrayLike, gyro_radps: ArrayLike, accel_mps2: ArrayLike | None,
                   temperature_degC: ArrayLike | None, orientation_xyzw: ArrayLike | None,
                   reference_radps: ArrayLike | None, stationary: ArrayLike | None
                   ) -> _Inputs:
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        if t.ndim != 1:
            raise ValueError(f't_s must be (N,) stamps in seconds, got shape {t.shape}')
        n = t.shape[0]

        def rows(name: str, a: ArrayLike | None, k: int, dtype: type = float
                 ) -> np.ndarray | None:
            # (N, k) or (N,) for k = 0; one sample also as (k,) or a scalar. Nothing is
            # reshaped that has another layout: a transposed (k, N) array or one of the
            # wrong length is refused, not read in the wrong order.
            if a is None:
                return None
            arr: np.ndarray = np.asarray(a, dtype)
            want = (n, k) if k else (n,)
            if arr.shape == want:
                return arr
            if n == 1 and arr.shape == ((k,) if k else ()):
                return arr.reshape(want)
            form = f'(N, {k})' if k else '(N,)'
            raise ValueError(f'{name} must be {form} with N = {n} (the length of t_s), got '
                             f'shape {arr.shape}')

        gyro = rows('gyro_radps', gyro_radps, 3)
        assert gyro is not None
        return _Inputs(t, gyro, rows('accel_mps2', accel_mps2, 3),
                       rows('temperature_degC', temperature_degC, 0),
                       rows('orientation_xyzw', orientation_xyzw, 4),
                       rows('reference_radps', reference_radps, 3),
                       rows('stationary', stationary, 0, bool))

    def _validate(self, x: _Inputs) -> np.ndarray:
        """Valid samples: finite, in range, not frozen (the ``frozen_samples``-th bit-identical
        repetition of the gyro triad on, a stuck sensor or a stale driver buffer), strictly
        increasing stamps; the others are counted in :attr:`rejected` (once, under the first
        reason that applies). One compiled pass, :func:`_validate_kernel`."""
        c = self.config
        n = x.t.shape[0]
        valid = np.empty(n, dtype=np.bool_)
        frozen = np.empty(n, dtype=np.bool_)
        counts = np.zeros(len(_REJECT), dtype=np.int64)
        s = self._frozen_state
        has_a = x.accel is not None
        a = np.ascontiguousarray(x.accel, dtype=np.float64) if has_a else _NO_ACCEL
        s.run, s.have_last = _validate_kernel(
            np.ascontiguousarray(x.t, dtype=np.float64),
            np.ascontiguousarray(x.gyro, dtype=np.float64), a, has_a, c.max_rate_radps,
            c.max_accel_mps2, float(self._stream.t_last_s), s.last, s.run, s.have_last,
            c.frozen_samples, valid, frozen, counts)
        for reason, cnt in zip(_REJECT, counts, strict=True):
            if cnt:
                self.rejected[reason] = self.rejected.get(reason, 0) + int(cnt)
        return valid

    def _track_time(self, t: np.ndarray) -> None:
        """Origin of the time input, input rate (smoothed interval) and gaps (> 5 intervals)
        of the valid samples ``t``."""
        s = self._stream
        if s.t0_s is None:
            s.t0_s = t[0]
        dts = (np.diff(np.concatenate([[s.t_last_s], t])) if np.isfinite(s.t_last_s)
               else np.diff(t))
        if dts.size:
            med = float(np.median(dts)) if dts.size > 2 else float(dts.mean())
            if not np.isfinite(s.dt_ema_s):
                s.dt_ema_s = med
            if med > 0:
                self._gaps += int(np.count_nonzero(dts > 5.0 * s.dt_ema_s))
                s.dt_ema_s += min(1.0, dts.size / 200.0) * (med - s.dt_ema_s)
        s.t_last_s = t[-1]

    # ------------------------------------------------------------------ 2. gate
    def _gate(self, v: _Inputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw training gate g(k) per valid sample, the training source
        s(k) = omega(k) - known(k) (module docstring) and the measured noise (n, 4) of
        :meth:`_stationary`."""
        c = self.config
        mode = c.training_mode
        n = v.n
        own, noise = self._stationary(v.t, v.gyro, v.accel)  # always run: keeps its window current
        if mode in ('auto', 'stationary'):
            stat = v.stationary if v.stationary is not None else own
        else:
            stat = np.zeros(n, dtype=bool)
        ref_ok = (np.zeros(n, dtype=bool) if v.reference is None
                  else np.all(np.isfinite(v.reference), axis=1))
        if mode == 'always':
            gate = np.ones(n, dtype=bool)
        elif mode == 'never':
            gate = np.zeros(n, dtype=bool)
        elif mode == 'stationary':
            gate = stat
        elif mode == 'reference':
            gate = ref_ok
        else:  # auto
            gate = ref_ok | stat
        known = np.zeros((n, 3))
        if np.isfinite(c.latitude_deg) and v.orientation is not None:
            er = earth_rate_sensor(v.orientation, c.latitude_deg)
            known = np.where(np.isfinite(er), er, 0.0)
        if v.reference is not None and mode in ('auto', 'reference'):
            known = np.where(ref_ok[:, None], v.reference, known)
        ev = self._evidence
        ev.gate_open += int(np.count_nonzero(gate))
        if v.reference is not None:
            ev.reference_seen += n
            ev.reference_fresh += int(np.count_nonzero(ref_ok))
        if n:  # longest run of open-gate samples, across chunks
            closed = np.flatnonzero(~gate)
            if closed.size == 0:
                ev.gate_run += n
            else:
                first_run = ev.gate_run + int(closed[0])
                inner = int(np.max(np.diff(closed)) - 1) if closed.size > 1 else 0
                ev.gate_run_max = max(ev.gate_run_max, first_run, inner)
                ev.gate_run = n - 1 - int(closed[-1])
            ev.gate_run_max = max(ev.gate_run_max, ev.gate_run)
        return gate, v.gyro - known, noise

    def _stationary(self, t: np.ndarray, gyro: np.ndarray, accel: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Own rest detector (see :func:`_stationary_kernel`); always keeps its window
        current so that a change of ``training_mode`` finds it ready. Returns the rest flag
        (n,) and the measured noise (n, 4): per-axis white-noise variance (rad/s)^2 and the
        sample interval (s) as they stood at each sample."""
        c = self.config
        if self._rest.window != c.stationary_window:
            self._rest = StationaryDetectorState.empty(c.stationary_window)
        s = self._rest
        an = (np.full(gyro.shape[0], np.nan) if accel is None
              else np.sqrt(np.einsum('ij,ij->i', accel, accel)))
        out = np.empty(gyro.shape[0], dtype=np.bool_)
        noise = np.empty((gyro.shape[0], 4))
        fixed = -1 if c.sensor_grade == 'auto' else _GRADES.index(c.sensor_grade)
        (s.sum_a, s.sum_aa, s.pos, s.count, s.pushes, s.accel_seen, s.floor_a, s.have_floor,
         s.t_mark_s, s.dt_s, s.grade) = _stationary_kernel(
            t, np.ascontiguousarray(gyro), an, s.ring_g, s.ring_a, s.sum_g, s.sum_gg,
            s.floor_g, s.best, s.sum_a, s.sum_aa, s.pos, s.count, s.pushes, s.accel_seen,
            s.floor_a, s.have_floor, s.t_mark_s, s.dt_s, s.grade,
            _explicit(c.stationary_gyro_std_radps), _explicit(c.stationary_gyro_max_radps),
            _explicit(c.stationary_accel_std_mps2), fixed, chi2_window_factor(c.stationary_window),
            FLOOR_RISE, _GRADE_ARW, _GRADE_STD, _GRADE_MAX, _GRADE_ACC, out, noise)
        return out, noise

    def rest_thresholds(self) -> dict[str, float | str]:
        """The rest detector's grade and thresholds as they stand (explicit, preset or
        self-calibrated), with the measured noise (JSON-ready)."""
        self._one_sync()
        c = self.config
        s = self._rest
        fixed = c.sensor_grade != 'auto'
        gi = _GRADES.index(c.sensor_grade) if fixed else s.grade
        grade = _GRADES[gi] if gi >= 0 else 'unknown'
        preset = GRADE_PRESETS.get(grade, {})
        f = chi2_window_factor(c.stationary_window)

        def std_thr(explicit: float, floor: np.ndarray | float, cap: float | None) -> float:
            if np.isfinite(explicit):
                return float(explicit)
            if cap is None:
                return math.nan
            if fixed or not s.have_floor:
                return float(cap)
            return float(min(math.sqrt(f * float(np.max(floor))), cap))

        gmax = _explicit(c.stationary_gyro_max_radps)

        return {
            'grade': grade,
            'arw_deg_rt_h': s.arw_deg_rt_h,
            'gyro_noise_radps': (math.sqrt(_quietest(*(float(v) for v in s.floor_g)))
                                 if s.have_floor else math.nan),
            'gyro_std_threshold_radps': std_thr(_explicit(c.stationary_gyro_std_radps),
                                                s.floor_g, preset.get('gyro_std_radps')),
            'gyro_max_threshold_radps': (gmax if np.isfinite(gmax)
                                         else float(preset.get('gyro_max_radps', math.nan))),
            'accel_std_threshold_mps2': std_thr(_explicit(c.stationary_accel_std_mps2),
                                                s.floor_a, preset.get('accel_std_mps2')),
            'closest_to_rest_ratio': float(s.best[0]),
            'closest_std_ratio': float(s.best[1]),
            'closest_mean_ratio': float(s.best[2]),
            'closest_accel_ratio': float(s.best[3]),
        }

    # ------------------------------------------------------------------ network inputs
    def _features(self, v: _Inputs) -> list[np.ndarray]:
        """Network inputs x(k) (N, n) of eq. (5): one matrix shared by all axes, or one per
        axis when the gyro rate itself is an input."""
        c = self.config
        t = v.t
        temp = rate = None
        if 'temperature' in c.inputs or 'temperature_rate' in c.inputs:
            T = np.full(t.shape[0], np.nan) if v.temperature is None else v.temperature
            s = self._temperature
            (temp, rate, s.have, s.T_filtered_degC, s.rate_filtered_degC_per_min, s.t_prev_s,
             s.T_last_degC) = _temperature_features(
                t, np.ascontiguousarray(T, dtype=np.float64), c.temperature_rate_tau_s,
                s.have, s.T_filtered_degC, s.rate_filtered_degC_per_min, s.t_prev_s,
                s.T_last_degC)
            mid = 0.5 * (c.temperature_min_degC + c.temperature_max_degC)
            temp = np.where(np.isfinite(temp), temp, mid)
        t0 = self._stream.t0_s
        cols: list[np.ndarray | None] = []
        for name in c.inputs:
            if name == 'time':
                cols.append(t - t0)
            elif name == 'temperature':
                cols.append(temp)
            elif name == 'temperature_rate':
                cols.append(rate)
            else:
                cols.append(None)  # per axis
        if not self._per_axis_features:  # no None among the columns
            return [np.column_stack([col for col in cols if col is not None])]
        return [np.column_stack([col if col is not None else v.gyro[:, ax] * DPH_PER_RADPS
                                 for col in cols]) for ax in range(3)]

    # ------------------------------------------------------------------ 3. targets
    def _targets(self, source: np.ndarray, gate: np.ndarray) -> _Targets:
        """Push the training source into the streaming denoiser; the targets that become
        ready at the hop ends of this chunk, with the eroded gate at j.

            d(j) = IDWT(v_N, threshold(delta_1..N, mu))(j),  mu = sigma sqrt(2 ln W)  (eq. 1)

        the N-level DWT of the last W samples of s with its approximation v_N kept and its
        details delta thresholded (soft: eq. 1), at j at least D from the window's end.
        """
        g0 = self.denoiser.n_seen
        ends_g, idx, val = self.denoiser.push(source)
        n_hist = self._history.gate.shape[0]
        base = g0 - n_hist  # global index of row 0 (history, then chunk)
        gate_all = np.concatenate([self._history.gate, gate])
        if not ends_g.size:
            e = np.zeros(0, dtype=np.int64)
            return _Targets(e, e, np.zeros((0, 3)), np.zeros(0, dtype=bool), gate_all, n_hist)
        rows = idx.reshape(-1) - base
        ok = (rows >= 0) & (rows < gate_all.shape[0])
        at = np.repeat(ends_g - g0, idx.shape[1])
        rows = rows[ok]
        return _Targets(rows, at[ok], val.reshape(-1, 3)[ok],
                        self._eroded_gate(gate_all, rows), gate_all, n_hist)

    def _eroded_gate(self, gate_all: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Gate at ``rows`` eroded by the denoiser support E: train at j only if the raw gate
        holds on [j - E, j + E] (not eroded in ``training_mode='always'``)."""
        if self.config.training_mode == 'always':
            return gate_all[rows]
        E = self.erosion
        m = gate_all.shape[0]
        cs = np.concatenate([[0], np.cumsum(~gate_all)])
        lo = np.maximum(rows - E, 0)
        hi = np.minimum(rows + E + 1, m)
        return gate_all[rows] & ((cs[hi] - cs[lo]) == 0) & (rows - E >= 0) & (rows + E < m)

    # ------------------------------------------------------------------ 4. train / predict
    def _supported(self, X: list[np.ndarray], H: list[np.ndarray], gate: np.ndarray
                   ) -> list[np.ndarray]:
        """Wavelons for the prediction: with ``input_support: clamp`` every network input is
        clipped to the range it had over the samples so far with the training gate open
        (including k), so that the drift falls back to the last well-supported estimate
        instead of extrapolating eqs. (4)-(5) in time, temperature or rate; unchanged rows
        keep h(k). Training always uses the unclipped h."""
        s = self._stream
        R, nin = len(X), X[0].shape[1]
        if s.support_lo is None or s.support_lo.shape != (R, nin):
            s.support_lo = np.full((R, nin), np.inf)
            s.support_hi = np.full((R, nin), -np.inf)
        assert s.support_hi is not None
        clamp = self.config.input_support == 'clamp'
        gate_c = np.ascontiguousarray(gate, dtype=np.bool_)
        out = []
        for r in range(R):
            Xr = np.ascontiguousarray(X[r], dtype=np.float64)
            Xc = np.empty_like(Xr)
            changed = np.zeros(Xr.shape[0], dtype=np.bool_)
            lo_r, hi_r = s.support_lo[r].copy(), s.support_hi[r].copy()
            if not _support_kernel(Xr, gate_c, lo_r, hi_r, clamp, Xc, changed):
                # non-finite inputs: numpy's NaN rules
                lo_r, hi_r = s.support_lo[r].copy(), s.support_hi[r].copy()
                Xc, changed = self._support_numpy(Xr, gate_c, lo_r, hi_r, clamp)
            s.support_lo[r], s.support_hi[r] = lo_r, hi_r
            if changed.any():
                Hr = H[r].copy()
                Hr[changed] = self.net.hidden_output(Xc[changed])
                out.append(Hr)
            else:
                out.append(H[r])
        return out

    @staticmethod
    def _support_numpy(X: np.ndarray, gate: np.ndarray, lo_c: np.ndarray, hi_c: np.ndarray,
                       clamp: bool) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_support_kernel` with numpy (inputs with NaN/Inf); lo_c, hi_c in place."""
        if np.all(X >= lo_c) and np.all(X <= hi_c):  # inside: nothing to clip
            if gate.any():
                Xg = X[gate]
                lo_c[:] = np.minimum(lo_c, Xg.min(axis=0))
                hi_c[:] = np.maximum(hi_c, Xg.max(axis=0))
            return X, np.zeros(X.shape[0], dtype=np.bool_)
        if gate.any():
            lo = np.minimum.accumulate(np.where(gate[:, None], X, np.inf), axis=0)
            hi = np.maximum.accumulate(np.where(gate[:, None], X, -np.inf), axis=0)
            lo = np.minimum(lo, lo_c)
            hi = np.maximum(hi, hi_c)
        else:
            lo = np.broadcast_to(lo_c, X.shape)
            hi = np.broadcast_to(hi_c, X.shape)
        changed = np.zeros(X.shape[0], dtype=np.bool_)
        Xc = X
        if clamp:
            have = np.isfinite(lo) & np.isfinite(hi)
            Xc = np.where(have, np.minimum(np.maximum(X, lo), hi), X)
            changed = np.any(Xc != X, axis=1)
        lo_c[:] = lo[-1]
        hi_c[:] = hi[-1]
        return Xc, changed

    def _train_predict(self, Hp: list[np.ndarray], Hcat: list[np.ndarray], tg: _Targets,
                       g0: int, source: np.ndarray, tcat: np.ndarray, ncat: np.ndarray
                       ) -> np.ndarray:
        """DRLS on every gated target at the hop end where it became ready, then the drift
        with the weights as they are at k; (n, 3) rad/s. Per axis:

            e(j)     = d(j) - sum_a w_a h_a(j)                       (15c)
            U_a      = U_a/lam / (1 + U_a/lam h_a(j)^2)              (15b)
            w_a      = w_a + U_a h_a(j) e(j)                         (15a)
            drift(k) = sum_a w_a h_a(k)                              (4)

        h from eq. (5), h_l(k) = phi(sum_i a_li x_i(k) - b_l); the bound and normalisation
        of the step are in :mod:`fog_drift_compensator.wnn.drls`.

        A denoised target with |d| >= ``drift_max_radps`` is beyond any plausible drift
        (motion or a fault) and never trained on.
        """
        c = self.config
        n = Hp[0].shape[0]
        drift = np.zeros((n, 3))
        first = self.axis_idx[0] if self.axis_idx.size else -1
        # (M, 3) targets trained on: gated, finite and plausible
        usable = (tg.gated[:, None] & np.isfinite(tg.d)
                  & (np.abs(tg.d) < c.drift_max_radps))
        if tg.gated.any():
            ax_d = tg.d[tg.gated][:, self.axis_idx]
            fin = np.all(np.isfinite(ax_d), axis=1)
            big = fin & np.any(np.abs(ax_d) >= c.drift_max_radps, axis=1)
            ev = self._evidence
            ev.targets_gated += int(np.count_nonzero(fin))
            ev.targets_implausible += int(np.count_nonzero(big))
            if big.any():
                ev.implausible_max_radps = max(ev.implausible_max_radps,
                                               float(np.max(np.abs(ax_d[big]))))
        bound = DIVERGED_FACTOR * c.drift_max_radps
        gate_c, t_c, noise_c = tg.gate_all[tg.n_hist:], tcat[tg.n_hist:], ncat[tg.n_hist:]
        for ax in self.axis_idx:
            r = ax if self._per_axis_features else 0
            rows_a, d_a, at_a = tg.rows, tg.d[:, ax], tg.at
            use = usable[:, ax]
            if not use.all():
                rows_a, d_a, at_a = rows_a[use], d_a[use], at_a[use]
            before = self.drls.n_errors[ax]
            pred = np.zeros(n)
            i0 = 0  # the samples from i0 on run with the state as it is
            while i0 < n:
                rows, d_upd, at = rows_a, d_a, at_a
                if i0:  # after a restart at i0 - 1: the targets due from sample i0 on
                    keep = at_a >= i0
                    rows, d_upd, at = rows_a[keep], d_a[keep], at_a[keep] - i0
                sse0, n0 = float(self.drls.sse[ax]), float(self.drls.n_errors[ax])
                if c.bias_state != 'off':
                    seg, e = self._bias_state(Hcat[r], rows, d_upd, at, Hp[r][i0:], ax,
                                              source[i0:, ax], gate_c[i0:], t_c[i0:],
                                              noise_c[i0:])
                else:
                    seg, e = self.drls.update_predict(Hcat[r], d_upd, at, Hp[r][i0:],
                                                      output=ax, rows=rows)
                    if c.evidence_shrink:
                        seg = self._shrink(seg, e, at, sse0, n0)
                bad = ~(np.abs(seg) <= bound)  # non-finite, or beyond any plausible drift
                if not bad.any():
                    pred[i0:] = seg
                    if not np.all(np.isfinite(self.drls.w[ax])):
                        self._restart_axis(ax)  # cannot happen with a finite output
                    break
                # diverged at sample i0 + k: 0 there, every state restarted, and the rest of
                # the chunk run again from the next sample on the targets due from it on, with
                # the error sums as they were at that sample: as when the samples come one
                # per call (the same result however a stream is fed; checked with a hop of 1,
                # a target due at every sample)
                k = int(np.argmax(bad))
                pred[i0:i0 + k] = seg[:k]
                ek = e[:int(np.searchsorted(at, k, side='right'))]
                ek = ek[np.isfinite(ek)]
                self._restart_axis(ax)
                # summed in the kernels' order: sse0 + e_0^2 + e_1^2 + ... left to right
                self.drls.sse[ax] = np.cumsum(np.concatenate(([sse0], ek * ek)))[-1]
                self.drls.n_errors[ax] = n0 + ek.size
                i0 += k + 1
            trained = int(self.drls.n_errors[ax] - before)
            drift[:, ax] = pred
            if ax == first:
                self._samples_trained += trained
                if trained:  # last hop end of this chunk at which a gated target was used
                    self._stream.last_train_index = int(g0 + at_a[-1])
        return drift

    def _aid(self, v: _Inputs, drift: np.ndarray, gate: np.ndarray, source: np.ndarray,
             noise: np.ndarray) -> np.ndarray:
        """Stage 4b, ``accel_aiding``: the drift (n, 3) corrected in motion by the
        accelerometer-aided bias observation of :mod:`fog_drift_compensator.aiding` (drift
        unchanged without an accelerometer until one is seen)."""
        a = (np.full((v.n, 3), np.nan) if v.accel is None
             else np.ascontiguousarray(v.accel))
        return self._aid_arrays(np.ascontiguousarray(v.t), np.ascontiguousarray(v.gyro), a,
                                np.ascontiguousarray(drift), np.ascontiguousarray(gate),
                                np.ascontiguousarray(source), np.ascontiguousarray(noise))

    def _aid_arrays(self, t: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                    drift: np.ndarray, gate: np.ndarray, source: np.ndarray,
                    noise: np.ndarray) -> np.ndarray:
        """:func:`~fog_drift_compensator.aiding._aiding_kernel` on contiguous arrays of n
        samples with the configuration; (n, 3) the corrected drift."""
        c = self.config
        s = self._aiding
        mask = np.zeros(3, dtype=np.bool_)
        mask[self.axis_idx] = True
        out = np.empty((t.shape[0], 3))
        _aiding_kernel(t, gyro, accel, drift, gate, source, noise, mask, s.q, s.alp, s.delta,
                       s.P, s.Fs, s.f,
                       c.accel_aiding_tau_s, c.accel_aiding_tilt_std_rad, c.bias_state_tau_s,
                       c.drift_max_radps, c.drift_max_radps ** 2,
                       -1 if c.sensor_grade == 'auto' else _GRADES.index(c.sensor_grade),
                       _GRADE_ARW, _GRADE_AID_TAU, c.accel_aiding_scale_std,
                       c.accel_aiding_rotation_rw, c.accel_aiding_tilt_rate_radps, out)
        return out

    def _bias_kf0(self) -> np.ndarray:
        """Initial bias state of one axis (``BIAS_KF_COLUMNS``): b = r = b_w = 0 with the
        variance of the plausibility bound drift_max_radps on b and b_w and of that bound
        over bias_state_rate_tau_s on r; no previous network output; even odds."""
        c = self.config
        p11 = (c.drift_max_radps / c.bias_state_rate_tau_s) ** 2 if (
            c.bias_state_rate_tau_s > 0.0) else 0.0
        p0 = c.drift_max_radps ** 2
        return np.array([0.0, p0, math.nan, 0.0, 0.0, p11, math.nan, 0.0, p0, 0.0])

    def _bias_state(self, H_src: np.ndarray, rows: np.ndarray, d_upd: np.ndarray,
                    at: np.ndarray, H_pred: np.ndarray, ax: int, src: np.ndarray,
                    gate: np.ndarray, t: np.ndarray, noise: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Network plus random-walk bias state of axis ``ax`` (:func:`_bias_state_kernel`)
        over the chunk: training source ``src`` (n,), raw gate (n,), stamps (n,), measured
        noise (n, 4); (n,) rad/s and the (M,) a-priori errors of the targets."""
        c = self.config
        d = self.drls
        lam = c.forgetting_factor
        n_cap = 1.0 / (1.0 - lam) if lam < 1.0 else math.inf
        kappa = float(2 ** (c.decomposition_level + 1) * self.net.n_units)
        y = np.empty(H_pred.shape[0])
        e = np.empty(at.shape[0])
        d.sse[ax], d.n_errors[ax] = _bias_state_kernel(
            d.w[ax], d.U[ax], np.ascontiguousarray(H_src),
            np.ascontiguousarray(rows, np.int64), np.ascontiguousarray(d_upd, np.float64),
            np.ascontiguousarray(at, np.int64), np.ascontiguousarray(H_pred),
            np.ascontiguousarray(src, np.float64), np.ascontiguousarray(gate),
            np.ascontiguousarray(t), np.ascontiguousarray(noise), d.lam, d.gain_limit,
            d.step_mode, float(d.sse[ax]), float(d.n_errors[ax]), bool(c.evidence_shrink),
            n_cap, kappa, c.bias_state == 'level', c.bias_state_tau_s,
            c.bias_state_rate_tau_s, c.drift_max_radps,
            self._bias_kf[ax], y, e, bool(c.bias_state_anchor), c.bias_state_rate_select_s)
        return y, e

    def _restart_axis(self, ax: int) -> None:
        """Axis ``ax`` diverged: its weights, gains and bias state back to their initial
        values (the error sums kept), and the compensator marked degraded."""
        self._stream.degraded = True
        self.drls.restart(output=ax)
        self._bias_kf[ax] = self._bias_kf0()

    def _shrink(self, pred: np.ndarray, e: np.ndarray, at: np.ndarray, sse0: float,
                n0: float) -> np.ndarray:
        """Do no harm: the drift estimate y(k) shrunk toward 0 (the raw rate) by its own
        uncertainty, y'(k) = y(k) y(k)^2 / (y(k)^2 + s_b^2(k)) (a Wiener gain), with

            s_b^2(k) = kappa sigma_e^2(k) / n(k),   kappa = 2^(N+1) L'

        sigma_e^2(k) the mean squared DRLS a-priori error (15c) of the n(k) targets trained
        before k (n capped at 1/(1 - lambda), the memory of the forgetting factor), kappa the
        correlation length of the denoised targets (2^N samples) times the number L' of
        weights (bias unit included), whose per-weight gains (15b) each take the whole
        error, times 2: the factor chosen on the config/sim/ examples
        (tests/test_do_no_harm.py; 1 leaves vehicle.yaml 0.04 % worse than raw), reported
        on the demo scenarios and BROAD (docs/compensation.md). With little
        evidence (few or short rests, a target the model cannot follow: large sigma_e) the
        output stays near the raw rate; with a long record it is y(k)."""
        if not np.isfinite(n0) or (n0 == 0 and e.size == 0):
            return pred
        lam = self.config.forgetting_factor
        n_cap = 1.0 / (1.0 - lam) if lam < 1.0 else math.inf
        kappa = float(2 ** (self.config.decomposition_level + 1) * self.net.n_units)
        out = np.empty_like(pred)
        _shrink_kernel(np.ascontiguousarray(pred), np.ascontiguousarray(e, dtype=np.float64),
                       np.ascontiguousarray(at, dtype=np.int64), sse0, n0, n_cap, kappa, out)
        return out

    # ------------------------------------------------------------------ 5. carry
    def _carry(self, Hcat: list[np.ndarray], gate_all: np.ndarray, tcat: np.ndarray,
               ncat: np.ndarray) -> None:
        """Keep the wavelons, raw gate, stamps and measured noise of the last W samples for
        the next chunk."""
        h = self._history
        h.H = np.stack([Hr[-h.cap:] for Hr in Hcat])
        h.gate = gate_all[-h.cap:]
        h.t = tcat[-h.cap:]
        h.noise = ncat[-h.cap:]

    def _hold_invalid(self, drift: np.ndarray, valid: np.ndarray, sel: np.ndarray) -> None:
        """Invalid rows hold the drift of the last valid sample before them (finite), in
        place; they are flagged invalid in the result."""
        inval = np.flatnonzero(~valid)
        if inval.size:
            pos = np.searchsorted(sel, inval) - 1
            held = np.where(pos[:, None] >= 0, drift[sel[np.maximum(pos, 0)]]
                            if sel.size else 0.0, self._stream.drift_last)
            drift[inval] = held

    # ------------------------------------------------------------------ reporting
    @property
    def training_residual_radps(self) -> np.ndarray:
        """RMS of the DRLS a-priori errors (target - prediction) so far, per axis, rad/s."""
        sse, n = self.drls.sse, self.drls.n_errors
        return np.array([math.sqrt(sse[i] / n[i]) if n[i] > 0 else math.nan
                         for i in range(3)])

    @property
    def drift_std_radps(self) -> np.ndarray:
        """1-sigma uncertainty of the drift estimate per axis, rad/s: the training residual
        RMS (1e-3 rad/s before any training) and, with a bias state, the variance of its
        output added, sqrt(sse / n + P) (P00, or the mixture's with the model selection,
        :func:`_bias_output_var`; it starts at drift_max_radps^2: before any training the
        drift is only known to be plausible)."""
        sse, n = self.drls.sse, self.drls.n_errors
        if self.config.bias_state == 'off':
            return np.array([math.sqrt(sse[i] / n[i]) if n[i] > 0 else 1.0e-3
                             for i in range(3)])
        kf = self._bias_kf
        c = self.config
        sel = c.bias_state_rate_select_s > 0.0 and c.bias_state_rate_tau_s > 0.0
        return np.array([math.sqrt((sse[i] / n[i] if n[i] > 0 else 1.0e-6)
                                   + _bias_output_var(kf[i], sel)) for i in range(3)])

    @property
    def state(self) -> str:
        """'degraded', 'warming_up' (never trained), 'training' (trained within the last
        hop + 1 s) or 'predicting'."""
        self._one_sync()
        s = self._stream
        if s.degraded:
            return 'degraded'
        if self.samples_trained == 0:
            return 'warming_up'
        rate = s.dt_ema_s if np.isfinite(s.dt_ema_s) and s.dt_ema_s > 0 else 0.01
        recent = self.samples_seen - 1 - s.last_train_index
        window = self.config.window_hop + max(1, int(1.0 / rate))
        return 'training' if recent <= window else 'predicting'

    @property
    def stats(self) -> dict[str, Any]:
        """Counters and state for diagnostics (JSON-ready)."""
        self._one_sync()
        dt = self._stream.dt_ema_s
        return {
            'state': self.state,
            'samples_seen': int(self.samples_seen),
            'samples_trained': int(self.samples_trained),
            'rejected': dict(self.rejected),
            'gaps': int(self.gaps),
            'training_residual_radps': self.training_residual_radps.tolist(),
            'input_rate_hz': float(1.0 / dt) if np.isfinite(dt) and dt > 0 else 0.0,
        }

    def warnings(self) -> list[str]:
        """Why the compensator is not correcting, each with its measured figure against
        the threshold (one line each; empty when nothing is wrong):

        - no training yet after ``10 stationary_window`` and ``2 window_size`` samples:
          never stationary (the rest test's closest approach), reference stale, rests
          shorter than the denoiser support, or the plausibility bound ``drift_max_radps``;
        - training stopped: nothing trained in the last half of the stream (and >= 300 s);
        - a FOG-grade sensor without ``latitude_deg``: Earth rate is learned as drift;
        - input rejected: a rejection reason (``_REJECT``) for at least
          ``REJECTED_WARN_FRACTION`` of the samples given (at least 10), with its count;
        - temperature input NaN (missing or stale) on at least
          ``TEMPERATURE_MISSING_WARN_FRACTION`` of the temperature samples given, or outside
          ``TEMPERATURE_PLAUSIBLE_DEGC`` on at least ``REJECTED_WARN_FRACTION`` of them;
        - degraded: the network diverged and was restarted (sticky);
        - ``latitude_deg`` set but no orientation on at least
          ``ORIENTATION_MISSING_WARN_FRACTION`` of the samples: Earth rate not removed there;
        - a sample interval above ``MAX_PLAUSIBLE_INTERVAL_S`` (stamps not in seconds).
        """
        self._one_sync()
        c = self.config
        ev = self._evidence
        out: list[str] = []
        dt = self._stream.dt_ema_s
        if self._samples_seen >= 10 and np.isfinite(dt) and dt > MAX_PLAUSIBLE_INTERVAL_S:
            out.append(f'sample interval {dt:.6g} s ({1.0 / dt:.3g} Hz): t_s is in seconds '
                       '(stamps in ms, us or ns by mistake?); the rates, the rest test and '
                       'the grade detection assume seconds')
        rejected = dict(self.rejected)
        out.extend(rejection_warnings(rejected, self._samples_seen + sum(rejected.values()),
                                      c))
        given, missing = self._temp_given, self._temp_missing
        if given >= 10 and missing >= TEMPERATURE_MISSING_WARN_FRACTION * given:
            out.append(f'temperature input: NaN (missing or stale) on {missing} of {given} '
                       f'samples ({100.0 * missing / given:.3g} %): the temperature inputs '
                       'hold the last value (mid-range before the first); check the '
                       'temperature topic, its stamps against the Imu\'s and '
                       'temperature_timeout_s')
        outside = self._temp_outside
        if given >= 10 and outside >= 10 and outside >= REJECTED_WARN_FRACTION * given:
            lo, hi = TEMPERATURE_PLAUSIBLE_DEGC
            out.append(f'temperature input: {outside} of {given} samples outside {lo:g} to '
                       f'{hi:g} degC (e.g. {self._temp_example:.6g}): no gyro runs there; '
                       'sensor_msgs/Temperature is in degC (Kelvin or Fahrenheit?)')
        if self._stream.degraded:
            out.append(f'degraded: the network diverged (non-finite weights, or an output '
                       f'beyond {DIVERGED_FACTOR:g} x drift_max_radps) and '
                       f'was restarted from its initial state, so the drift estimate started '
                       f'again from 0 (forgetting_factor {c.forgetting_factor:g}, gain_limit '
                       f'{c.gain_limit:g}; eq. 15 with a small forgetting factor diverges, '
                       'docs/paper_repro.md)')
        qg, qm = self._q_given, self._q_missing
        if (np.isfinite(c.latitude_deg) and qg >= 10
                and qm >= ORIENTATION_MISSING_WARN_FRACTION * qg
                and c.training_mode not in ('never', 'reference')):
            out.append(f'Earth rate: latitude_deg is set but the orientation is unknown on '
                       f'{qm} of {qg} samples ({100.0 * qm / qg:.3g} %; no Imu orientation and '
                       'no mounting): there the Earth rate (up to 15 deg/h) is not removed '
                       'and is learned as drift')
        th = self.rest_thresholds()
        mode = c.training_mode
        enough = (self.samples_seen >= max(10 * c.stationary_window, 2 * c.window_size))
        if mode != 'never' and self.samples_trained == 0 and enough:
            n = self.samples_seen
            ref_note = ''
            if ev.reference_seen:
                ref_note = (f'; reference fresh on {ev.reference_fresh} of '
                            f'{ev.reference_seen} samples')
            if mode == 'reference' or (mode == 'auto' and ev.reference_seen
                                        and ev.gate_open == 0 and ev.reference_fresh == 0
                                        and float(th['closest_to_rest_ratio']) >= 1.0):
                out.append(f'no training: reference stale (fresh on {ev.reference_fresh} of '
                           f'{max(ev.reference_seen, n)} samples, reference_timeout_s)')
            elif ev.gate_open == 0:
                out.append(
                    'no training: never stationary in '
                    f'{n} samples (sensor_grade {c.sensor_grade}, detected '
                    f'{th["grade"]}, ARW {th["arw_deg_rt_h"]:.3g} deg/sqrt(h)); closest '
                    f'window: gyro std {th["closest_std_ratio"]:.3g} x threshold '
                    f'{th["gyro_std_threshold_radps"]:.3g} rad/s, |mean| '
                    f'{th["closest_mean_ratio"]:.3g} x {th["gyro_max_threshold_radps"]:.3g} '
                    f'rad/s, accel std {th["closest_accel_ratio"]:.3g} x '
                    f'{th["accel_std_threshold_mps2"]:.3g} m/s^2' + ref_note
                    + _bias_bound_hint(th, c) + _units_hint(th))
            elif ev.targets_gated == 0:
                need = 2 * self.erosion + 1
                out.append(f'no training: rests too short, longest {ev.gate_run_max} samples '
                           f'< {need} (denoiser support, wavelet {c.wavelet} level '
                           f'{c.decomposition_level})')
            elif ev.targets_implausible:
                out.append(
                    'no training: gate closed by the plausibility bound, '
                    f'{ev.targets_implausible} of {ev.targets_gated} targets with |d| up to '
                    f'{ev.implausible_max_radps:.3g} rad/s >= drift_max_radps '
                    f'{c.drift_max_radps:.3g}')
        if self.samples_trained > 0 and mode != 'never':
            s = self._stream
            since = self.samples_seen - 1 - s.last_train_index
            dt = s.dt_ema_s if np.isfinite(s.dt_ema_s) and s.dt_ema_s > 0 else math.nan
            if since > 0.5 * self.samples_seen and since * dt >= 300.0:
                out.append(f'training stopped: nothing trained for the last {since} samples '
                           f'({since * dt:.0f} s, {100.0 * since / self.samples_seen:.0f} % '
                           'of the stream); the drift is predicted from older rests')
        if (th['grade'] == 'fog' and not np.isfinite(c.latitude_deg)
                and mode not in ('never', 'reference')):
            out.append(f'FOG-grade sensor (ARW {th["arw_deg_rt_h"]:.3g} deg/sqrt(h)) without '
                       'latitude_deg: Earth rate (up to 15 deg/h) will be learned as drift '
                       '(set the parameter latitude_deg, degrees north, and give an '
                       'orientation: the Imu one or mounting)')
        return out

    # ------------------------------------------------------------------ persistence
    def _config_key(self) -> str:
        return repr(sorted(self.config.structural_key().items()))

    def save_state(self, path: str | os.PathLike[str]) -> None:
        """Write the learned state atomically (:func:`fileio.atomic_path`: a temp file in the
        same directory, synced, then renamed; mode 0666 & ~umask). A missing directory or a
        failed rename raises StateFileError.

        File (npz, version 1): version, config (structural key), w (3, L'), U (3, L'),
        resid (3, 3) = per axis [sum e^2, count, 0], samples_trained; and, once there is
        something to keep (optional keys, ignored by readers that do not know them):
        support_lo, support_hi (R, n_inputs) the training support of ``input_support:
        clamp`` (R = 3 with the rate input, else 1), bias_state (3, 6) = per axis [b rad/s,
        P00 (rad/s)^2, stamp of its last update s, r rad/s^2, P01, P11] (a (3, 3) bias state
        of an earlier file loads with r = P01 = P11 = 0).
        """
        self._one_sync()
        st = self.drls.get_state()
        resid = np.column_stack([st.sse, st.n_errors, np.zeros(3)])
        extra: dict[str, Any] = {}
        s = self._stream
        if s.support_lo is not None and s.support_hi is not None and np.all(
                np.isfinite(s.support_lo)) and np.all(np.isfinite(s.support_hi)):
            extra['support_lo'], extra['support_hi'] = s.support_lo, s.support_hi
        if np.any(np.isfinite(self._bias_kf[:, 2])):
            extra['bias_state'] = self._bias_kf
        with atomic_path(path, 'state file', error=StateFileError) as tmp, \
                open(tmp, 'wb') as fh:
            np.savez(fh, version=np.int64(STATE_VERSION),
                     config=np.array(self._config_key()), w=st.w, U=st.U, resid=resid,
                     samples_trained=np.int64(self.samples_trained), **extra)
            fh.flush()
            os.fsync(fh.fileno())

    def load_state(self, path: str | os.PathLike[str]) -> None:
        """Load weights and gains saved by :meth:`save_state`.

        Raises StateFileError (state untouched) for a missing, corrupt or incompatible file.
        """
        self._leave_one()
        try:
            with open(os.fspath(path), 'rb') as fh, np.load(fh, allow_pickle=False) as z:
                version = int(z['version'])
                cfg = str(z['config'])
                w, U, resid = z['w'], z['U'], z['resid']
                trained = int(z['samples_trained'])
                opt = {k: np.array(z[k], dtype=np.float64)
                       for k in ('support_lo', 'support_hi', 'bias_state') if k in z.files}
        except FileNotFoundError as err:
            raise StateFileError(f'state file not found: {path}') from err
        except Exception as err:  # zipfile/ValueError/KeyError/OSError: corrupt or foreign
            raise StateFileError(f'state file {path} is corrupt or not a compensator state: '
                                 f'{err}') from err
        if version != STATE_VERSION:
            raise StateFileError(f'state file {path} has version {version}, '
                                 f'expected {STATE_VERSION}')
        if cfg != self._config_key():
            raise StateFileError(f'state file {path} was saved with other structural '
                                 'parameters (network/denoiser settings differ)')
        if resid.shape != (3, 3):
            raise StateFileError(f'state file {path} holds invalid residual statistics')
        shape = (3 if self._per_axis_features else 1, len(self.config.inputs))
        lo, hi = opt.get('support_lo'), opt.get('support_hi')
        if (lo is None) != (hi is None) or (lo is not None and hi is not None and not (
                lo.shape == hi.shape == shape and np.all(np.isfinite(lo))
                and np.all(np.isfinite(hi)) and np.all(lo <= hi))):
            raise StateFileError(f'state file {path} holds an invalid training support '
                                 f'(expected support_lo <= support_hi of shape {shape})')
        kf = opt.get('bias_state')
        if kf is not None and kf.ndim == 2 and kf.shape == (3, 3):  # before the rate state
            kf = np.column_stack([kf, np.zeros((3, 3))])
        if kf is not None and kf.ndim == 2 and kf.shape == (3, 6):  # before the selection:
            # no previous network output, the walk alone where the rate model was, even odds
            kf = np.column_stack([kf, np.full(3, np.nan), kf[:, 0], kf[:, 1], np.zeros(3)])
        if kf is not None and not (
                kf.shape == (3, BIAS_KF_COLUMNS)
                and np.all(np.isfinite(kf[:, [0, 1, 3, 4, 5, 7, 8, 9]]))
                and np.all(kf[:, 1] > 0.0) and np.all(kf[:, 5] >= 0.0)
                and np.all(kf[:, 8] > 0.0)):
            raise StateFileError(f'state file {path} holds an invalid bias state')
        try:
            self.drls.set_state(w, U, sse=resid[:, 0], n_errors=resid[:, 1])
        except ConfigError as err:
            raise StateFileError(f'state file {path} holds invalid weights or gains: '
                                 f'{err}') from err
        self.samples_trained = trained
        if lo is not None and hi is not None:
            self._stream.support_lo, self._stream.support_hi = lo, hi
        if kf is not None:
            self._bias_kf = kf.copy()
