"""The online drift compensator: one object, driven sample by sample by the ROS node and by
whole arrays in ``fogdc replay`` — the same arithmetic either way.

Per gyro axis (DESIGN.md data flow):

    training source s(k) = omega(k) - known(k)      known = reference rate when training
                                                   against it, else Earth rate if latitude
                                                   and orientation are known, else 0
    StreamingDenoiser(W, H, D)  -> target d(j) = denoised s at j, ready at k in [j+D, j+D+H-1]
    features x(k) from the inputs (time, temperature, dT/dt, rate) -> wavelons h(k) (eq. 5)
    gate g(j) (training_mode; eroded by the denoiser support so that a target never mixes
      in samples where training was not allowed)
    at each hop end k: DRLS (eq. 15) on every gated (h(j), d(j)) that became ready
    drift(k) = w . h(k) (eq. 4, current weights)   corrected(k) = omega(k) - drift(k)

Causality: drift(k) uses only samples <= k (targets are ready only after their window is
complete). Invalid samples (non-finite values, stamps that do not increase) are rejected
before anything else and never touch the state.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np
from numba import njit

from fog_drift_compensator.config import (
    PARAMETER_SPECS,
    RUNTIME_PARAMETERS,
    CompensatorConfig,
    ParamSpec,
)
from fog_drift_compensator.denoise.streaming import StreamingDenoiser
from fog_drift_compensator.denoise.wavelet import support_radius
from fog_drift_compensator.errors import ConfigError, StateFileError
from fog_drift_compensator.frames import DPH_PER_RADPS, earth_rate_sensor
from fog_drift_compensator.wnn.drls import _drls_step
from fog_drift_compensator.wnn.network import WaveletNetwork

__all__ = [
    'PARAMETER_SPECS',
    'RUNTIME_PARAMETERS',
    'CompensationResult',
    'Compensator',
    'CompensatorConfig',
    'ParamSpec',
]

_AXIS_INDEX = {'x': 0, 'y': 1, 'z': 2}
STATE_VERSION = 1


@dataclass
class CompensationResult:
    """Output of :meth:`Compensator.process` for N input samples."""

    drift_radps: np.ndarray  # (N, 3)
    corrected_radps: np.ndarray  # (N, 3)
    valid: np.ndarray  # (N,) bool
    training: np.ndarray  # (N,) bool, raw gate decision per sample
    drift_std_radps: np.ndarray  # (3,)


@njit(cache=True)
def _run_axis(Hc, off, tgt, gate, ends, lag, hop, w, U, lam, gain_limit, normalised,
              drift_max, pred, resid):
    """Predict and train one axis over a chunk (see module docstring).

    Hc (M, L) hidden outputs of carried history + chunk; the chunk starts at row ``off``.
    tgt (M,) targets (NaN = none), gate (M,) eroded training gate, ends (N,) hop-end flags.
    resid (3,) accumulators: [sum e^2, count, last |e|]. Targets with |d| >= drift_max are
    skipped.
    """
    n = ends.shape[0]
    L = w.shape[0]
    for i in range(n):
        loc = off + i
        if ends[i]:
            lo = loc - lag - hop + 1
            for j in range(lo, loc - lag + 1):
                if j >= 0 and gate[j]:
                    dj = tgt[j]
                    # a denoised target beyond any plausible drift is motion or a fault
                    if np.isfinite(dj) and abs(dj) < drift_max:
                        e = _drls_step(w, U, Hc[j], dj, lam, gain_limit, normalised)
                        if np.isfinite(e):
                            resid[0] += e * e
                            resid[1] += 1.0
        y = 0.0
        for m in range(L):
            y += w[m] * Hc[loc, m]
        pred[i] = y


@njit(cache=True)
def _stationary_kernel(g, an, ring_g, ring_a, sums, ist, std_g, max_g, std_a, out):
    """Rolling rest detector over the last m = len(ring_a) samples (causal).

    g (n, 3) gyro, an (n,) |accel| (NaN = not available: the last value is held).
    sums = [sum g (3), sum g^2 (3), sum a, sum a^2]; ist = [pos, count, pushes, acc_seen].
    out[k] = every axis std < std_g and |mean| < max_g (and, once an accelerometer has been
    seen, std |a| < std_a), over a full window. Sums are recomputed exactly from the ring
    every m pushes to bound rounding drift.
    """
    m = ring_a.shape[0]
    for k in range(g.shape[0]):
        pos = ist[0]
        a = an[k]
        if np.isfinite(a):
            ist[3] = 1
        else:
            a = ring_a[(pos - 1) % m] if ist[1] > 0 else 0.0
        if ist[1] == m:
            for j in range(3):
                old = ring_g[pos, j]
                sums[j] -= old
                sums[3 + j] -= old * old
            olda = ring_a[pos]
            sums[6] -= olda
            sums[7] -= olda * olda
        for j in range(3):
            v = g[k, j]
            ring_g[pos, j] = v
            sums[j] += v
            sums[3 + j] += v * v
        ring_a[pos] = a
        sums[6] += a
        sums[7] += a * a
        ist[0] = (pos + 1) % m
        if ist[1] < m:
            ist[1] += 1
        ist[2] += 1
        if ist[2] % m == 0:  # exact refresh
            for j in range(8):
                sums[j] = 0.0
            for i in range(ist[1]):
                for j in range(3):
                    v = ring_g[i, j]
                    sums[j] += v
                    sums[3 + j] += v * v
                sums[6] += ring_a[i]
                sums[7] += ring_a[i] * ring_a[i]
        ok = ist[1] == m
        if ok:
            for j in range(3):
                mean = sums[j] / m
                var = sums[3 + j] / m - mean * mean
                if var < 0.0:
                    var = 0.0
                if not (np.sqrt(var) < std_g and abs(mean) < max_g):
                    ok = False
            if ok and ist[3] == 1:
                ma = sums[6] / m
                va = sums[7] / m - ma * ma
                if va < 0.0:
                    va = 0.0
                ok = np.sqrt(va) < std_a
        out[k] = ok


@njit(cache=True)
def _frozen_kernel(g, ok, last, ist, lim, out):
    """out[k] = sample k repeats the previous accepted gyro triad bit for bit, from the
    lim-th repetition on. last (3,) previous triad; ist = [run, have_last]."""
    for k in range(g.shape[0]):
        if not ok[k]:
            continue
        same = ist[1] == 1
        if same:
            for j in range(3):
                if g[k, j] != last[j]:
                    same = False
                    break
        if same:
            ist[0] += 1
        else:
            ist[0] = 0
            for j in range(3):
                last[j] = g[k, j]
            ist[1] = 1
        out[k] = ist[0] >= lim


@njit(cache=True)
def _temperature_features(t, T, tau, state):
    """Causal smoothed temperature and its rate (degC/min).

    state = [have, T_filtered, rate_filtered, t_prev, T_last_valid].
    A non-finite T holds the last valid value.
    """
    n = t.shape[0]
    temp = np.empty(n)
    rate = np.empty(n)
    for k in range(n):
        Tk = T[k]
        if not np.isfinite(Tk):
            Tk = state[4]
        else:
            state[4] = Tk
        if state[0] == 0.0:
            if np.isfinite(Tk):
                state[0] = 1.0
                state[1] = Tk
                state[2] = 0.0
            state[3] = t[k]
        else:
            dt = t[k] - state[3]
            state[3] = t[k]
            if dt > 0.0 and np.isfinite(Tk):
                a = 1.0 - np.exp(-dt / tau)
                tf_new = state[1] + a * (Tk - state[1])
                r = (tf_new - state[1]) / dt * 60.0
                state[1] = tf_new
                state[2] += a * (r - state[2])
        temp[k] = state[1] if state[0] != 0.0 else np.nan
        rate[k] = state[2]
    return temp, rate


class Compensator:
    """Online FOG drift identification and compensation (seed paper method, eqs. 1, 4-5, 15).

    Parameters
    ----------
    config : CompensatorConfig
        Settings; ``CompensatorConfig()`` gives the defaults.

    Attributes
    ----------
    net : WaveletNetwork shared by all axes (fixed a, b).
    w : (3, L') output weights per axis (rows of axes not compensated stay 0).
    U : (3, L') DRLS gains per axis.
    """

    def __init__(self, config: CompensatorConfig | None = None):
        self.config = config if config is not None else CompensatorConfig()
        self._build()

    # ------------------------------------------------------------------ set-up and state
    def _build(self) -> None:
        c = self.config
        lo, hi = [], []
        for name in c.inputs:
            if name == 'time':
                lo.append(0.0), hi.append(c.time_horizon_s)
            elif name == 'temperature':
                lo.append(c.temperature_min_degC), hi.append(c.temperature_max_degC)
            elif name == 'temperature_rate':
                r = c.temperature_rate_max_degC_per_min
                lo.append(-r), hi.append(r)
            else:  # rate, deg/h
                lo.append(-c.rate_max_dph), hi.append(c.rate_max_dph)
        self.net = WaveletNetwork(lo, hi, c.hidden_neurons, c.activation, c.layout,
                                  c.bias_unit)
        self.denoiser = StreamingDenoiser(c.window_size, c.window_hop, c.window_lag, 3,
                                          c.wavelet, c.decomposition_level, c.threshold_mode)
        self.erosion = support_radius(c.wavelet, c.decomposition_level)
        self.axis_idx = np.array([_AXIS_INDEX[a] for a in c.axes], dtype=np.int64)
        self._per_axis_features = 'rate' in c.inputs
        self.reset()

    def reset(self) -> None:
        """Forget everything learned and seen (weights, gains, buffers, statistics)."""
        c = self.config
        L = self.net.n_units
        self.w = np.zeros((3, L))
        self.U = np.full((3, L), c.initial_gain)
        self.denoiser.reset()
        W = c.window_size
        self._hist_H = np.zeros((3 if self._per_axis_features else 1, 0, L))
        self._hist_gate = np.zeros(0, dtype=bool)
        self._hist_cap = W
        self._t0 = None
        self._t_last = -np.inf
        self._temp_state = np.zeros(5)
        self._temp_state[4] = np.nan
        self._resid = np.zeros((3, 3))
        self._resid_ema = np.full(3, np.nan)
        self._drift_last = np.zeros(3)
        self.samples_seen = 0
        self.samples_trained = 0
        self.rejected: dict[str, int] = {}
        self.gaps = 0
        self._rate_ema = np.nan
        self._last_train_index = -1
        self._degraded = False
        self._frozen_last = np.zeros(3)
        self._frozen_ist = np.zeros(2, dtype=np.int64)
        self._init_detector(c.stationary_window)

    def set_runtime(self, **changes) -> None:
        """Change runtime-tunable parameters; they apply from the next sample."""
        bad = [k for k in changes if k not in RUNTIME_PARAMETERS]
        if bad:
            raise ConfigError(f'not runtime-tunable (structural): {", ".join(sorted(bad))}; '
                              'build a new Compensator to change them')
        self.config = self.config.replace(**changes)

    # ------------------------------------------------------------------ features and gates
    def _features(self, t, gyro, temperature):
        c = self.config
        cols = []
        temp = rate = None
        if 'temperature' in c.inputs or 'temperature_rate' in c.inputs:
            T = np.full(t.shape[0], np.nan) if temperature is None else temperature
            temp, rate = _temperature_features(t, np.ascontiguousarray(T, dtype=np.float64),
                                               c.temperature_rate_tau_s, self._temp_state)
            mid = 0.5 * (c.temperature_min_degC + c.temperature_max_degC)
            temp = np.where(np.isfinite(temp), temp, mid)
        feats = []
        for name in c.inputs:
            if name == 'time':
                cols.append(t - self._t0)
            elif name == 'temperature':
                cols.append(temp)
            elif name == 'temperature_rate':
                cols.append(rate)
            else:
                cols.append(None)  # per axis
        if not self._per_axis_features:
            feats.append(np.column_stack(cols))
        else:
            for ax in range(3):
                feats.append(np.column_stack(
                    [col if col is not None else gyro[:, ax] * DPH_PER_RADPS for col in cols]))
        return feats

    def _stationary(self, gyro, accel):
        """Own rest detector (see :func:`_stationary_kernel`); always keeps its window
        current so that a change of ``training_mode`` finds it ready."""
        c = self.config
        m = c.stationary_window
        if self._ring_a.shape[0] != m:
            self._init_detector(m)
        an = (np.full(gyro.shape[0], np.nan) if accel is None
              else np.sqrt(np.einsum('ij,ij->i', accel, accel)))
        out = np.empty(gyro.shape[0], dtype=np.bool_)
        _stationary_kernel(np.ascontiguousarray(gyro), an, self._ring_g, self._ring_a,
                           self._det_sums, self._det_ist, c.stationary_gyro_std_radps,
                           c.stationary_gyro_max_radps, c.stationary_accel_std_mps2, out)
        return out

    def _init_detector(self, m: int) -> None:
        self._ring_g = np.zeros((m, 3))
        self._ring_a = np.zeros(m)
        self._det_sums = np.zeros(8)
        self._det_ist = np.zeros(4, dtype=np.int64)

    # ------------------------------------------------------------------ main entry
    def process(self, t_s, gyro_radps, *, accel_mps2=None, temperature_degC=None,
                orientation_xyzw=None, reference_radps=None, stationary=None
                ) -> CompensationResult:
        """Compensate N samples (N >= 1) in stamp order; see the module docstring.

        Parameters are arrays of N samples: ``t_s`` (N,) s, ``gyro_radps`` (N, 3) rad/s,
        ``accel_mps2`` (N, 3), ``temperature_degC`` (N,) (NaN = not available),
        ``orientation_xyzw`` (N, 4) sensor->ENU, ``reference_radps`` (N, 3) true rate from
        the INS stack (NaN rows = not fresh), ``stationary`` (N,) external zero-velocity flag.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        n_in = t.shape[0]
        gyro = np.asarray(gyro_radps, dtype=np.float64).reshape(n_in, 3)
        accel = None if accel_mps2 is None else np.asarray(accel_mps2, float).reshape(n_in, 3)
        temp = (None if temperature_degC is None
                else np.asarray(temperature_degC, float).reshape(n_in))
        quat = (None if orientation_xyzw is None
                else np.asarray(orientation_xyzw, float).reshape(n_in, 4))
        ref = (None if reference_radps is None
               else np.asarray(reference_radps, float).reshape(n_in, 3))
        stat_ext = None if stationary is None else np.asarray(stationary, bool).reshape(n_in)

        # ---- validity: finite, in range, not frozen, strictly increasing stamps
        c = self.config
        finite = np.isfinite(t) & np.all(np.isfinite(gyro), axis=1)
        if accel is not None:
            finite &= np.all(np.isfinite(accel), axis=1)
        # NaN compares False (counted as non-finite below, not as out of range)
        in_range = np.all(np.abs(gyro) < c.max_rate_radps, axis=1)  # saturation too
        if accel is not None:
            in_range &= np.all(np.abs(accel) < c.max_accel_mps2, axis=1)
        in_range |= ~finite  # counted once, as non-finite
        frozen = self._frozen(gyro, finite & in_range)
        valid = finite & in_range & ~frozen
        prev = self._t_last
        tv = np.where(valid, t, -np.inf)
        run_max = np.maximum.accumulate(np.concatenate([[prev], tv]))[:-1]
        increasing = tv > run_max
        order_bad = valid & ~increasing
        valid &= increasing
        for reason, mask in (('non_finite', ~finite), ('out_of_range', ~in_range),
                             ('frozen', frozen), ('non_increasing_stamp', order_bad)):
            cnt = int(np.count_nonzero(mask))
            if cnt:
                self.rejected[reason] = self.rejected.get(reason, 0) + cnt

        drift_out = np.empty((n_in, 3))
        train_out = np.zeros(n_in, dtype=bool)
        sel = np.flatnonzero(valid)
        n = sel.size
        if n:
            tt = t[sel]
            g = gyro[sel]
            if self._t0 is None:
                self._t0 = tt[0]
            # input rate and gaps
            dts = np.diff(np.concatenate([[self._t_last], tt])) if np.isfinite(
                self._t_last) else np.diff(tt)
            if dts.size:
                med = float(np.median(dts)) if dts.size > 2 else float(dts.mean())
                if not np.isfinite(self._rate_ema):
                    self._rate_ema = med
                if med > 0:
                    self.gaps += int(np.count_nonzero(dts > 5.0 * self._rate_ema))
                    self._rate_ema += min(1.0, dts.size / 200.0) * (med - self._rate_ema)
            self._t_last = tt[-1]

            # ---- training gate per sample (raw) and the known part of the source
            mode = c.training_mode
            acc_sel = None if accel is None else accel[sel]
            need_stat = mode in ('auto', 'stationary')
            own = self._stationary(g, acc_sel)  # always run: keeps its window current
            if need_stat:
                stat = stat_ext[sel] if stat_ext is not None else own
            else:
                stat = np.zeros(n, dtype=bool)
            ref_ok = (np.zeros(n, dtype=bool) if ref is None
                      else np.all(np.isfinite(ref[sel]), axis=1))
            if mode == 'always':
                gate = np.ones(n, dtype=bool)
            elif mode == 'never':
                gate = np.zeros(n, dtype=bool)
            elif mode == 'stationary':
                gate = stat
            elif mode == 'reference':
                gate = ref_ok
            else:
                gate = ref_ok | stat
            known = np.zeros((n, 3))
            if np.isfinite(c.latitude_deg) and quat is not None:
                er = earth_rate_sensor(quat[sel], c.latitude_deg)
                known = np.where(np.isfinite(er), er, 0.0)
            if ref is not None and mode in ('auto', 'reference'):
                known = np.where(ref_ok[:, None], ref[sel], known)
            source = g - known
            train_out[sel] = gate

            # ---- features and wavelons for the chunk
            feats = self._features(tt, g, temp[sel] if temp is not None else None)
            Hs = [self.net.hidden_output(f) for f in feats]

            # ---- denoiser: targets that become ready in this chunk
            g0 = self.denoiser.n_seen
            ends_g, idx, val = self.denoiser.push(source)
            cap = self._hist_cap
            n_hist = self._hist_gate.shape[0]
            base = g0 - n_hist
            gate_cat = np.concatenate([self._hist_gate, gate])
            # erosion: train at j only if the raw gate holds on [j - E, j + E]
            E = self.erosion
            if mode == 'always':
                ge = gate_cat.copy()
            else:
                cs = np.concatenate([[0], np.cumsum(~gate_cat)])
                jj = np.arange(gate_cat.shape[0])
                lo = np.maximum(jj - E, 0)
                hi = np.minimum(jj + E + 1, gate_cat.shape[0])
                ge = gate_cat & ((cs[hi] - cs[lo]) == 0) & (jj - E >= 0) & (
                    jj + E < gate_cat.shape[0])
            tgt = np.full((gate_cat.shape[0], 3), np.nan)
            if idx.size:
                flat = idx.reshape(-1) - base
                ok = (flat >= 0) & (flat < tgt.shape[0])
                tgt[flat[ok]] = val.reshape(-1, 3)[ok]
            ends = np.zeros(n, dtype=bool)
            if ends_g.size:
                ends[ends_g - g0] = True
            lag, hop = c.window_lag, c.window_hop
            lam = c.forgetting_factor
            drift = np.zeros((n, 3))
            Hcat_shared = None
            for ax in self.axis_idx:
                hrow = 0 if not self._per_axis_features else ax
                if Hcat_shared is None or self._per_axis_features:
                    Hcat = np.ascontiguousarray(
                        np.concatenate([self._hist_H[hrow], Hs[hrow]], axis=0))
                    Hcat_shared = Hcat
                else:
                    Hcat = Hcat_shared
                pred = np.empty(n)
                before = self._resid[ax, 1]
                _run_axis(Hcat, n_hist, np.ascontiguousarray(tgt[:, ax]), ge, ends, lag, hop,
                          self.w[ax], self.U[ax], lam, c.gain_limit, c.drls_normalised,
                          c.drift_max_radps, pred, self._resid[ax])
                trained = int(self._resid[ax, 1] - before)
                if not (np.all(np.isfinite(self.w[ax])) and np.all(np.isfinite(pred))):
                    # cannot happen with finite inputs and bounded gains; never emit NaN
                    self._degraded = True
                    self.w[ax] = 0.0
                    self.U[ax] = c.initial_gain
                    pred = np.zeros(n)
                drift[:, ax] = pred
                if ax == self.axis_idx[0]:
                    self.samples_trained += trained
                    if trained and ends_g.size:
                        # last hop end of this chunk at which some gated target was used
                        usable = ge & (np.abs(tgt[:, ax]) < c.drift_max_radps)
                        for k_end in ends_g[::-1]:
                            j_hi = k_end - lag - base
                            j_lo = max(j_hi - hop + 1, 0)
                            if usable[j_lo:j_hi + 1].any():
                                self._last_train_index = int(k_end)
                                break
            # ---- history carried to the next chunk
            Hh = np.stack([np.concatenate([self._hist_H[r], Hs[r]], axis=0)[-cap:]
                           for r in range(len(Hs))])
            self._hist_H = Hh
            self._hist_gate = gate_cat[-cap:]
            self.samples_seen += n
            drift_out[sel] = drift
            self._drift_last = drift[-1]
        # invalid rows: hold the last drift (finite), flagged invalid
        inval = np.flatnonzero(~valid)
        if inval.size:
            # value of the last valid sample before each invalid one (or the previous chunk's)
            pos = np.searchsorted(sel, inval) - 1
            held = np.where(pos[:, None] >= 0, drift_out[sel[np.maximum(pos, 0)]]
                            if n else 0.0, self._drift_prev_chunk())
            drift_out[inval] = held
        corrected = np.where(valid[:, None], gyro - drift_out, np.nan)
        corrected = np.where(np.isfinite(corrected), corrected, 0.0)
        return CompensationResult(drift_out, corrected, valid, train_out, self.drift_std_radps)

    def _frozen(self, gyro, ok):
        """Samples that repeat the previous gyro triad bit for bit, from the
        ``frozen_samples``-th repetition on (a stuck sensor or a stale driver buffer)."""
        lim = self.config.frozen_samples
        out = np.zeros(gyro.shape[0], dtype=np.bool_)
        if lim > 0 and gyro.shape[0]:
            _frozen_kernel(np.ascontiguousarray(gyro), ok, self._frozen_last, self._frozen_ist,
                           lim, out)
        return out

    def _drift_prev_chunk(self):
        return self._drift_last

    # ------------------------------------------------------------------ reporting
    @property
    def training_residual_radps(self) -> np.ndarray:
        """RMS of the DRLS a-priori errors (target - prediction) so far, per axis, rad/s."""
        r = self._resid
        return np.array([math.sqrt(r[i, 0] / r[i, 1]) if r[i, 1] > 0 else math.nan
                         for i in range(3)])

    @property
    def drift_std_radps(self) -> np.ndarray:
        """1-sigma uncertainty of the drift estimate per axis (training residual RMS; a
        large default before any training), rad/s."""
        r = self._resid
        return np.array([math.sqrt(r[i, 0] / r[i, 1]) if r[i, 1] > 0 else 1.0e-3
                         for i in range(3)])

    @property
    def state(self) -> str:
        if self._degraded:
            return 'degraded'
        if self.samples_trained == 0:
            return 'warming_up'
        rate = self._rate_ema if np.isfinite(self._rate_ema) and self._rate_ema > 0 else 0.01
        recent = self.samples_seen - 1 - self._last_train_index
        window = self.config.window_hop + max(1, int(1.0 / rate))
        return 'training' if recent <= window else 'predicting'

    @property
    def stats(self) -> dict:
        return {
            'state': self.state,
            'samples_seen': int(self.samples_seen),
            'samples_trained': int(self.samples_trained),
            'rejected': dict(self.rejected),
            'gaps': int(self.gaps),
            'training_residual_radps': self.training_residual_radps.tolist(),
            'input_rate_hz': (float(1.0 / self._rate_ema)
                              if np.isfinite(self._rate_ema) and self._rate_ema > 0 else 0.0),
        }

    # ------------------------------------------------------------------ persistence
    def save_state(self, path) -> None:
        """Write the learned state atomically (temp file in the same directory + rename)."""
        path = os.fspath(path)
        d = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix='.fogdc-state-', suffix='.npz', dir=d)
        try:
            with os.fdopen(fd, 'wb') as fh:
                np.savez(fh, version=np.int64(STATE_VERSION),
                         config=np.array(repr(sorted(self.config.structural_key().items()))),
                         w=self.w, U=self.U, resid=self._resid,
                         samples_trained=np.int64(self.samples_trained))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def load_state(self, path) -> None:
        """Load weights and gains saved by :meth:`save_state`.

        Raises StateFileError (state untouched) for a missing, corrupt or incompatible file.
        """
        try:
            with open(os.fspath(path), 'rb') as fh, np.load(fh, allow_pickle=False) as z:
                version = int(z['version'])
                cfg = str(z['config'])
                w, U, resid = z['w'], z['U'], z['resid']
                trained = int(z['samples_trained'])
        except FileNotFoundError as err:
            raise StateFileError(f'state file not found: {path}') from err
        except Exception as err:  # zipfile/ValueError/KeyError/OSError: corrupt or foreign
            raise StateFileError(f'state file {path} is corrupt or not a compensator state: '
                                 f'{err}') from err
        if version != STATE_VERSION:
            raise StateFileError(f'state file {path} has version {version}, '
                                 f'expected {STATE_VERSION}')
        if cfg != repr(sorted(self.config.structural_key().items())):
            raise StateFileError(f'state file {path} was saved with other structural '
                                 'parameters (network/denoiser settings differ)')
        if w.shape != self.w.shape or U.shape != self.U.shape or not (
                np.all(np.isfinite(w)) and np.all(np.isfinite(U)) and np.all(U > 0)):
            raise StateFileError(f'state file {path} holds invalid weights or gains')
        self.w, self.U = w.astype(np.float64).copy(), U.astype(np.float64).copy()
        self._resid = resid.astype(np.float64).copy()
        self.samples_trained = trained
