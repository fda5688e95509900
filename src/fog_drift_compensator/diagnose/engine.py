"""Compare -> locate -> name: the mismatch diagnosis of one real/simulated pair.

Per axis:

1. Compare. Deterministic residual ``e = real - ref`` on the common time base, averaged
   over short blocks (a linear model survives block averaging exactly); ADEV with
   confidence intervals of the real and simulated errors, PSD lines, changepoints and the
   correlation of the residual with every auxiliary channel.
2. Name the deterministic part. Forward selection over the PHYSICS.md candidates: every
   candidate is fitted jointly with the terms already chosen by feasible GLS with an AR(p)
   noise model fitted on the residual (prewhitening; GMWMX idea, Cucci et al. 2023), scored
   by its held-out predictive log-likelihood gain (2-fold cross-validation over interleaved
   blocks: fit on even blocks, score one-step prediction errors on odd ones, and back) and
   tested by a Wald test under the coloured-noise model. A term is accepted only if both
   clear their thresholds. Two candidates whose whitened designs are collinear (Earth rate
   from one orientation vs a constant bias) are reported as *not identifiable*.
3. Lines. The residual periodogram after the deterministic fit: a line far above its
   local background, validated by predicting the held-out blocks, is a ``sinusoidal`` term.
4. Name the stochastic part. The Allan variance difference real - sim is fitted by
   CI-weighted least squares with the additive terms of IEEE Std 952 Annex C (quantization,
   ARW, bias instability, RRW) and a Gauss-Markov term; forward selection, validated on
   the two halves of the recording (fit one half, score the other).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from fog_drift_compensator.analysis.psd import welch_psd
from fog_drift_compensator.diagnose import spectral, stats
from fog_drift_compensator.diagnose.candidates import (
    Candidate,
    deterministic_candidates,
    sim_params,
    stochastic_candidates,
    stochastic_shape,
)
from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.diagnose.threads import single_blas_thread
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES
from fog_drift_compensator.physics import get_effect

#: Candidates without a channel of their own (generic slow shapes), kept out of the data the
#: noise model is fitted on.
SLOW_GENERIC = ('constant_bias', 'rate_ramp', 'warmup_transient')


@dataclass
class DiagnoseOptions:
    """Thresholds of the selection (defaults calibrated on the null pairs of the suite)."""

    n_blocks: int = 20000  # target number of averaging blocks
    n_chunks: int = 10  # interleaved held-out blocks (even: fold A, odd: fold B)
    p_max: float = 1e-6  # Wald p-value under the AR noise model
    gain_min: float = 15.0  # held-out log-likelihood gain (nats)
    max_terms: int = 5  # deterministic terms per axis
    r2_confounded: float = 0.95  # whitened designs collinear beyond this: not identifiable
    line_ratio: float = 30.0  # periodogram peak / local background
    line_z_min: float = 5.0  # held-out z of a line
    stoch_gain_min: float = 20.0  # held-out chi2/2 gain of a stochastic term
    stoch_max_terms: int = 3
    # practical size (issue 11): a significant finding smaller than these goes to the
    # ``negligible`` list and does not flip the verdict
    min_relative_noise: float = 0.05  # ADEV change over the sim's, at the worst tau
    min_relative_det: float = 0.02  # term RMS / block-residual RMS
    min_relative_line: float = 0.01  # line RMS / full-rate residual RMS
    slow_in_noise_fit: bool = True  # generic slow shapes in the noise model's largest model


@dataclass
class _Term:
    cand: Candidate
    theta: dict
    xb: np.ndarray  # block design (nb, k)
    mask: np.ndarray  # kept columns of the full design
    gain: float = 0.0
    wald: float = 0.0
    p_value: float = 1.0
    k: int = 0  # index of theta in the candidate grid (cache key)


@dataclass
class AxisDiagnosis:
    axis: str
    findings: list[dict] = field(default_factory=list)
    not_identifiable: list[dict] = field(default_factory=list)
    compare: dict = field(default_factory=dict)
    plots: dict = field(default_factory=dict)  # arrays for the report


def _ls_sse(x: np.ndarray, y: np.ndarray) -> float:
    """Residual sum of squares of the least-squares fit of ``y`` on ``x``: normal equations
    by Cholesky (columns scaled to unit norm), lstsq when they are ill-conditioned."""
    norm = np.sqrt(np.einsum('ij,ij->j', x, x))
    if np.all(norm > 0):
        xs = x / norm
        g = xs.T @ xs
        b = xs.T @ y
        try:
            if np.linalg.cond(g) < 1e8:
                c = linalg.cho_solve(linalg.cho_factor(g), b)
                return max(float(y @ y - b @ c), 0.0)
        except linalg.LinAlgError:
            pass
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    r = y - x @ beta
    return float(r @ r)


def _segments(nb: int, n_chunks: int) -> tuple[list, list]:
    edges = np.linspace(0, nb, n_chunks + 1).astype(int)
    segs = [(int(edges[k]), int(edges[k + 1])) for k in range(n_chunks)]
    return segs[0::2], segs[1::2]


def _rows(segs) -> np.ndarray:
    return np.concatenate([np.arange(lo, hi) for lo, hi in segs])


def _relative(segs) -> list[tuple[int, int]]:
    out, pos = [], 0
    for lo, hi in segs:
        out.append((pos, pos + hi - lo))
        pos += hi - lo
    return out


class _Folds:
    """The two interleaved folds at block resolution."""

    def __init__(self, nb: int, n_chunks: int):
        a, b = _segments(nb, n_chunks)
        self.folds = [(a, b), (b, a)]
        self.rows = {id(s): _rows(s) for s in (a, b)}
        self.rel = {id(s): _relative(s) for s in (a, b)}

    def split(self, arr, segs):
        return arr[self.rows[id(segs)]]


def _fit_fixed(y, x, ar, segs_rel):
    """Prewhitened LS with a fixed AR model; returns beta and whitened SSE."""
    if x.shape[1] == 0:
        yw = stats.whiten(y, ar, segs_rel)
        return np.zeros(0), float(yw @ yw)
    yw = stats.whiten(y, ar, segs_rel)
    xw = stats.whiten(x, ar, segs_rel)
    beta = np.linalg.lstsq(xw, yw, rcond=None)[0]
    r = yw - xw @ beta
    return beta, float(r @ r)


def _test_sse(y, x, beta, ar, test_rows):
    """Prequential held-out score: the one-step prediction errors of the noise model over
    the whole record (residual of the train-fitted terms), summed over the test rows only.

    Whitening the whole record (rather than each held-out block alone) keeps the noise
    model's knowledge of the current level at every block start; restarting the filter at
    each block would penalise long-memory noise models and favour slow deterministic terms.
    """
    r = y - (x @ beta if x.shape[1] else 0.0)
    e = stats.whiten_full(r, ar)
    sel = test_rows[test_rows >= max(ar.order, 1) + 1]
    return float(e[sel] @ e[sel]), int(sel.shape[0])


class _AxisSelector:
    def __init__(self, pair: DiagnosisPair, axis: str, opts: DiagnoseOptions):
        self.pair, self.axis, self.opts = pair, axis, opts
        self.i = AXES.index(axis)
        n = len(pair)
        self.m = max(1, n // opts.n_blocks)
        self.e_full = pair.real_dph[:, self.i] - pair.ref_dph[:, self.i]
        self.y = stats.block_mean(self.e_full, self.m)
        self.tb = stats.block_mean(pair.t_s, self.m)
        self.nb = self.y.shape[0]
        if self.nb < 4 * opts.n_chunks:
            raise ConfigError('recording too short for held-out validation')
        self.folds = _Folds(self.nb, opts.n_chunks)
        self.cands = deterministic_candidates(pair, axis)
        self._cache: dict = {}
        self._wc: dict = {}
        self.exclude: set[str] = set()  # candidate keys rejected as implausible

    def design(self, cand: Candidate, k: int):
        key = (cand.key, k)
        if key not in self._cache:
            xf = np.asarray(cand.columns(cand.grid[k]), dtype=np.float64)
            xb = stats.block_mean(xf, self.m)
            scale = np.sqrt(np.mean(xb * xb, axis=0))
            ref = max(float(scale.max()), 1e-300)
            mask = scale > 1e-9 * ref if ref > 1e-250 else np.zeros(scale.shape, bool)
            self._cache[key] = (xb[:, mask], mask)
        return self._cache[key]

    # ------------------------------------------------------------------ selection

    def noise_model(self, extra: list[np.ndarray] | None = None) -> stats.ArModel:
        """The noise model, fitted on the residual of the *largest* model.

        Every candidate (each at its best nonlinear parameter by least squares), the slow
        generic shapes (bias, ramp, warm-up) included, is fitted jointly, and the AR /
        long-memory noise model is fitted to what none of them explains (feasible GLS,
        GMWMX-style). Fitted on the residual of the smallest model instead, the noise model
        would absorb the missing slow effects themselves (a warm-up or a temperature trend
        left in its data becomes a random walk ten thousand times the true one, under which
        the warm-up itself no longer improves a one-step prediction) and hide them. A slow
        shape that merely soaks up long-memory noise here is still caught in the selection:
        bias, ramp and warm-up are also scored under the noise model of their own residual
        and keep the worse score. ``DiagnoseOptions.slow_in_noise_fit = False`` leaves the
        slow shapes out of this fit (the conservative round 0 of earlier versions).
        """
        ones = np.ones((self.nb, 1))
        if getattr(self, '_big_cols', None) is None:
            # each candidate at its least-squares grid point (against y: the same in every
            # round, so computed once)
            cols = []
            for cand in self.cands:
                if cand.effect in SLOW_GENERIC and not self.opts.slow_in_noise_fit:
                    continue
                best = None
                for k in range(len(cand.grid)):
                    xc, _ = self.design(cand, k)
                    if xc.shape[1] == 0:
                        continue
                    sse = _ls_sse(xc, self.y)
                    if best is None or sse < best[0]:
                        best = (sse, xc)
                if best is not None and stats.r2_on(best[1], ones) < 0.95:
                    cols.append(best[1])
            self._big_cols = cols
        # the mean is always taken out: left in, an offset would hide in the noise model
        x_big = np.hstack([ones] + self._big_cols + list(extra or []))
        return stats.gls(self.y, x_big, iterations=2).ar

    def base_models(self, x0, noise=None):
        noise = self.noise if noise is None else noise
        out = []
        for train, test in self.folds.folds:
            ytr, xtr = self.folds.split(self.y, train), self.folds.split(x0, train)
            beta, _ = _fit_fixed(ytr, xtr, noise, self.folds.rel[id(train)])
            sse0, nt = _test_sse(self.y, x0, beta, noise, self.folds.rows[id(test)])
            out.append((noise, sse0, nt))
        full = stats.gls(self.y, x0, ar=noise)
        return out, full

    def score(self, x0, xc, base, full_ar, own_ar=False):
        """Held-out gain (nats), Wald statistic and p-value of ``xc`` given ``x0``.

        ``own_ar=False``: both models scored with the base noise model (fitted on the
        residual without the candidate). ``own_ar=True``: the noise model is re-fitted on
        the residual *with* the candidate and both models are scored with it. The caller
        keeps the smaller gain: a difference of noise models is never credited to the
        candidate, and a slow candidate that merely soaks up long-memory noise fails the
        base-model score.
        """
        gain = 0.0
        x = np.hstack([x0, xc])
        for (train, test), (ar, sse0, nt) in zip(self.folds.folds, base, strict=False):
            ytr, xtr = self.folds.split(self.y, train), self.folds.split(x, train)
            rel_tr = self.folds.rel[id(train)]
            rows = self.folds.rows[id(test)]
            if own_ar:
                fit = stats.gls(ytr, xtr, iterations=2, segments=rel_tr)
                beta, ar_c = fit.beta, fit.ar
                b0, _ = _fit_fixed(ytr, self.folds.split(x0, train), ar_c, rel_tr)
                sse0, nt = _test_sse(self.y, x0, b0, ar_c, rows)
            else:
                beta, _ = _fit_fixed(ytr, xtr, ar, rel_tr)
                ar_c = ar
            sse1, _ = _test_sse(self.y, x, beta, ar_c, rows)
            gain += 0.5 * nt * np.log(max(sse0, 1e-300) / max(sse1, 1e-300))
        if own_ar:
            fit = stats.gls(self.y, x, iterations=2)
        else:
            fit = stats.gls(self.y, x, ar=full_ar)
        idx = np.arange(x0.shape[1], x.shape[1])
        wald, p = stats.wald_test(fit, idx)
        return float(gain), wald, p, fit

    # ---- fast path: the fixed noise model, whitened designs cached per candidate and fold
    # (whitening is linear and column-wise, so a joint design is the hstack of its parts)

    def _w(self, key, xb):
        if key not in self._wc:
            noise = self.noise
            full = stats.whiten_full(xb, noise)
            trains = [stats.whiten(self.folds.split(xb, tr), noise, self.folds.rel[id(tr)])
                      for tr, _ in self.folds.folds]
            self._wc[key] = (full, trains)
        return self._wc[key]

    def _wx(self, terms):
        if not terms:
            z = np.zeros((self.nb, 0))
            return z, [z[: len(self._w('y', self.y)[1][f])] for f in range(2)]
        parts = [self._w((t.cand.key, t.k), t.xb) for t in terms]
        return (np.hstack([p[0] for p in parts]),
                [np.hstack([p[1][f] for p in parts]) for f in range(2)])

    def _fast_base(self, x0w):
        yw_full, yw_tr = self._w('y', self.y)
        out = []
        for f, (_, test) in enumerate(self.folds.folds):
            xtr = x0w[1][f]
            beta = (np.linalg.lstsq(xtr, yw_tr[f], rcond=None)[0] if xtr.shape[1]
                    else np.zeros(0))
            e = yw_full - (x0w[0] @ beta if beta.size else 0.0)
            rows = self.folds.rows[id(test)]
            rows = rows[rows >= self.noise.order + 1]
            out.append((float(e[rows] @ e[rows]), int(rows.shape[0])))
        return out

    def _fast_score(self, x0w, xcw, base):
        yw_full, yw_tr = self._w('y', self.y)
        gain = 0.0
        xf = np.hstack([x0w[0], xcw[0]])
        for f, (_, test) in enumerate(self.folds.folds):
            xtr = np.hstack([x0w[1][f], xcw[1][f]])
            beta = np.linalg.lstsq(xtr, yw_tr[f], rcond=None)[0]
            e = yw_full - xf @ beta
            rows = self.folds.rows[id(test)]
            rows = rows[rows >= self.noise.order + 1]
            sse1 = float(e[rows] @ e[rows])
            sse0, nt = base[f]
            gain += 0.5 * nt * np.log(max(sse0, 1e-300) / max(sse1, 1e-300))
        p0 = self.noise.order
        xw, yw = xf[p0:], yw_full[p0:]
        beta = np.linalg.lstsq(xw, yw, rcond=None)[0]
        r = yw - xw @ beta
        k = xw.shape[1]
        cov = float(r @ r) / max(yw.shape[0] - k, 1) * np.linalg.pinv(xw.T @ xw)
        fit = stats.GlsFit(beta, cov, float(r @ r), int(yw.shape[0]), self.noise, None)
        wald, p = stats.wald_test(fit, np.arange(x0w[0].shape[1], k))
        return float(gain), wald, p

    def _fast_theta(self, cand, x0w):
        yw_full, _ = self._w('y', self.y)
        p0 = self.noise.order
        best = None
        for k in range(len(cand.grid)):
            xc, _ = self.design(cand, k)
            if xc.shape[1] == 0:
                continue
            xw = np.hstack([x0w[0], self._w((cand.key, k), xc)[0]])[p0:]
            sse = _ls_sse(xw, yw_full[p0:])
            if best is None or sse < best[0]:
                best = (sse, k)
        return None if best is None else best[1]

    def best_theta(self, cand, x0, full_ar):
        best = None
        for k in range(len(cand.grid)):
            xc, mask = self.design(cand, k)
            if xc.shape[1] == 0:
                continue
            _, sse = _fit_fixed(self.y, np.hstack([x0, xc]), full_ar, None)
            if best is None or sse < best[0]:
                best = (sse, k)
        return None if best is None else best[1]

    def run(self, max_rounds: int = 3) -> tuple[list[_Term], list[_Term], list[dict]]:
        """Selection alternated with the noise model (GMWMX-style, Cucci et al. 2023).

        Round 0 fits the noise model on the residual of the largest model (every candidate,
        the slow generic shapes included: :meth:`noise_model`). Each later round
        re-fits the noise model on the residual of the terms chosen so far (selected and
        not-identifiable leaders, e.g. a warm-up) together with the other candidates, and
        selects again, until the chosen set is stable: a large warm-up left in the noise
        model's data would make it a random walk that absorbs a temperature term too (two
        overlapping effects reported as one, or as consistent). A null pair selects nothing
        in round 0 and is therefore unchanged.
        """
        self.noise = self.noise_model()
        self._wc = {}
        out = self._select()
        for _ in range(max_rounds - 1):
            chosen = out[0] + out[1]
            if not chosen:
                break
            self.noise = self.noise_model([t.xb for t in chosen])
            self._wc = {}
            new = self._select()
            same = ({t.cand.key for t in new[0] + new[1]}
                    == {t.cand.key for t in chosen})
            out = new
            if same:
                break
        self.rounds_noise = self.noise.describe()
        return out

    def _select(self) -> tuple[list[_Term], list[_Term], list[dict]]:
        opts = self.opts
        selected: list[_Term] = []
        nuisance: list[_Term] = []
        not_ident: list[dict] = []
        done: set[str] = set(self.exclude)
        for _ in range(opts.max_terms + 3):
            if len(selected) >= opts.max_terms:
                break
            x0 = self._x(selected + nuisance)
            x0w = self._wx(selected + nuisance)
            base_fast = self._fast_base(x0w)
            full = stats.gls(self.y, x0, ar=self.noise)
            scored = []
            for cand in self.cands:
                if cand.key in done:
                    continue
                k = self._fast_theta(cand, x0w)
                if k is None:
                    continue
                xc, mask = self.design(cand, k)
                gain, wald, p = self._fast_score(x0w, self._w((cand.key, k), xc), base_fast)
                if cand.effect in SLOW_GENERIC and gain >= opts.gain_min:
                    # generic slow shapes are scored under a second noise model too, fitted
                    # on the residual of the current terms plus this one (what is left of
                    # the slow noise once the shape is taken out), and keep the worse score
                    ar2 = stats.gls(self.y, np.hstack([x0, xc]), iterations=2).ar
                    small = self.base_models(x0, ar2)
                    g2, w2, p2, _ = self.score(x0, xc, small[0], ar2)
                    if g2 < gain:
                        gain = g2
                    if p2 > p:
                        wald, p = w2, p2
                scored.append(_Term(cand, cand.grid[k], xc, mask, gain, wald, p, k))
            if not scored:
                break
            scored.sort(key=lambda s: -s.gain)
            leaders = sorted(scored[:3], key=lambda s: -s.gain)
            best = leaders[0]
            if best.gain < opts.gain_min or best.p_value > opts.p_max:
                break
            rivals = [s for s in scored if s is not best and s.gain >= opts.gain_min
                      and s.p_value <= opts.p_max]
            conf = self._confounded(best, rivals, x0, full.ar)
            if conf:
                effects = sorted({best.cand.effect, *(c.cand.effect for c in conf)})
                not_ident.append({
                    'axis': self.axis, 'effects': effects,
                    'why': (f'whitened designs collinear (R^2 >= {opts.r2_confounded}): '
                            + ', '.join(effects) + ' explain the same residual '
                            f'(held-out gain {best.gain:.1f} nats); the recording cannot '
                            'separate them (e.g. a single static orientation)'),
                    'held_out_gain_nats': best.gain,
                })
                nuisance.append(best)
                done.add(best.cand.key)
                done.update(c.cand.key for c in conf)
                continue
            selected.append(best)
            done.add(best.cand.key)
            if best.cand.effect == 'warmup_transient':
                done.update(c.key for c in self.cands if c.effect == 'warmup_transient')
        return selected, nuisance, not_ident

    def _x(self, terms):
        if not terms:
            return np.zeros((self.nb, 0))
        return np.hstack([t.xb for t in terms])

    def _confounded(self, best, rivals, x0, ar):
        if not rivals:
            return []
        xw0 = stats.whiten(x0, ar) if x0.shape[1] else None

        def part(x):
            xw = stats.whiten(x, ar)
            if xw0 is None:
                return xw
            coef = np.linalg.lstsq(xw0, xw, rcond=None)[0]
            return xw - xw0 @ coef

        pb = part(best.xb)
        out = []
        for r in rivals:
            pr = part(r.xb)
            if (stats.r2_on(pb, pr) >= self.opts.r2_confounded
                    and stats.r2_on(pr, pb) >= self.opts.r2_confounded):
                out.append(r)
        return out


# --------------------------------------------------------------------------- helpers


def _windows(tb: np.ndarray, contrib: np.ndarray, max_windows: int = 10):
    a = np.abs(contrib)
    if a.max() <= 0:
        return None
    mask = a >= 0.5 * a.max()
    # close gaps shorter than 1 % of the record
    gap = max(1, contrib.shape[0] // 100)
    idx = np.flatnonzero(mask)
    runs = []
    start = prev = idx[0]
    for k in idx[1:]:
        if k - prev > gap:
            runs.append((start, prev))
            start = k
        prev = k
    runs.append((start, prev))
    runs.sort(key=lambda r: -(r[1] - r[0]))
    runs = sorted(runs[:max_windows])
    return [[float(tb[lo]), float(tb[hi])] for lo, hi in runs]


def _fold_rms(sel: _AxisSelector, terms: list[_Term]) -> float:
    """Held-out block residual RMS (deg/h): fit on one fold, residual on the other."""
    x = sel._x(terms)
    sq, cnt = 0.0, 0
    for train, test in sel.folds.folds:
        ytr, xtr = sel.folds.split(sel.y, train), sel.folds.split(x, train)
        fit = stats.gls(ytr, xtr, iterations=1, segments=sel.folds.rel[id(train)])
        r = sel.folds.split(sel.y, test) - (sel.folds.split(x, test) @ fit.beta
                                            if x.shape[1] else 0.0)
        sq += float(r @ r)
        cnt += r.shape[0]
    return float(np.sqrt(sq / max(cnt, 1)))


def _channels(pair: DiagnosisPair, i: int) -> dict[str, np.ndarray]:
    ch: dict[str, np.ndarray] = {'time': pair.t_s}
    w = pair.motion_rate_dph
    if pair.temperature_degC is not None:
        ch['temperature'] = pair.temperature_degC
        ch['temperature_rate'] = np.gradient(pair.temperature_degC, pair.t_s)
    ch['angular_rate'] = w[:, i]
    ch['abs_angular_rate'] = np.abs(w[:, i])
    ch['angular_acceleration'] = np.gradient(w[:, i], pair.t_s)
    for j, name in enumerate(AXES):
        if j != i:
            ch[f'rate_{name}'] = w[:, j]
    if pair.accel_g is not None:
        ch['accel'] = pair.accel_g[:, i]
    if pair.mag_gauss is not None:
        ch['mag'] = pair.mag_gauss[:, i]
    return ch


def _corr(a, b):
    a = a - a.mean()
    b = b - b.mean()
    d = np.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b / d) if d > 0 else 0.0


# --------------------------------------------------------------------------- per axis


def diagnose_axis(pair: DiagnosisPair, axis: str, opts: DiagnoseOptions) -> AxisDiagnosis:
    """Diagnose one axis of ``pair`` (see the module docstring for the procedure)."""
    res = AxisDiagnosis(axis)
    sel = _AxisSelector(pair, axis, opts)
    i = sel.i
    fs = pair.rate_hz
    block_s = sel.m / fs

    # ---- compare / locate (descriptive)
    chans = _channels(pair, i)
    corr = {}
    for name, x in chans.items():
        if np.ptp(x) > 0:
            corr[name] = _corr(sel.y, stats.block_mean(x, sel.m))
    res.compare = {
        'block_s': block_s,
        'residual_mean_dph': float(sel.e_full.mean()),
        'residual_std_dph': float(sel.e_full.std()),
        'channel_correlation': dict(sorted(corr.items(), key=lambda kv: -abs(kv[1]))),
        'changepoints_s': stats.changepoints(stats.block_mean(sel.y, max(1, sel.nb // 500)),
                                             stats.block_mean(sel.tb, max(1, sel.nb // 500))),
    }

    # ---- deterministic selection
    selected, nuisance, not_ident = sel.run()
    rejected = []
    for _ in range(6):
        # a selected term whose joint fit lies outside the physical range is not that effect:
        # it is dropped from the candidates and the selection is run again without it
        bad = _implausible_terms(sel, selected + nuisance)
        if not bad:
            break
        rejected.extend(bad)
        sel.exclude.update(r['_key'] for r in bad)
        selected, nuisance, not_ident = sel.run()
    if rejected:
        res.compare['rejected'] = [{k: v for k, v in r.items() if not k.startswith('_')}
                                   for r in rejected]
    ramp = next((t for t in selected if t.cand.effect == 'rate_ramp'), None)
    if ramp is not None and pair.real_error_dph is not None and pair.sim_error_dph is not None:
        why = _ramp_or_rrw(pair.real_error_dph[:, i], pair.sim_error_dph[:, i], fs)
        if why:
            selected.remove(ramp)
            not_ident.append({'axis': axis, 'effects': ['rate_ramp', 'rate_random_walk'],
                              'why': why, 'held_out_gain_nats': ramp.gain})
    res.not_identifiable = not_ident
    all_terms = selected + nuisance
    x_all = sel._x(all_terms)
    final = stats.gls(sel.y, x_all, iterations=3)
    # interval standard errors: the larger of the model-based and the spectral sandwich
    # (a slow noise component the noise model did not detect widens them)
    se_iv = np.sqrt(np.clip(np.diag(final.cov), 0.0, None))
    if x_all.shape[1]:
        xw = stats.whiten(x_all, final.ar)
        rw = stats.whiten(sel.y, final.ar) - xw @ final.beta
        se_iv = np.maximum(se_iv, np.sqrt(np.clip(np.diag(stats.spectral_cov(xw, rw)),
                                                  0.0, None)))
    rms_none = _fold_rms(sel, nuisance)
    rms_all = _fold_rms(sel, all_terms)
    # the same terms fitted on fold A only: the model re-simulated and scored on fold B
    train_a = sel.folds.folds[0][0]
    fit_a = stats.gls(sel.folds.split(sel.y, train_a), sel.folds.split(x_all, train_a),
                      iterations=2, segments=sel.folds.rel[id(train_a)])
    res.plots['fold_b_rows'] = sel.folds.rows[id(sel.folds.folds[0][1])]
    res.plots['block_m'] = sel.m
    col = 0
    det_full = np.zeros(len(pair))
    res.plots['block_t_s'] = sel.tb
    res.plots['block_residual_dph'] = sel.y.copy()
    for term in all_terms:
        k = term.xb.shape[1]
        beta = final.beta[col: col + k]
        idx = np.arange(col, col + k)
        col += k
        xf = np.asarray(term.cand.columns(term.theta), dtype=np.float64)[:, term.mask]
        det_full += xf @ beta
        if term in nuisance:
            continue
        wald, p = stats.wald_test(final, idx)
        full_beta = np.zeros(term.mask.shape[0])
        full_beta[term.mask] = beta
        params = term.cand.params(full_beta, term.theta)
        implausible = _implausible(term.cand.effect, params)
        if implausible:
            res.compare.setdefault('rejected', []).append(
                {'effect': term.cand.effect, 'parameters': params, 'why': implausible})
            continue
        params = {k: v for k, v in params.items() if not k.startswith('_')}
        intervals = _linear_intervals(term, full_beta, se_iv[idx], params)
        beta_a = np.zeros(term.mask.shape[0])
        beta_a[term.mask] = fit_a.beta[idx]
        params_a = {k: v for k, v in term.cand.params(beta_a, term.theta).items()
                    if not k.startswith('_')}
        contrib = term.xb @ beta
        others = [t for t in all_terms if t is not term]
        rms_before = _fold_rms(sel, others)
        y_before = sel.y - (x_all @ final.beta - contrib)
        y_after = sel.y - x_all @ final.beta
        a_b = stats.oadev(y_before, 1.0 / block_s)
        a_a = stats.oadev(y_after, 1.0 / block_s)
        bands = stats.separated_bands(a_b, a_a)
        res.findings.append({
            'axis': axis,
            'effect': term.cand.effect,
            'parameters': params,
            'intervals_95': intervals,
            'parameters_not_identifiable': [],
            'where': {
                'tau_s': [bands[0][0], bands[-1][1]] if bands else None,
                'frequency_hz': None,
                'time_s': _windows(sel.tb, contrib),
                'channel': term.cand.channel,
            },
            'evidence': {
                'statistic': 'gls_wald_chi2',
                'value': wald,
                'p_value': p,
                'dof': int(k),
                'noise_model': f'{final.ar.describe()} on {block_s:.3g} s blocks',
                'held_out_loglik_gain_nats': term.gain,
            },
            'improvement': {
                'metric': 'held_out_block_residual_rms_dph',
                'before': rms_before, 'after': rms_all, 'held_out': True,
                'block_s': block_s,
            },
            'size': _det_size(pair, axis, term.cand.effect, params, contrib, y_after,
                              block_s, opts.min_relative_det),
            '_strength': term.gain,
            '_params_fold_a': params_a,
        })
        res.plots.setdefault('terms', []).append(
            (term.cand.effect, term.cand.channel, contrib))
    res.compare['held_out_block_residual_rms_dph'] = {'before': rms_none, 'after': rms_all}
    res.compare['detection_limits_det'] = _det_limits(
        sel, x_all, final, {f['effect'] for f in res.findings}, opts)
    res.compare['noise_model'] = {'description': final.ar.describe(),
                                  'ar_order': final.ar.order,
                                  'long_memory': final.ar.components,
                                  'ar_phi': final.ar.phi.tolist(),
                                  'innovation_std_dph': float(np.sqrt(final.ar.sigma2))}

    # ---- spectral lines on the full-rate residual
    r_full = sel.e_full - det_full
    lines = stats.periodogram_lines(r_full, fs, threshold=opts.line_ratio)
    res.compare['lines_hz'] = [{'frequency_hz': ln.frequency_hz, 'ratio': ln.ratio,
                                'p_value': ln.p_value} for ln in lines]
    sin_full = np.zeros(len(pair))
    motion = pair.motion_rate_dph
    for ln in lines[:3]:
        if _is_motion_line(motion, fs, ln.frequency_hz, opts.line_ratio):
            continue
        found = _fit_line(pair, r_full - sin_full, ln, opts, axis)
        if found is None:
            continue
        finding, s = found
        sin_full += s
        res.findings.append(finding)
    res.plots['det_full_dph'] = det_full + sin_full

    # ---- stochastic part
    if pair.real_error_dph is not None and pair.sim_error_dph is not None:
        _stochastic(pair, res, i, pair.real_error_dph[:, i] - det_full - sin_full,
                    pair.sim_error_dph[:, i], fs, opts)
    res.findings.sort(key=lambda f: -f['_strength'])
    return res


#: Physical range of a FOG (|value| at most), tighter than the catalog's numeric bounds: a
#: fit beyond it is another error that the candidate's regressor happens to absorb (a "-100 %
#: scale factor" is the simulated rate's own noise in the residual, errors-in-variables).
PHYSICAL_LIMITS = {
    'scale_factor': {'sf_ppm': 1e4},
    'scale_factor_asymmetry': {'asym_ppm': 1e4},
    'misalignment': {'angle_mrad': 50.0},
    'time_offset': {'offset_s': 1.0},
    'g_sensitivity': {'coef_dph_per_g': 100.0},
}


def _implausible(effect: str, params: dict) -> str | None:
    """A significant fit whose parameters the catalog (or :data:`PHYSICAL_LIMITS`) cannot
    hold is not that effect."""
    for name, lim in PHYSICAL_LIMITS.get(effect, {}).items():
        v = params.get(name)
        if isinstance(v, float) and abs(v) > lim:
            return f'{name} = {v:.4g} beyond the physical range of a FOG (|{name}| <= {lim:g})'

    if effect == 'earth_rate':
        mag = params.get('_magnitude')
        lat = params['latitude_deg']
        if not -90.0 <= lat <= 90.0 or (mag is not None and not 0.7 <= mag <= 1.3):
            return (f'Earth-rate design fits, but with latitude {lat:.1f} deg and magnitude '
                    f'{mag if mag is None else round(mag, 2)} x Omega_ie: another '
                    'orientation-dependent error, not Earth rate')
    eff = get_effect(effect)
    for name, par in eff.parameters.items():
        v = params.get(name)
        if isinstance(v, float) and not par.choices and not par.low <= v <= par.high:
            return f'{name} = {v:.4g} outside the catalog bounds [{par.low}, {par.high}]'
    return None


def _det_size(pair, axis, effect, params, contrib, y_after, block_s, threshold) -> dict:
    """Practical size of a deterministic term: its RMS over the block residual's RMS after
    the fit (``relative``), and, where the sim has the effect, each parameter's change
    relative to the sim's value (``relative_to_sim``)."""
    rms = float(np.sqrt(np.mean(contrib ** 2)))
    noise = float(np.sqrt(np.mean((y_after - y_after.mean()) ** 2)))
    out = {'relative': rms / max(noise, 1e-300), 'threshold': threshold,
           'basis': f'term RMS / block-residual RMS ({block_s:.3g} s blocks)',
           'term_rms_dph': rms, 'block_residual_rms_dph': noise}
    sim = sim_params(pair, axis, effect)
    rel = {k: (float(v) - float(sim[k])) / abs(float(sim[k])) for k, v in params.items()
           if isinstance(v, float) and isinstance(sim.get(k), int | float) and sim[k]}
    if rel:
        out['relative_to_sim'] = rel
    return out


