"""The seed paper's experiment (section 5), re-run on simulated ECore2000-like records.

Paper (Li, Chen, Song, HIT): ECore2000 FOG (resolution 0.01 deg/s, bias stability
< 2 deg/h, +-100 deg/s at 100 Hz bandwidth), tested "at different times and with different
sampling periods", 265 records of 1800 s, 180 for training and 85 for validation; db4,
3 levels, soft threshold (eq. 1); a wavelet network with 30 hidden wavelons, Mexican hat
psi(t) = (1 - t^2) exp(-t^2 / 2) (eqs. 4-5), trained by DRLS (eq. 15) with lambda = 0.63
to a training error of 0.001; identification error <= 1.5 %.

Records (we do not have the authors' data, so we simulate them, seeded):

- true input: a constant rate-table rate Omega_r, uniform in +-100 deg/s (one record in
  five static), sampled at 100 Hz and logged as means over a sampling period
  T_s in {0.5, 1, 2, 5} s ("different sampling periods");
- drift (deg/h) = B0 (10, the sensor's systematic bias) + warm-up A_r (1 - exp(-t / 300 s))
  (A_r = 5 +- 10 %) + scale-factor error 50 ppm * Omega + nonlinearity
  2e-7 * Omega |Omega| (Omega in deg/h) + record repeatability N(0, 0.5) + temperature
  0.05 deg/h/degC * (T_r - 25) (ambient T_r uniform 10..40 degC, not a network input) +
  bias instability (Gauss-Markov, 0.3 deg/h, 100 s) — the unexplainable part stays within
  the < 2 deg/h bias stability of the data sheet;
- measured = Omega + drift + white noise (ARW 0.02 deg/sqrt(h)), quantised to the
  0.01 deg/s resolution at 100 Hz, then averaged over T_s.

Identification: d = db4/3-level soft-threshold denoising of (measured - Omega) per record
(the drift target, eq. 1); network inputs [measured rate (deg/s), time (s)] as in the paper;
weights trained with ``wnn.drls.train_batch`` on the 180 training records concatenated, in
record order; identification error on the 85 validation records (pooled), reported both as
RMS(y - d) / RMS(d) (the paper's figure, flattered by the large mean of d) and offset-free
RMS(y - d) / std(d). Variants: exact eq. 15 and the normalised step
(``normalised=True``: step / max(1, sum U h^2)), both with w(0) = 0 and with w(0) from a
least-squares fit (the paper initialises "with measured data"), at lambda = 0.63 and at
lambda = 0.99999, U(0) = 1, gain limit 1e6 (the library default; also 10, the
compensator's default, at lambda = 0.63); for both hidden activations: the Mexican hat psi of the
paper's section 5 and the Gaussian phi that eq. (5) writes for h_l; and the least-squares
optimum of the same network (the floor).

Online reading (``online_identification``; section 5 initialises the weights "with measured
data" and identifies the drift as the network trains): on each validation record, DRLS runs
sample by sample from the least-squares weights of the training records (normalised step,
gain limit 10, U(0) = 1; lambda = 0.63 and 0.99999), and the identification error is the
a-priori error RMS(y(k|k-1) - d(k)) / RMS(d), y(k|k-1) = w(k-1) . h(k), pooled over the
validation records (also offset-free, / std(d)). Beside it, two trivial predictors of the
same target: persistence d(k-1) and the record mean (the mean of d over its own record).

Usage::

    .venv/bin/python benchmarks/paper_repro.py [--records 265] [--epochs 20] \
        [--markdown docs/paper_repro.md]

``--records N`` keeps the 180:85 split ratio. JSON on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from fog_drift_compensator.denoise.wavelet import denoise
from fog_drift_compensator.wnn.drls import DRLS, train_batch
from fog_drift_compensator.wnn.network import WaveletNetwork

RATE_HZ = 100.0
DURATION_S = 1800.0
RESOLUTION_DPS = 0.01
PERIODS_S = (0.5, 1.0, 2.0, 5.0)
PAPER_IDENT_ERROR_PCT = 1.5
L_HIDDEN = 30
LAMBDA = 0.63
TOLERANCE = 1e-3


def simulate_record(rng: np.random.Generator) -> dict:
    n = int(RATE_HZ * DURATION_S)
    t = np.arange(n) / RATE_HZ
    omega_dps = 0.0 if rng.random() < 0.2 else rng.uniform(-100.0, 100.0)
    omega = omega_dps * 3600.0  # deg/h
    T_amb = rng.uniform(10.0, 40.0)
    a = np.exp(-1.0 / (100.0 * RATE_HZ))
    from scipy.signal import lfilter

    gm = lfilter([1.0], [1.0, -a], rng.normal(0.0, 0.3 * np.sqrt(1 - a * a), n))
    drift = (10.0 + 5.0 * rng.uniform(0.9, 1.1) * (1.0 - np.exp(-t / 300.0))
             + 50e-6 * omega + 2e-7 * omega * abs(omega) / 3600.0
             + rng.normal(0.0, 0.5) + 0.05 * (T_amb - 25.0) + gm)
    noise = rng.normal(0.0, 0.02 * 60.0 * np.sqrt(RATE_HZ), n)
    q = RESOLUTION_DPS * 3600.0
    meas = np.round((omega + drift + noise) / q) * q
    period = PERIODS_S[rng.integers(len(PERIODS_S))]
    m = int(round(period * RATE_HZ))
    k = n // m
    meas_l = meas[:k * m].reshape(k, m).mean(axis=1)
    drift_l = drift[:k * m].reshape(k, m).mean(axis=1)
    t_l = (np.arange(k) + 0.5) * period
    d = denoise(meas_l - omega, 'db4', 3, 'soft')  # eq. (1), drift target
    return {'t_s': t_l, 'meas_dph': meas_l, 'omega_dph': omega, 'true_drift_dph': drift_l,
            'd_dph': d, 'period_s': period}


def features(rec) -> np.ndarray:
    return np.column_stack([rec['meas_dph'] / 3600.0, rec['t_s']])  # [deg/s, s]


def errors(y, d) -> dict:
    e = y - d
    with np.errstate(over='ignore', invalid='ignore'):
        rms = float(np.sqrt(np.mean(e * e)))
    if not np.isfinite(rms):  # diverged to finite but huge weights
        return {'ratio_rms_pct': None, 'offset_free_pct': None, 'rms_error_dph': None}
    return {'ratio_rms_pct': 100.0 * rms / float(np.sqrt(np.mean(d * d))),
            'offset_free_pct': 100.0 * rms / float(np.std(d)),
            'rms_error_dph': rms}


def trivial_predictors(val) -> dict:
    """Errors of persistence d(k-1) and of the record mean on the validation targets, as
    ratios of RMS(d) (pooled; the first sample of each record has no d(k-1) and is left out
    of the persistence figure)."""
    d_all = np.concatenate([r['d_dph'] for r in val])
    rms_d = float(np.sqrt(np.mean(d_all * d_all)))
    e_p = np.concatenate([np.diff(r['d_dph']) for r in val])
    e_m = np.concatenate([r['d_dph'] - np.mean(r['d_dph']) for r in val])
    return {'persistence_ratio_rms_pct': 100.0 * float(np.sqrt(np.mean(e_p * e_p))) / rms_d,
            'record_mean_ratio_rms_pct': 100.0 * float(np.sqrt(np.mean(e_m * e_m))) / rms_d}


def online_identification(val, Xtr, dtr) -> list[dict]:
    """The online reading (module docstring): per variant the a-priori error of DRLS run
    sample by sample on each validation record from the least-squares weights."""
    triv = trivial_predictors(val)
    d_all = np.concatenate([r['d_dph'] for r in val])
    out = []
    for act in ('mexican_hat', 'gaussian'):
        net = WaveletNetwork([-100.0, 0.0], [100.0, DURATION_S], L_HIDDEN, act, 'additive',
                             bias_unit=False)
        w_ls = net.init_weights_from_data(Xtr, dtr)
        for lam in (LAMBDA, 0.99999):
            es = []
            with warnings.catch_warnings(), np.errstate(all='ignore'):
                warnings.simplefilter('ignore', RuntimeWarning)
                for r in val:
                    est = DRLS(net.n_units, lam=lam, initial_gain=1.0, gain_limit=10.0,
                               normalised=True)
                    est.set_state(w_ls, np.ones(net.n_units))
                    es.append(est.update(net.hidden_output(features(r)), r['d_dph']))
            e = np.concatenate(es)
            row = {'variant': f'{act}: online DRLS normalised, lambda={lam}, gain_limit=10, '
                              'w0=LS of the training records',
                   'activation': act, 'lambda': lam, 'normalised': True, 'gain_limit': 10.0,
                   'init': 'least_squares', 'finite': bool(np.all(np.isfinite(e)))}
            row.update(errors(d_all - e, d_all))  # y(k|k-1) = d(k) - e(k)
            row.update(triv)
            out.append(row)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--records', type=int, default=265, help='records (default 265)')
    ap.add_argument('--epochs', type=int, default=20, help='max training epochs (default 20)')
    ap.add_argument('--seed', type=int, default=2008)
    ap.add_argument('--markdown', default=None, help='write the Markdown table here')
    args = ap.parse_args(argv)
    if args.records < 3:
        raise SystemExit('error: --records must be >= 3')
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    recs = [simulate_record(rng) for _ in range(args.records)]
    n_train = max(1, int(round(args.records * 180 / 265)))
    train, val = recs[:n_train], recs[n_train:]
    Xtr = np.concatenate([features(r) for r in train])
    dtr = np.concatenate([r['d_dph'] for r in train])
    Xva = np.concatenate([features(r) for r in val])
    dva = np.concatenate([r['d_dph'] for r in val])
    rows = []

    def variant(name, act, Htr, Hva, lam, normalised, w0, gain_limit=1.0e6):
        t1 = time.perf_counter()
        with warnings.catch_warnings(), np.errstate(all='ignore'):
            warnings.simplefilter('ignore', RuntimeWarning)
            w, U, hist = train_batch(Htr, dtr, w=None if w0 is None else w0.copy(), lam=lam,
                                     initial_gain=1.0, gain_limit=gain_limit,
                                     tolerance=TOLERANCE,
                                     max_epochs=args.epochs, normalised=normalised)
            y = Hva @ w
        finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(y)))
        row = {'variant': name, 'activation': act, 'lambda': lam, 'normalised': normalised,
               'init': 'zeros' if w0 is None else 'least_squares', 'gain_limit': gain_limit,
               'epochs': int(len(hist)),
               'final_training_error_ratio': (float(hist[-1]) if finite else None),
               'finite': finite, 'train_s': round(time.perf_counter() - t1, 2)}
        if finite:
            row.update(errors(y, dva))
        else:
            row.update({'ratio_rms_pct': None, 'offset_free_pct': None,
                        'rms_error_dph': None})
        rows.append(row)

    for act in ('mexican_hat', 'gaussian'):
        net = WaveletNetwork([-100.0, 0.0], [100.0, DURATION_S], L_HIDDEN, act, 'additive',
                             bias_unit=False)
        Htr, Hva = net.hidden_output(Xtr), net.hidden_output(Xva)
        w_ls = net.init_weights_from_data(Xtr, dtr)
        for lam in (LAMBDA, 0.99999):
            for normalised in (False, True):
                kind = 'normalised' if normalised else 'exact eq. 15'
                variant(f'{act}: DRLS {kind}, lambda={lam}, w0=0', act, Htr, Hva, lam,
                        normalised, None)
        variant(f'{act}: DRLS normalised, lambda={LAMBDA}, w0=LS', act, Htr, Hva, LAMBDA,
                True, w_ls)
        variant(f'{act}: DRLS normalised, lambda={LAMBDA}, w0=0, gain_limit=10', act, Htr,
                Hva, LAMBDA, True, None, 10.0)
        floor = {'variant': f'{act}: least-squares optimum of the same network (floor)',
                 'activation': act, 'lambda': None, 'normalised': None, 'init': None,
                 'epochs': 0, 'finite': True}
        floor.update(errors(Hva @ w_ls, dva))
        rows.append(floor)
    online = online_identification(recs[n_train:], Xtr, dtr)
    # what the target itself misses: d vs the true (noise-free) drift
    dtrue = np.concatenate([r['true_drift_dph'] for r in val])
    out = {
        'paper': {'identification_error_pct': PAPER_IDENT_ERROR_PCT, 'records': 265,
                  'train': 180, 'validation': 85, 'hidden': 30, 'lambda': 0.63,
                  'tolerance': 0.001, 'wavelet': 'mexican_hat', 'denoise': 'db4, 3 levels'},
        'records': args.records, 'train': len(train), 'validation': len(val),
        'samples_train': int(dtr.size), 'samples_validation': int(dva.size),
        'max_epochs': args.epochs, 'seed': args.seed,
        'validation_target_rms_dph': float(np.sqrt(np.mean(dva * dva))),
        'validation_target_std_dph': float(np.std(dva)),
        'target_vs_true_drift': errors(dva, dtrue),
        'variants': rows,
        'online_identification': online,
        'elapsed_s': round(time.perf_counter() - t0, 1),
    }
    if args.markdown:
        Path(args.markdown).write_text(markdown(out, argv), encoding='utf-8')
    out['load_average_1min'] = round(os.getloadavg()[0], 2)  # other work on the machine
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


def _f(v, fmt='{:.2f}'):
    if v is None:
        return 'NaN (diverged)'
    return f'{v:.3g} (diverged)' if v > 1e4 else fmt.format(v)


def markdown(out, argv) -> str:
    cmd = 'python benchmarks/paper_repro.py' + ''.join(
        f' {a}' for a in (argv if argv is not None else sys.argv[1:]))
    lines = [
        '# The seed paper\'s experiment, re-run', '',
        f'Produced by `{cmd}`. Simulated ECore2000-like records (we do not have the '
        'authors\' data; model in the docstring of `benchmarks/paper_repro.py`): '
        f'{out["records"]} records of 1800 s, {out["train"]} for training and '
        f'{out["validation"]} for validation ({out["samples_train"]} / '
        f'{out["samples_validation"]} logged samples), L = 30 Mexican-hat wavelons, inputs '
        '[measured rate, time], db4 3-level soft-threshold target, tolerance 0.001, at most '
        f'{out["max_epochs"]} epochs of `wnn.drls.train_batch`.', '',
        f'Validation target d: RMS {out["validation_target_rms_dph"]:.2f} deg/h, std '
        f'{out["validation_target_std_dph"]:.2f} deg/h. RMS(y - d)/RMS(d) is the paper\'s '
        'figure; because d carries a large mean (the bias), it is much smaller than the '
        'offset-free RMS(y - d)/std(d).', '',
        '| variant | epochs | RMS(y-d)/RMS(d) (%) | RMS(y-d)/std(d) (%) | RMS(y-d) (deg/h) |',
        '|---|---|---|---|---|',
        f'| **paper** (Li, Chen, Song; ECore2000 data) | ? | **<= '
        f'{out["paper"]["identification_error_pct"]}** | not reported | not reported |',
    ]
    for r in out['variants']:
        lines.append(f'| {r["variant"]} | {r["epochs"]} | {_f(r["ratio_rms_pct"])} | '
                     f'{_f(r["offset_free_pct"], "{:.1f}")} | '
                     f'{_f(r["rms_error_dph"], "{:.3f}")} |')
    lines += ['', '## Online reading (a-priori error while the network trains)', '',
              'On each validation record DRLS runs sample by sample from the least-squares '
              'weights of the training records; the error is the a-priori error '
              'y(k|k-1) - d(k) before the update with d(k) (module docstring). Two trivial '
              'predictors of the same target, for scale: persistence d(k-1) and the record '
              'mean.', '',
              '| variant | RMS(y-d)/RMS(d) (%) | RMS(y-d)/std(d) (%) | persistence d(k-1) (%) '
              '| record mean (%) |', '|---|---|---|---|---|']
    for r in out['online_identification']:
        lines.append(f'| {r["variant"]} | {_f(r["ratio_rms_pct"])} | '
                     f'{_f(r["offset_free_pct"], "{:.1f}")} | '
                     f'{r["persistence_ratio_rms_pct"]:.2f} | '
                     f'{r["record_mean_ratio_rms_pct"]:.2f} |')
    tv = out['target_vs_true_drift']
    lines += ['', f'For scale: the denoised target itself differs from the true simulated drift '
              f'by RMS {tv["rms_error_dph"]:.3f} deg/h ({tv["ratio_rms_pct"]:.2f} % of RMS).', '']
    div = [r['variant'] for r in out['variants']
           if r['ratio_rms_pct'] is None or r['ratio_rms_pct'] > 1e4]
    ok = [r for r in out['variants'] if r['ratio_rms_pct'] is not None
          and r['ratio_rms_pct'] <= 1e4 and r['epochs']]
    best = min(ok, key=lambda r: r['ratio_rms_pct']) if ok else None
    lines += ['## Findings', '',
              f'- Diverged (NaN or > 10^4 %): {len(div)} of '
              f'{sum(1 for r in out["variants"] if r["epochs"])} DRLS variants, every one '
              'with lambda = 0.63: ' + '; '.join(div) + '. With lambda = 0.63 a gain U '
              'grows by 1/lambda per sample while its wavelon is inactive (up to the gain '
              'limit), so the next sample that activates it takes a huge step; the '
              'normalised step (/ max(1, sum U h^2)) bounds the change of the current '
              'output only, not of the other samples\' outputs.']
    if best:
        lines.append(f'- Best DRLS variant: {best["variant"]}: {best["ratio_rms_pct"]:.2f} % '
                     f'(paper metric), {best["offset_free_pct"]:.1f} % offset-free.')
    on = [r for r in out['online_identification'] if r['ratio_rms_pct'] is not None]
    if on:
        b = min(on, key=lambda r: r['ratio_rms_pct'])
        lines.append(
            f'- Online reading: the best variant ({b["variant"]}) has an a-priori error of '
            f'{b["ratio_rms_pct"]:.2f} % of RMS(d) ({b["offset_free_pct"]:.1f} % '
            f'offset-free); the persistence predictor d(k-1) reaches '
            f'{b["persistence_ratio_rms_pct"]:.2f} % and the record mean '
            f'{b["record_mean_ratio_rms_pct"]:.2f} % on the same target. A small RMS(y-d)/RMS(d) '
            'therefore says that the smooth, biased target is predictable one step ahead, '
            'not that the drift has been identified: with lambda = 0.63 the weights '
            'follow the last few targets, which is what persistence does.')
    lines += ['- The paper\'s <= 1.5 % is not reproduced. On these records even the '
              'least-squares optimum of the network stays far above it, because the '
              'denoised target keeps quantisation and ARW noise and part of the drift '
              '(record-to-record bias, ambient temperature, bias instability) is not a '
              'function of [rate, time]. We do not have the authors\' records.', '']
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.exit(main())
