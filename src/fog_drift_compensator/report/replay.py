"""The ``fogdc replay --report`` page: report dict, ``report.json`` and the PNG plots.

:func:`build_report` turns a ``collect=True`` replay (:class:`~fog_drift_compensator.replay.
ReplayResult`) into a dict with units in every key, from the analysis layer (Allan deviation
``analysis.allan``, strapdown and heading error ``analysis.attitude``);
:func:`write_report` writes it (strict JSON) and its figures atomically; :func:`summary_table`
is the text printed on stdout.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fog_drift_compensator.analysis.allan import allan_deviation_columns
from fog_drift_compensator.analysis.attitude import block_mean, heading_error_deg, rms, strapdown
from fog_drift_compensator.errors import FogDriftError
from fog_drift_compensator.fileio import write_json
from fog_drift_compensator.frames import AXES, DPH_PER_RADPS
from fog_drift_compensator.report.plots import AXIS_COLORS, pyplot, save_fig

if TYPE_CHECKING:
    from fog_drift_compensator.replay import ReplayResult

__all__ = ['TRUTH_DRIFT_TOPIC', 'TRUTH_RATE_TOPIC', 'build_report', 'read_truth',
           'summary_table', 'write_report']

TRUTH_RATE_TOPIC = '/truth/angular_velocity'
TRUTH_DRIFT_TOPIC = '/truth/drift'

#: Resolution of the report figures, dots per inch.
DPI = 110


def build_report(result: ReplayResult, in_path: str | os.PathLike[str],
                 truth: dict | None = None) -> dict:
    """Report dict (units in every key) from a ``collect=True`` replay.

    Identification error (seed paper section 5): d = the compensator's own training target
    (sliding-window wavelet denoising, eq. 1, of the measured rate minus the truth rate
    when ``/truth/angular_velocity`` is present) and y = the WNN drift estimate (eq. 4), over
    the samples that have a target after warm-up: ``ratio_rms_pct`` = RMS(y - d) / RMS(d)
    (the paper's figure) and ``offset_free_pct`` = RMS(y - d) / std(d).

    Only the axes that carried a gyro on every sample (``result.report_axes``, from the
    replay's ``gyro_axes`` rule) are analysed: the per-axis figures of the others are NaN
    (``null`` in report.json), a note says why, and the plots leave them out.
    """
    s = result.series
    if s is None:
        raise FogDriftError('build_report needs a replay run with collect=True')
    from fog_drift_compensator.denoise.streaming import StreamingDenoiser

    cfg = result.config
    st = s['stamp_ns']
    n = st.shape[0]
    # the record's time: the stamps' steps, a backward one (a clock reset, a bag loop: a
    # new clock epoch for the compensator) counted as one nominal step, so that the time
    # runs on across it (duration, plots, the strapdown) instead of starting again
    dt = np.diff(st) * 1e-9
    back = np.flatnonzero(dt <= 0)
    rate_hz = float(1.0 / np.median(dt[dt > 0])) if np.any(dt > 0) else float('nan')
    if back.size:
        dt[back] = 1.0 / rate_hz if np.isfinite(rate_hz) else 0.0
    t = np.concatenate([[0.0], np.cumsum(dt)]) if n else np.zeros(0)
    gyro, drift, corr = s['gyro_radps'], s['drift_radps'], s['corrected_radps']
    truth = truth or {}
    truth_rate = truth.get('rate')
    truth_drift = truth.get('drift')
    src = gyro - truth_rate if truth_rate is not None else gyro
    den = StreamingDenoiser(cfg.window_size, cfg.window_hop, cfg.window_lag, 3, cfg.wavelet,
                            cfg.decomposition_level, cfg.threshold_mode)
    _, idx, val = den.push(src)
    target = np.full((n, 3), np.nan)
    if idx.size:
        target[idx.reshape(-1)] = val.reshape(-1, 3)
    warm = cfg.window_size + cfg.window_hop + cfg.window_lag
    sel = np.isfinite(target[:, 0]) & (np.arange(n) >= warm)
    rep: dict = {
        'input_bag': str(in_path),
        'imu_topic': result.imu_topic,
        'temperature_topic': result.temperature_topic,
        'messages_in': int(result.n_input),
        'messages_out': int(result.n_valid),
        'duration_s': float(t[-1]) if n else 0.0,
        'rate_hz': rate_hz,
        'replay_elapsed_s': float(result.elapsed_s),
        'compensator_stats': result.stats,
        'config': cfg.to_params(),
        'notes': list(result.warnings),
    }
    if back.size:
        rep['notes'].append(
            f'report: the header stamps jump back {back.size} time(s) (a clock reset or a bag '
            'loop): the report\'s time runs on across each jump (at '
            + ', '.join(f'{t[i + 1]:.1f}' for i in back[:5]) + (' ...' if back.size > 5 else '')
            + ' s, marked in the plots)')
    analysed = tuple(getattr(result, 'report_axes', AXES))
    out_cols = [j for j, a in enumerate(AXES) if a not in analysed]
    status = dict(getattr(result, 'axis_status', {}) or {})
    rep['gyro_axes'] = {'setting': str(getattr(result, 'gyro_axes', 'auto')),
                        'axes': list(AXES),
                        'status': [status.get(a, 'gyro') for a in AXES],
                        'analysed': list(analysed)}
    if out_cols:
        left = ', '.join(f'{AXES[j]} ({status.get(AXES[j], "passed through")})'
                         for j in out_cols)
        rep['notes'].append(f'report: axis {left} left out of the figures and plots '
                            '(passed through unchanged on some or all samples): its '
                            'per-axis values are null')
        target[:, out_cols] = np.nan

    def blank(a):  # per-axis (..., 3) arrays: NaN on the axes left out
        a = np.array(a, dtype=np.float64, copy=True)
        if out_cols:
            a[..., out_cols] = np.nan
        return a
    rep['training_residual_dph'] = (blank(result.training_residual_radps)
                                    * DPH_PER_RADPS).tolist()
    rep['training_fraction'] = float(np.mean(s['training'])) if n else 0.0
    if np.any(sel) and analysed:
        d, y = target[sel], drift[sel]
        e = y - d
        rep['identification_error'] = {
            'axes': list(AXES),
            'ratio_rms_pct': (100 * rms(e) / rms(d)).tolist(),
            'offset_free_pct': (100 * rms(e) / np.std(d, axis=0)).tolist(),
            'rms_error_dph': (rms(e) * DPH_PER_RADPS).tolist(),
            'target_rms_dph': (rms(d) * DPH_PER_RADPS).tolist(),
            'target_std_dph': (np.std(d, axis=0) * DPH_PER_RADPS).tolist(),
            'samples': int(np.count_nonzero(sel)),
            'evaluated_from_s': float(t[np.flatnonzero(sel)[0]]),
        }
    # Allan deviation, raw vs corrected (of the error vs truth when the truth rate is known)
    if n > 16 and np.isfinite(rate_hz) and analysed:
        raw_e = gyro - truth_rate if truth_rate is not None else gyro
        cor_e = corr - truth_rate if truth_rate is not None else corr
        cols = [j for j in range(3) if j not in out_cols]

        def adev(x):  # the analysed columns only, NaN columns for the others
            tau_, *res = allan_deviation_columns(np.ascontiguousarray(x[:, cols]), rate_hz)
            full = []
            for r in res:
                r = np.asarray(r, dtype=np.float64)
                f = np.full((r.shape[0], 3), np.nan)
                f[:, cols] = r
                full.append(f)
            return (tau_, *full)
        tau, a_raw, lo_raw, hi_raw = adev(raw_e)
        _, a_cor, lo_cor, hi_cor = adev(cor_e)
        rep['allan'] = {
            'of': 'measured - truth' if truth_rate is not None else 'measured',
            'tau_s': np.asarray(tau).tolist(),
            'raw_adev_dph': (np.asarray(a_raw) * DPH_PER_RADPS).tolist(),
            'corrected_adev_dph': (np.asarray(a_cor) * DPH_PER_RADPS).tolist(),
            'raw_ci_low_dph': (lo_raw * DPH_PER_RADPS).tolist(),
            'raw_ci_high_dph': (hi_raw * DPH_PER_RADPS).tolist(),
            'corrected_ci_low_dph': (lo_cor * DPH_PER_RADPS).tolist(),
            'corrected_ci_high_dph': (hi_cor * DPH_PER_RADPS).tolist(),
            'raw_bias_instability_dph': (_colmin(a_raw) * DPH_PER_RADPS).tolist(),
            'corrected_bias_instability_dph': (_colmin(a_cor) * DPH_PER_RADPS).tolist(),
        }
    if truth_drift is not None or truth_rate is not None:
        m = max(1, int(round(rate_hz))) if np.isfinite(rate_hz) else 1  # 1 s blocks
        if truth_drift is not None:
            raw_err = truth_drift
            cor_err = drift - truth_drift
            how = 'drift estimate vs /truth/drift (raw: the true drift itself)'
        else:
            raw_err = block_mean(gyro - truth_rate, m)
            cor_err = block_mean(corr - truth_rate, m)
            how = '1 s means of (rate - /truth/angular_velocity)'
        sel2 = slice(warm, None) if truth_drift is not None else slice(warm // m + 1, None)
        rep['drift_rms_error_dph'] = {
            'how': how,
            'raw': (blank(rms(raw_err[sel2])) * DPH_PER_RADPS).tolist(),
            'corrected': (blank(rms(cor_err[sel2])) * DPH_PER_RADPS).tolist(),
        }
    if truth_rate is not None or truth_drift is not None:
        dts = np.concatenate([[0.0], dt])
        if truth_rate is not None:
            # gyro-only strapdown of the measured / corrected rates and of the true rate from
            # the same start; error rotation in the navigation frame, twist about the vertical
            q0 = result.first_orientation_xyzw
            how = ('strapdown of the rates vs of /truth/angular_velocity from '
                   + ('the first Imu orientation' if q0 is not None
                      else 'identity (initial z axis taken as vertical)')
                   + '; heading error = twist of the error rotation about the vertical')
            q0 = np.array([0.0, 0.0, 0.0, 1.0]) if q0 is None else q0
            q_true = strapdown(q0, truth_rate, dts)
            h_raw = heading_error_deg(strapdown(q0, gyro, dts), q_true)
            h_cor = heading_error_deg(strapdown(q0, corr, dts), q_true)
        else:
            assert truth_drift is not None  # (the enclosing test)
            how = 'integral of the z-axis drift error (z vertical, small angles)'
            h_raw = np.rad2deg(np.cumsum(truth_drift[:, 2] * dts))
            h_cor = np.rad2deg(np.cumsum((truth_drift[:, 2] - drift[:, 2]) * dts))
        k = max(1, n // 2000)
        rep['heading_error'] = {
            'how': how,
            'end_raw_deg': float(h_raw[-1]),
            'end_corrected_deg': float(h_cor[-1]),
            't_s': t[::k].tolist(),
            'raw_deg': h_raw[::k].tolist(),
            'corrected_deg': h_cor[::k].tolist(),
        }
    rep['_plot'] = {'t_s': t, 'jumps_s': t[back + 1], 'gyro': gyro, 'target': target,
                    'drift': drift,
                    'truth_drift': truth_drift, 'training': s['training'],
                    'source': src, 'source_is_drift': truth_rate is not None,
                    'analysed': analysed}
    return rep


def _colmin(a: np.ndarray) -> np.ndarray:
    """Minimum of each column, NaN for an all-NaN column (an axis left out)."""
    a = np.asarray(a, dtype=np.float64)
    out = np.full(a.shape[1], np.nan)
    have = np.any(np.isfinite(a), axis=0)
    if have.any():
        out[have] = np.nanmin(a[:, have], axis=0)
    return out


def read_truth(in_path: str | os.PathLike[str], stamp_ns: np.ndarray, topics: dict,
               log: bool = False) -> dict:
    """Truth rate / drift topics interpolated onto the Imu stamps (linear), when present;
    with ``log`` by their log times (the stamps replay used, ``--stamps``)."""
    from fog_drift_compensator.io.reader import read_bag

    want = [t for t in (TRUTH_RATE_TOPIC, TRUTH_DRIFT_TOPIC) if t in topics]
    if not want:
        return {}
    b = read_bag(in_path, want)
    out = {}
    for topic, key in ((TRUTH_RATE_TOPIC, 'rate'), (TRUTH_DRIFT_TOPIC, 'drift')):
        v = b.vector3.get(topic)
        if v is None or len(v) == 0:
            continue
        st = v.log_time_ns if log and v.log_time_ns is not None else v.stamp_ns
        o = np.argsort(st, kind='stable')
        ts = st[o].astype(np.float64)
        q = np.asarray(stamp_ns, dtype=np.float64)
        out[key] = np.column_stack([np.interp(q, ts, v.xyz[o, i]) for i in range(3)])
    return out


def write_report(rep: dict, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``report.json`` and the PNG plots into ``out_dir``; return the files written.

    Every file is written atomically (``fileio``); JSON is strict (non-finite -> null).
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise FogDriftError(f'cannot create report directory {str(out_dir)!r}: '
                            f'{err.strerror}') from err
    body = {k: v for k, v in rep.items() if not k.startswith('_')}
    files = [write_json(out_dir / 'report.json', body, indent=2, what='report')]
    plot = rep.get('_plot', {})
    if plot:
        files.append(save_fig(identification_figure(plot), out_dir / 'identification.png', DPI))
    if 'allan' in rep:
        files.append(save_fig(allan_figure(rep['allan']), out_dir / 'allan.png', DPI))
    if 'heading_error' in rep:
        files.append(save_fig(heading_figure(rep['heading_error']),
                              out_dir / 'heading_error.png', DPI))
    return files


def identification_figure(plot: dict):
    """Training source s = omega - known rate in the training phases (shaded), denoised
    target d there, WNN estimate y (and true drift) per axis, deg/h.

    The source is drawn only where the compensator trained: outside, the rate holds the
    motion (up to 10^5 deg/h) and would hide the drift. The known rate is the truth rate
    when the bag has one, else zero (a latitude's Earth rate is not subtracted here).
    """
    plt = pyplot()
    t = plot['t_s']
    if t.shape[0] < 2:  # nothing (or one sample) accepted: say so instead of empty axes
        fig, ax = plt.subplots(figsize=(9, 3))
        ax.text(0.5, 0.5, f'{t.shape[0]} sample(s) accepted by the compensator: nothing to '
                'show (see the warnings of the replay)', transform=ax.transAxes,
                ha='center', va='center', color='0.3')
        ax.set_axis_off()
        return fig
    k = max(1, t.shape[0] // 20000)
    train = np.asarray(plot.get('training', np.ones(t.shape[0], dtype=bool)), dtype=bool)
    src = plot.get('source', plot['gyro'])
    what = ('omega - truth rate' if plot.get('source_is_drift') else 'omega (no truth rate)')
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    analysed = plot.get('analysed', AXES)
    for ax_i, ax in enumerate(axs):
        if AXES[ax_i] not in analysed:  # no gyro on this axis (or dead part-way)
            ax.text(0.5, 0.5, f'axis {AXES[ax_i]}: no gyro (passed through), left out',
                    transform=ax.transAxes, ha='center', va='center', color='0.4')
            ax.set_ylabel(f'{AXES[ax_i]} (deg/h)')
            ax.set_yticks([])
            continue
        ax.fill_between(t[::k], 0, 1, where=train[::k], transform=ax.get_xaxis_transform(),
                        color='tab:green', alpha=0.12, lw=0, label='training phases')
        ax.plot(t[::k], np.where(train, src[:, ax_i], np.nan)[::k] * DPH_PER_RADPS, lw=0.4,
                color='0.6', label=f'training source {what}')
        ax.plot(t[::k], np.where(train, plot['target'][:, ax_i], np.nan)[::k]
                * DPH_PER_RADPS, lw=0.8, label='denoised target d')
        ax.plot(t[::k], plot['drift'][::k, ax_i] * DPH_PER_RADPS, lw=1.0,
                label='WNN estimate y')
        if plot.get('truth_drift') is not None:
            ax.plot(t[::k], plot['truth_drift'][::k, ax_i] * DPH_PER_RADPS, lw=0.8,
                    ls='--', label='true drift')
        ax.set_ylabel(f'{AXES[ax_i]} (deg/h)')
        ax.grid(alpha=0.3)
        for j, tj in enumerate(plot.get('jumps_s', ())):  # clock resets: new epochs
            ax.axvline(tj, color='tab:red', lw=0.8, ls=':',
                       label='stamps jump back (new clock epoch)' if j == 0 else None)
    shown = [ax for i, ax in enumerate(axs) if AXES[i] in analysed]
    if shown:
        shown[0].legend(loc='upper right', fontsize=7)
    axs[-1].set_xlabel('time (s)')
    fig.suptitle('Drift identification (cf. seed paper Fig. 5): training source in the '
                 'training phases')
    fig.tight_layout()
    return fig


def allan_figure(a: dict):
    """Allan deviation raw vs corrected per axis (the report's ``allan`` entry), deg/h."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    raw, cor = np.asarray(a['raw_adev_dph']), np.asarray(a['corrected_adev_dph'])
    for i, c in enumerate(AXIS_COLORS):
        if not np.any(np.isfinite(raw[:, i])):  # an axis left out (no gyro)
            continue
        ax.loglog(a['tau_s'], raw[:, i], color=c, ls='--', label=f'{AXES[i]} raw')
        ax.loglog(a['tau_s'], cor[:, i], color=c, label=f'{AXES[i]} corrected')
    ax.set_xlabel('tau (s)')
    ax.set_ylabel(f'Allan deviation of {a["of"]} (deg/h)')
    ax.grid(which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def heading_figure(h: dict):
    """Heading error raw vs corrected over time (the report's ``heading_error`` entry)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(h['t_s'], h['raw_deg'], label='raw')
    ax.plot(h['t_s'], h['corrected_deg'], label='corrected')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('heading error (deg)')
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def summary_table(rep: dict) -> str:
    """Plain-text summary of a report (stdout of ``fogdc replay --report``)."""
    rows = [('messages in / out', f'{rep["messages_in"]} / {rep["messages_out"]}'),
            ('duration_s', f'{rep["duration_s"]:.1f}'),
            ('rate_hz', f'{rep["rate_hz"]:.1f}'),
            ('compensator state', rep['compensator_stats']['state']),
            ('training fraction', f'{rep["training_fraction"]:.3f}')]

    def xyz(v, fmt='{:.3g}'):  # '-' for an axis left out (no gyro: null in the report)
        return ' / '.join('-' if x is None or not np.isfinite(x) else fmt.format(x)
                          for x in v)
    rows.append(('training residual (deg/h) x/y/z', xyz(rep['training_residual_dph'])))
    ie = rep.get('identification_error')
    if ie:
        # y = the drift estimate, d = the compensator's own denoised target (build_report)
        rows.append(('y vs own target d: RMS(y-d)/RMS(d) (%)',
                     xyz(ie['ratio_rms_pct'], '{:.2f}')))
        rows.append(('y vs own target d: RMS(y-d)/std(d) (%)',
                     xyz(ie['offset_free_pct'], '{:.1f}')))
    a = rep.get('allan')
    if a:
        rows.append(('ADEV min raw (deg/h)', xyz(a['raw_bias_instability_dph'])))
        rows.append(('ADEV min corrected (deg/h)', xyz(a['corrected_bias_instability_dph'])))
    dr = rep.get('drift_rms_error_dph')
    if dr:
        rows.append(('drift RMS error raw (deg/h)', xyz(dr['raw'])))
        rows.append(('drift RMS error corrected (deg/h)', xyz(dr['corrected'])))
    he = rep.get('heading_error')
    if he:
        rows.append(('heading error at end raw / corr (deg)',
                     f'{he["end_raw_deg"]:.3f} / {he["end_corrected_deg"]:.3f}'))
    w = max(len(r[0]) for r in rows)
    return '\n'.join(f'{k:<{w}}  {v}' for k, v in rows)