def _linear_intervals(term: _Term, full_beta: np.ndarray, se: np.ndarray, params: dict
                      ) -> dict:
    """95 % intervals (standard errors ``se`` of the term's coefficients; nonlinear
    parameters such as a lag held at their selected value) of the parameters that follow
    one fitted coefficient each: the catalog mapping evaluated at the coefficient +-1.96
    standard errors. Parameters that depend on several coefficients (Earth-rate latitude)
    get none."""
    cols = np.flatnonzero(term.mask)
    hits: dict = {}
    for j, col in enumerate(cols):
        ends = []
        for sign in (-1.0, 1.0):
            b = full_beta.copy()
            b[col] += sign * 1.96 * se[j]
            ends.append(term.cand.params(b, term.theta))
        for name, v in params.items():
            if not isinstance(v, float):
                continue
            lo, hi = ends[0].get(name), ends[1].get(name)
            if isinstance(lo, float) and isinstance(hi, float) and (lo != v or hi != v):
                hits.setdefault(name, []).append(sorted((lo, hi)))
    return {name: [float(iv[0][0]), float(iv[0][1])] for name, iv in hits.items()
            if len(iv) == 1}


def _flat_tau(whittle: dict, span_s: float) -> str | None:
    """The reason a Gauss-Markov correlation time is not identifiable, or None: its
    profile likelihood stays within 1.92 nats (95 %) of the maximum up to the end of the
    search (8 times the estimate either way), so the record does not bound it on that side
    (a record of a few tens of correlation times: var(log tau_c) is about 2 tau_c / T)."""
    lo, hi = whittle['tau_s_ci95']
    if lo is not None and hi is not None:
        return None
    tc = whittle['tau_s']
    side = 'above' if hi is None else 'below'
    return (f'tau_c = {tc:.4g} s is the maximum of a flat profile likelihood: within 1.92 '
            f'nats of it up to 8x the estimate {side} (95 % interval '
            f'{"0" if lo is None else f"{lo:.4g}"} s to '
            f'{"unbounded" if hi is None else f"{hi:.4g} s"}); the record of '
            f'{span_s / tc:.3g} correlation times does not bound tau_c; sigma is reported')


def _noise_size(c0: float, c: float, g: np.ndarray, av_s: np.ndarray, threshold: float
                ) -> dict:
    """Practical size of a stochastic term: the largest relative change of the sim's Allan
    deviation it makes over the tau range (``relative``, e.g. +0.012: ARW 1.2 % over the
    sim's), and its magnitude relative to the sim's own term when the sim has one."""
    ratio = np.sqrt(np.maximum(av_s + c * g, 0.0) / np.maximum(av_s, 1e-300))
    k = int(np.argmax(np.abs(ratio - 1.0)))
    out = {'relative': float(ratio[k] - 1.0), 'threshold': threshold,
           'basis': 'largest relative change of the sim ADEV over tau'}
    if c0 > 0:
        out['relative_to_sim'] = float(np.sqrt(max(c0 + c, 0.0) / c0) - 1.0)
    return out


def _implausible_terms(sel: _AxisSelector, terms: list[_Term]) -> list[dict]:
    """Terms (selected, or leading a not-identifiable group) whose joint GLS fit lies
    outside :data:`PHYSICAL_LIMITS`."""
    if not terms:
        return []
    fit = stats.gls(sel.y, sel._x(terms), iterations=2)
    out, col = [], 0
    for term in terms:
        k = term.xb.shape[1]
        beta = fit.beta[col: col + k]
        col += k
        if term.cand.effect not in PHYSICAL_LIMITS:
            continue
        full_beta = np.zeros(term.mask.shape[0])
        full_beta[term.mask] = beta
        params = term.cand.params(full_beta, term.theta)
        why = _implausible(term.cand.effect, params)
        if why:
            out.append({'effect': term.cand.effect, 'parameters': params, 'why': why,
                        '_key': term.cand.key})
    return out


def _ramp_or_rrw(n_r, n_s, fs) -> str | None:
    """Can a rate random walk explain the long-tau excess as well as a ramp?

    Over one record a random-walk realisation looks like a trend. Both are fitted to the
    Allan variance difference real - sim (CI-weighted; ramp R^2 tau^2 / 2, RRW K^2 tau / 3,
    IEEE Std 952 Annex C); if the RRW fit is within 4 chi-square units of the ramp fit, the
    two are not separable from this recording and a reason is returned.
    """
    n = n_r.shape[0]
    ms = stats.adev_cluster_sizes(n, min_clusters=2)
    a_r = stats.oadev(n_r, fs, ms=ms)
    a_s = stats.oadev(n_s, fs, ms=ms)
    tau = a_r.tau_s
    d = a_r.adev ** 2 - a_s.adev ** 2
    v = (2 * a_r.rel_err * a_r.adev ** 2) ** 2 + (2 * a_s.rel_err * a_s.adev ** 2) ** 2
    out = {}
    shapes = (('ramp', get_effect('rate_ramp').avar(tau, {'ramp_dph_per_h': 1.0})),
              ('rrw', get_effect('rate_random_walk').avar(tau, {'rrw_dph_rt_h': 1.0})))
    for name, g in shapes:
        w = 1.0 / np.sqrt(v)
        c = float(np.linalg.lstsq((g * w)[:, None], d * w, rcond=None)[0][0])
        r = (d - c * g) * w
        out[name] = (float(r @ r), c)
    if out['rrw'][1] > 0 and out['rrw'][0] <= out['ramp'][0] + 4.0:
        return (f'the long-tau Allan variance excess is fitted as well by rate random walk '
                f'(chi2 {out["rrw"][0]:.1f}) as by a ramp (chi2 {out["ramp"][0]:.1f}): one '
                'record cannot tell a trend from a random-walk realisation')
    return None


def _is_motion_line(motion, fs, f, thr):
    out = False
    for j in range(3):
        if np.ptp(motion[:, j]) <= 0:
            continue
        lines = stats.periodogram_lines(motion[:, j], fs, threshold=thr, max_lines=10)
        if any(abs(ln.frequency_hz - f) < 3 * fs / motion.shape[0] for ln in lines):
            out = True
    return out


def _fit_line(pair, r, line, opts, axis):
    """Held-out test of a spectral line; returns (finding, full-rate sinusoid) or None."""
    n = r.shape[0]
    t = pair.t_s
    f = line.frequency_hz
    # refine the frequency on a fine grid around the peak (max projected power)
    df = pair.rate_hz / n
    best = None
    for ff in f + df * np.linspace(-0.6, 0.6, 13):
        c, s = np.cos(2 * np.pi * ff * t), np.sin(2 * np.pi * ff * t)
        pw = (r @ c) ** 2 + (r @ s) ** 2
        if best is None or pw > best[0]:
            best = (pw, ff)
    f = best[1]
    x = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], 1)
    # local noise level at f from the background of the one-segment Hann PSD: a bin's
    # |X|^2 = PSD fs sum(w^2) / 2, and the per-sample variance of the noise near f is
    # median(|X|^2) / ln 2 / sum(w^2) = median(PSD) fs / (2 ln 2)
    spec = welch_psd(r, pair.rate_hz, nperseg=n).psd
    k0 = int(round(f / df))
    lo, hi = max(1, k0 - 300), min(spec.shape[0], k0 + 300)
    nb = np.concatenate([spec[lo: max(lo, k0 - 5)], spec[k0 + 6: hi]])
    sigma2_eff = float(np.median(nb) * pair.rate_hz / (2.0 * np.log(2.0)))
    a_segs, b_segs = _segments(n, opts.n_chunks)
    num, var = 0.0, 0.0
    for train, test in ((a_segs, b_segs), (b_segs, a_segs)):
        rt, ru = _rows(train), _rows(test)
        coef = np.linalg.lstsq(x[rt], r[rt], rcond=None)[0]
        shat = x[ru] @ coef
        num += 2 * float(r[ru] @ shat) - float(shat @ shat)
        var += 4 * sigma2_eff * float(shat @ shat)
    z = num / np.sqrt(var) if var > 0 else 0.0
    if z < opts.line_z_min or line.p_value > 1e-3:
        return None
    coef = np.linalg.lstsq(x, r, rcond=None)[0]
    amp = float(np.hypot(*coef))
    phase = float(np.arctan2(coef[1], coef[0]))
    s_full = x @ coef
    before = float(np.sqrt(np.mean(r ** 2)))
    finding = {
        'axis': axis,
        'effect': 'sinusoidal',
        'parameters': {'amplitude_dph': amp, 'frequency_hz': float(f), 'phase_rad': phase},
        'where': {'tau_s': None, 'frequency_hz': [float(f - 2 * df), float(f + 2 * df)],
                  'time_s': None, 'channel': None},
        'evidence': {'statistic': 'periodogram_peak_to_background', 'value': line.ratio,
                     'p_value': line.p_value, 'held_out_z': float(z)},
        'improvement': {'metric': 'held_out_line_z', 'before': float(z), 'after': 0.0,
                        'held_out': True, 'residual_rms_dph_before': before,
                        'residual_rms_dph_after': float(np.sqrt(np.mean((r - s_full) ** 2)))},
        'size': {'relative': float(amp / np.sqrt(2.0) / before), 'threshold':
                 opts.min_relative_line, 'basis': 'line RMS / full-rate residual RMS',
                 'line_rms_dph': float(amp / np.sqrt(2.0)), 'residual_rms_dph': before},
        '_strength': 0.5 * float(z) ** 2,
    }
    return finding, s_full


# --------------------------------------------------------------------------- stochastic


def _nnls_sim_coeffs(a: stats.Adev) -> dict:
    """Squared magnitudes of the IEEE 952 terms of the sim noise, CI-weighted NNLS."""
    from scipy.optimize import nnls

    cands = [c for c in stochastic_candidates({}, float(a.tau_s[-1]))
             if c.effect != 'gauss_markov']
    g = np.stack([c.shape(a.tau_s) for c in cands], 1)
    av = a.adev ** 2
    w = 1.0 / (2 * a.rel_err * av)
    coef, _ = nnls(g * w[:, None], av * w)
    return {c.effect: float(v) for c, v in zip(cands, coef, strict=False)}


def _sim_avar_model(a_s: stats.Adev, sim_c: dict | None = None) -> np.ndarray:
    """The sim's Allan variance as a smooth sum of IEEE 952 terms (CI-weighted NNLS of its
    ADEV unless ``sim_c`` gives the squared magnitudes); the empirical value where the sum
    is 0."""
    ref_c = sim_c or _nnls_sim_coeffs(a_s)
    tau = a_s.tau_s
    av = np.zeros_like(tau)
    for c_ref in stochastic_candidates({}, float(tau[-1])):
        if c_ref.effect in ref_c:
            av += ref_c[c_ref.effect] * c_ref.shape(tau)
    return np.where(av > 0, av, a_s.adev ** 2)


#: Long-tau noise terms whose detection limit a record states (``compare.<axis>``).
DETECTION_LIMIT_TERMS = ('rate_random_walk',)
#: Deterministic shapes whose detection limit a record states when they are not found.
DETECTION_LIMIT_DET = ('warmup_transient',)


def _det_limits(sel: _AxisSelector, x_all: np.ndarray, final: stats.GlsFit,
                found: set[str], opts: DiagnoseOptions) -> dict:
    """Smallest amplitude of each :data:`DETECTION_LIMIT_DET` shape the record would show,
    per grid value of its time constant, for the shapes not found on this axis.

    The shape is added to the final model (the terms found, the nuisance terms and a
    constant) under the final noise model; its GLS standard error ``se`` gives the limit
    ``z * se`` with ``z = sqrt(2 * gain_min)``: the amplitude at which the in-sample
    log-likelihood ratio (t²/2) reaches the selection's threshold. Optimistic as a limit of
    the selection itself, which scores on held-out chunks (a transient at the record's
    start lives in its first chunk, which the fold without it cannot predict).
    """
    z = float(np.sqrt(2.0 * opts.gain_min))
    ones = np.ones((sel.nb, 1))
    has_const = x_all.shape[1] > 0 and bool(np.any(np.ptp(x_all, axis=0) == 0.0))
    base = x_all if has_const else np.hstack([ones, x_all])
    out: dict = {}
    for cand in sel.cands:
        if cand.effect not in DETECTION_LIMIT_DET or cand.effect in found:
            continue
        eff = get_effect(cand.effect)
        (mag,) = eff.linear
        taus, amps = [], []
        for k, theta in enumerate(cand.grid):
            xc, _mask = sel.design(cand, k)
            if xc.shape[1] != 1:
                continue
            fit = stats.gls(sel.y, np.hstack([base, xc]), ar=final.ar)
            se = float(np.sqrt(max(fit.cov[-1, -1], 0.0)))
            if not np.isfinite(se) or se <= 0.0:
                continue
            taus.append(float(theta['tau_s']))
            amps.append(z * se)
        if not amps:
            continue
        j = int(np.argmin(amps))
        out[cand.effect] = {mag: amps[j], 'tau_s': taus[j], 'z': z,
                            'by_tau': {'tau_s': taus, mag: amps}}
    return out


def _detection_limits(a_r: stats.Adev, a_s: stats.Adev, sim_model_axis: dict) -> dict:
    """The smallest excess of each long-tau noise term over the sim's that this record's
    Allan intervals would separate, in its PHYSICS.md unit.

    At each τ: the real ADEV expected with the excess, ``sqrt(avar_sim(τ) + K² g(τ))``
    (``avar_sim`` the sim's smooth IEEE 952 fit, ``g`` the catalog shape at unit
    magnitude), times the relative lower 95 % bound of the real ADEV there, must exceed
    ``sqrt(avar_sim(τ))`` times the relative upper 95 % bound of the sim ADEV (both
    relative bounds from the EDFs of this record, noise type identified per τ); the limit
    is the smallest K over τ. An excess below it is not identifiable from this record: its
    expected ADEV stays inside the intervals (a realisation at the limit separates about
    half the time). The sim's level is its smooth fit, so that the limit does not follow
    the sim realisation's dips.
    """
    tau = a_r.tau_s
    k = min(tau.shape[0], a_s.tau_s.shape[0])
    if k == 0:
        return {}
    av_ref = _sim_avar_model(a_s)[:k]
    lo_r = a_r.ci_low[:k] / np.maximum(a_r.adev[:k], 1e-300)
    hi_s = a_s.ci_high[:k] / np.maximum(a_s.adev[:k], 1e-300)
    need = av_ref * ((hi_s / np.maximum(lo_r, 1e-300)) ** 2 - 1.0)
    out = {}
    for effect in DETECTION_LIMIT_TERMS:
        eff = get_effect(effect)
        g = eff.avar(tau[:k], {eff.magnitude: 1.0})
        c = np.where(g > 0, np.maximum(need, 0.0) / np.maximum(g, 1e-300), np.inf)
        j = int(np.argmin(c))
        if not np.isfinite(c[j]):
            continue
        out[effect] = {
            eff.magnitude: float(np.sqrt(c[j])), 'tau_s': float(tau[j]),
            'sim_adev_dph': float(np.sqrt(av_ref[j])),
            'sim_upper_factor': float(hi_s[j]), 'real_lower_factor': float(lo_r[j]),
            'basis': ('smallest excess over the sim whose expected real ADEV, times the '
                      'relative lower 95 % bound of the real ADEV, clears the sim ADEV (IEEE '
                      '952 fit) times its relative upper 95 % bound, at some tau (EDFs of '
                      'this record)'),
            'sim_value': float((sim_model_axis.get(effect) or {}).get(eff.magnitude, 0.0))}
    return out


def _stochastic(pair, res, i, n_r, n_s, fs, opts):
    axis = AXES[i]
    n = n_r.shape[0]
    ms = stats.adev_cluster_sizes(n, min_clusters=2)  # tau up to T/4
    a_r = stats.oadev(n_r, fs, ms=ms)
    a_s = stats.oadev(n_s, fs, ms=ms)
    ms_h = ms[ms <= (n // 2) // 4]
    halves = [stats.oadev(n_r[: n // 2], fs, ms=ms_h), stats.oadev(n_r[n // 2:], fs, ms=ms_h)]
    bands = stats.separated_bands(a_r, a_s)
    res.compare['adev_real'] = a_r.to_json()
    res.compare['adev_sim'] = a_s.to_json()
    res.compare['adev_separated_tau_s'] = bands
    res.plots['adev_real'] = a_r
    res.plots['adev_sim'] = a_s
    sim_model = (pair.sim_model or {}).get(axis) or {}
    res.compare['detection_limits'] = _detection_limits(a_r, a_s, sim_model)
    if not bands:
        return
    tau = a_r.tau_s
    kh = min(h.tau_s.shape[0] for h in halves)
    av_s = a_s.adev ** 2
    var_s = (2 * a_s.rel_err * av_s) ** 2

    def dvar(a):
        m = a.tau_s.shape[0]
        av = a.adev ** 2
        return av[:m] - av_s[:m], (2 * a.rel_err[:m] * av[:m]) ** 2 + var_s[:m]

    d_full, v_full = dvar(a_r)
    d_h = [tuple(x[:kh] for x in dvar(h)) for h in halves]
    sim_known = any(key in sim_model for key in (
        'angle_random_walk', 'rate_random_walk', 'bias_instability', 'quantization',
        'gauss_markov'))
    sim_c = None if sim_known else _nnls_sim_coeffs(a_s)
    # the sim's Allan variance as a smooth sum of IEEE 952 terms: the reference of the
    # practical size (the empirical curve is noisy at long tau)
    av_ref = _sim_avar_model(a_s, sim_c)
    cands = stochastic_candidates(sim_model, float(tau[-1]))
    chosen: list[tuple] = []

    def fit(g_list, d, v):
        if not g_list:
            return np.zeros(0), float(np.sum(d * d / v))
        g = np.stack(g_list, 1)
        w = 1.0 / np.sqrt(v)
        c = np.linalg.lstsq(g * w[:, None], d * w, rcond=None)[0]
        r = (d - g @ c) * w
        return c, float(r @ r)

    for _ in range(opts.stoch_max_terms):
        g0 = [c[2] for c in chosen]
        best = None
        for cand in cands:
            if any(c[0] is cand for c in chosen):
                continue
            for th in cand.grid:
                g = stochastic_shape(cand, tau, th)
                _, chi_full = fit(g0 + [g], d_full, v_full)
                # ranked by Akaike's criterion on the weighted chi^2 (= -2 log L of the
                # Gaussian approximation): each free parameter (the magnitude and any
                # searched nonlinear one, e.g. a Gauss-Markov tau_c) costs 2 units, so a
                # term with one more parameter must fit better by more than that
                aic = chi_full + 2.0 * (1 + len(th))
                if best is None or aic < best[0]:
                    best = (aic, cand, th, g)
        if best is None:
            break
        _, cand, th, g = best
        gain = 0.0
        g0h = [x[:kh] for x in g0]
        gh = g[:kh]
        for a, b in ((0, 1), (1, 0)):
            c_a, _ = fit(g0h + [gh], *d_h[a])
            c_a0, _ = fit(g0h, *d_h[a])
            db, vb = d_h[b]
            r1 = db - (np.stack(g0h + [gh], 1) @ c_a)
            r0 = db - (np.stack(g0h, 1) @ c_a0 if g0h else 0.0)
            gain += 0.5 * float(np.sum(r0 * r0 / vb) - np.sum(r1 * r1 / vb))
        c0_best = (sim_c.get(cand.effect, 0.0) if sim_c is not None else cand.sim_c(th))
        if (gain < opts.stoch_gain_min and cand.effect == 'gauss_markov' and c0_best == 0.0
                and not any(c[0].effect == 'gauss_markov' for c in chosen)):
            # a record of a few correlation times leaves the halves too short for the
            # Allan-variance validation (tau <= T/8): a Gauss-Markov term the sim lacks is
            # then tested on the whole record by the Whittle likelihood ratio of its
            # spectrum (a stationary process: periodogram ordinates nearly independent),
            # in the same units and with the same threshold
            c_best, _ = fit(g0 + [g], d_full, v_full)
            w = spectral.gm_fit(n_r, n_s, fs, float(np.sqrt(max(c_best[-1], 1e-300))),
                                float(th['tau_s']))
            if w is not None and w['lr_nats'] >= opts.stoch_gain_min:
                gain = float(w['lr_nats'])
        if gain < opts.stoch_gain_min:
            break
        chosen.append((cand, th, g, gain))
    if not chosen:
        return
    c_all, _ = fit([c[2] for c in chosen], d_full, v_full)
    c_h1, _ = fit([c[2][:kh] for c in chosen], *d_h[0])
    model_av = av_s + np.stack([c[2] for c in chosen], 1) @ c_all
    for (cand, th, g, gain), c, ch1 in zip(chosen, c_all, c_h1, strict=False):
        if sim_c is not None:
            c0 = sim_c.get(cand.effect, 0.0)
        else:
            c0 = cand.sim_c(th)
        params = cand.params(c0 + float(c), th)
        if params is None:
            continue
        whittle = flat = None
        if cand.effect == 'gauss_markov' and c0 == 0.0:
            # the Allan-variance grid point is a coarse estimate (few EDF at tau ~ T_c):
            # the maximum-likelihood sigma and correlation time of the real error's
            # spectrum, with the sim's noise as the rest of the model
            whittle = spectral.gm_fit(n_r, n_s, fs, params['sigma_dph'], params['tau_s'])
            if whittle is not None:
                params = {'sigma_dph': whittle['sigma_dph'], 'tau_s': whittle['tau_s']}
                flat = _flat_tau(whittle, float(pair.t_s[-1] - pair.t_s[0]))
                if flat:
                    res.not_identifiable.append({
                        'axis': axis, 'effects': ['gauss_markov'], 'parameters': ['tau_s'],
                        'why': flat, 'tau_s_ci95': whittle['tau_s_ci95'],
                        'held_out_gain_nats': float(gain)})
        contrib = np.abs(c * g)
        where_mask = contrib >= 0.25 * np.abs(d_full)
        tb = [b for b in bands if np.any(where_mask & (tau >= b[0]) & (tau <= b[1]))]
        tb = tb or bands
        # held out: the model fitted on half 1, scored against the ADEV of half 2
        model_h1 = np.maximum(av_s[:kh] + np.stack([c2[2][:kh] for c2 in chosen], 1) @ c_h1,
                              1e-300)
        before = float(np.sqrt(np.mean(np.log(halves[1].adev[:kh] / a_s.adev[:kh]) ** 2)))
        after = float(np.sqrt(np.mean(np.log(halves[1].adev[:kh] / np.sqrt(model_h1)) ** 2)))
        intervals = ({'tau_s': whittle['tau_s_ci95']} if whittle else {})
        res.findings.append({
            'axis': axis,
            'effect': cand.effect,
            'parameters': params,
            'intervals_95': intervals,
            'parameters_not_identifiable': ['tau_s'] if flat else [],
            'where': {'tau_s': [tb[0][0], tb[-1][1]], 'frequency_hz': None, 'time_s': None,
                      'channel': None},
            'evidence': {'statistic': 'ci_weighted_avar_chi2_gain', 'value': float(gain),
                         'p_value': float(np.exp(-gain)),
                         'sim_term_squared': float(c0), 'fitted_delta_squared': float(c),
                         **({'whittle': {
                             'method': 'maximum Whittle likelihood of the real and sim '
                                       'error spectra (block means)',
                             'loglik_gain_nats': whittle['lr_nats'],
                             'block_s': whittle['block_s'],
                             'tau_s_ci95': whittle['tau_s_ci95'],
                             'avar_grid_estimate': cand.params(c0 + float(c), th)}}
                            if whittle else {})},
            'improvement': {'metric': 'adev_log_rms_error', 'before': before,
                            'after': after, 'held_out': True},
            'size': _noise_size(c0, float(c), g, av_ref, opts.min_relative_noise),
            '_strength': float(gain),
            '_params_fold_a': cand.params(c0 + float(ch1), th) or params,
        })
    res.plots['adev_model'] = (tau, np.sqrt(np.maximum(model_av, 1e-300)))


# --------------------------------------------------------------------------- top level


def gyro_axes_of(pair: DiagnosisPair, axes='auto') -> tuple[tuple[str, ...], list[str]]:
    """(axes to diagnose, notes): the requested axes (``'auto'`` or names) that carry a gyro
    in the real recording (:func:`fog_drift_compensator.gyro_axes.check_axes`: constant,
    all-NaN and dead axes are left out, each with a note)."""
    from fog_drift_compensator.gyro_axes import check_axes

    if not isinstance(axes, str):
        for axis in axes:
            if axis not in AXES:
                raise ConfigError(f'unknown axis {axis!r} (use x, y, z)')
    dt = float((pair.t_s[-1] - pair.t_s[0]) / max(1, pair.t_s.shape[0] - 1))
    check = check_axes(pair.real_dph, axes, 1.0 / dt if dt > 0 else None, pair.t_s)
    return check.axes, check.notes


def diagnose(pair: DiagnosisPair, axes='auto',
             opts: DiagnoseOptions | None = None) -> tuple[dict, dict]:
    """Diagnose a pair; returns ``(result_json, per-axis AxisDiagnosis)``.

    ``axes``: ``'auto'`` (default) or axis names; only those that carry a gyro in the real
    recording are diagnosed (:func:`gyro_axes_of`), the others are named in ``notes`` and
    ``skipped_axes``. ``result_json`` follows the issue-6 contract (``verdict``,
    ``findings`` strongest first, ``not_identifiable``) plus ``compare``, ``axes`` (the
    axes diagnosed) and ``runtime_s``.
    """
    with single_blas_thread():
        return _diagnose(pair, axes, opts)


#: Motion (RMS of the 1 s means of a rate about their mean, deg/h) above which the two sides
#: of a pair are compared for the same motion: 1 deg/s, beyond any gyro error's variation.
SAME_MOTION_MIN_DPH = 3600.0
#: Largest RMS difference of the two sides' 1 s means (about their mean difference) as a
#: fraction of the larger motion: a scale factor (<= 1e4 ppm), a misalignment (<= 50 mrad)
#: or a time offset of 1 s on 20 s rate-table steps stays below it; two different scenarios
#: (a rate table against a static bench: 1) do not.
SAME_MOTION_MAX_DIFF = 0.5


def _check_shared_motion(pair: DiagnosisPair, axes) -> None:
    """Refuse a pair whose two sides do not record the same motion (the sim simulates
    another scenario), which no catalog effect describes: per axis where either side's
    1 s means move by more than :data:`SAME_MOTION_MIN_DPH`, their difference must stay
    below :data:`SAME_MOTION_MAX_DIFF` of the larger motion; else ConfigError."""
    t = pair.t_s
    m = max(1, int(round(1.0 / float(np.median(np.diff(t))))))
    k = (t.shape[0] // m) * m
    if k < 2 * m:
        return
    a = pair.real_dph[:k].reshape(-1, m, 3).mean(axis=1)
    b = pair.ref_dph[:k].reshape(-1, m, 3).mean(axis=1)
    for axis in axes:
        i = AXES.index(axis)
        ra = float(np.std(a[:, i]))
        rb = float(np.std(b[:, i]))
        rd = float(np.std(a[:, i] - b[:, i]))
        if max(ra, rb) >= SAME_MOTION_MIN_DPH and rd > SAME_MOTION_MAX_DIFF * max(ra, rb):
            raise ConfigError(
                f'the real and sim recordings do not share their motion on {axis} (1 s '
                f'means: motion RMS {ra:.4g} and {rb:.4g} deg/h, their difference {rd:.4g} '
                "deg/h RMS): the sim must simulate this recording's scenario (the same "
                'motion on the same time base)')


def _diagnose(pair, axes, opts):
    opts = opts or DiagnoseOptions()
    t0 = time.perf_counter()
    axes, axis_notes = gyro_axes_of(pair, axes)
    if not axes:
        raise ConfigError('no axis of the real recording carries a gyro signal: '
                          + '; '.join(axis_notes or ['none requested']))
    _check_shared_motion(pair, axes)
    per_axis = {}
    for axis in axes:
        per_axis[axis] = diagnose_axis(pair, axis, opts)
    raw = [f for a in per_axis.values() for f in a.findings]
    raw.sort(key=lambda f: -f['_strength'])
    findings, negligible = [], []
    for f in raw:
        clean = {k: v for k, v in f.items() if not k.startswith('_')}
        clean['evidence'] = dict(f['evidence'], strength_nats=f['_strength'])
        size = clean.get('size')
        small = size is not None and abs(size['relative']) < size['threshold']
        (negligible if small else findings).append(clean)
    nid = [d for a in per_axis.values() for d in a.not_identifiable]
    limits = []
    for a, res in per_axis.items():
        found = {f['effect'] for f in res.findings}
        for effect, lim in res.compare.get('detection_limits', {}).items():
            if effect in found:
                continue
            eff = get_effect(effect)
            k = lim[eff.magnitude]
            limits.append({
                'axis': a, 'effect': effect, 'parameters': {eff.magnitude: k},
                'why': (f'not found; this record separates an excess over the sim only from '
                        f'{eff.magnitude} = {k:.3g} ({eff.parameters[eff.magnitude].unit}, '
                        f'at tau = {lim["tau_s"]:.4g} s: sim ADEV {lim["sim_adev_dph"]:.3g} '
                        f'deg/h, 95 % bounds x{lim["sim_upper_factor"]:.2f} (sim) and '
                        f'x{lim["real_lower_factor"]:.2f} (real)); a smaller one is not '
                        'identifiable from it')})
        for effect, lim in res.compare.get('detection_limits_det', {}).items():
            if effect in found:
                continue
            eff = get_effect(effect)
            (mag,) = eff.linear
            unit = eff.parameters[mag].unit
            limits.append({
                'axis': a, 'effect': effect,
                'parameters': {mag: lim[mag]},
                'smallest_at_tau_s': lim['tau_s'],
                'by_tau': lim['by_tau'],
                'why': (f'not found; under the final noise model this record shows {effect} '
                        f'of no time constant of the search below {mag} = {lim[mag]:.3g} '
                        f'({unit}; the smallest limit, at tau = {lim["tau_s"]:.3g} s; by_tau '
                        f'for each tau): GLS standard error x {lim["z"]:.2f}, an in-sample '
                        'likelihood ratio at the selection threshold, optimistic for a '
                        'transient at the record start, which the held-out selection scores '
                        'on one chunk')})
    out = {
        'verdict': 'mismatch' if (findings or nid) else 'consistent',
        'findings': findings,
        'not_identifiable': nid,
        'negligible': negligible,
        'detection_limits': limits,
        'compare': {a: per_axis[a].compare for a in axes},
        'axes': list(axes),
        'notes': list(pair.notes) + axis_notes,
        'runtime_s': time.perf_counter() - t0,
    }
    skipped = {a: n for a in AXES for n in axis_notes if n.startswith(f'axis {a}:')}
    if skipped:
        out['skipped_axes'] = skipped
    return out, per_axis
