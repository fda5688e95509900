"""``fogdc diagnose --report DIR``: a Markdown page with PNG plots (matplotlib, Agg backend).

Plots read the result objects of the diagnosis; nothing is recomputed here except the
Welch PSDs of the residual before/after the fitted terms.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fog_drift_compensator.analysis.psd import welch_psd
from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import atomic_write_text
from fog_drift_compensator.frames import AXES
from fog_drift_compensator.report.plots import pyplot as _plt
from fog_drift_compensator.report.plots import save_fig


def _log_binned(f: np.ndarray, p: np.ndarray, per_decade: int = 20):
    """A PSD averaged in log-spaced frequency bins (``per_decade`` per decade; the zero
    frequency left out): the long segments keep the lowest frequencies, the bins average
    the scatter of the many high ones."""
    keep = f > 0
    f, p = f[keep], p[keep]
    if f.size < 2:
        return f, p
    edges = np.logspace(np.log10(f[0]), np.log10(f[-1]) + 1e-9,
                        max(2, int(np.log10(f[-1] / f[0]) * per_decade) + 2))
    idx = np.digitize(f, edges)
    counts = np.bincount(idx)
    used = np.flatnonzero(counts)
    fb = np.bincount(idx, weights=f)[used] / counts[used]
    pb = np.bincount(idx, weights=p)[used] / counts[used]
    return fb, pb


def _adev_plot(ax, a, label, color):
    ax.loglog(a.tau_s, a.adev, color=color, label=label)
    ax.fill_between(a.tau_s, a.ci_low, a.ci_high, color=color, alpha=0.2)


def write_report(directory, result: dict, per_axis: dict, pair: DiagnosisPair,
                 title: str = 'fogdc diagnose') -> Path:
    """Write ``DIR/report.md`` and its PNGs; returns the page path."""
    out = Path(directory)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f'cannot create report directory {out}: {err}') from err
    plt = _plt()
    lines = [f'# {title}', '', f'Verdict: **{result["verdict"]}**', '']
    if result['findings']:
        lines += ['## Findings (strongest first)', '',
                  '| axis | effect | parameters | evidence | held-out improvement |',
                  '| --- | --- | --- | --- | --- |']
        for f in result['findings']:
            par = ', '.join(f'{k}={_fmt(v)}' for k, v in f['parameters'].items())
            ev = f['evidence']
            imp = f['improvement']
            lines.append(f'| {f["axis"]} | `{f["effect"]}` | {par} | {ev["statistic"]} = '
                         f'{_fmt(ev["value"])}, p = {_fmt(ev["p_value"])} | {imp["metric"]}: '
                         f'{_fmt(imp["before"])} → {_fmt(imp["after"])} |')
        lines.append('')
    if result['not_identifiable']:
        lines += ['## Not identifiable', '']
        for d in result['not_identifiable']:
            lines.append(f'- axis {d["axis"]}: {", ".join(d["effects"])} — {d["why"]}')
        lines.append('')
    if result.get('negligible'):
        lines += ['## Negligible (significant, below the practical size threshold)', '']
        for f in result['negligible']:
            size = f['size']
            par = ', '.join(f'{k}={_fmt(v)}' for k, v in f['parameters'].items())
            lines.append(f'- axis {f["axis"]}: `{f["effect"]}` ({par}) — size '
                         f'{100 * size["relative"]:+.2f} % < {100 * size["threshold"]:g} % '
                         f'({size["basis"]})')
        lines.append('')
    if 'resimulation' in result:
        lines += ['## Re-simulation (fit on fold A, scored on held-out fold B)', '',
                  '```json', json.dumps(result['resimulation'], indent=1), '```', '']
    for axis in AXES:
        if axis not in per_axis:
            continue
        diag = per_axis[axis]
        i = AXES.index(axis)
        lines += [f'## Axis {axis}', '']
        cmp_ = result['compare'][axis]
        lines.append(f'Residual mean {_fmt(cmp_["residual_mean_dph"])} °/h, std '
                     f'{_fmt(cmp_["residual_std_dph"])} °/h; held-out block residual RMS '
                     f'{_fmt(cmp_["held_out_block_residual_rms_dph"]["before"])} → '
                     f'{_fmt(cmp_["held_out_block_residual_rms_dph"]["after"])} °/h '
                     f'(blocks {_fmt(cmp_["block_s"])} s).')
        if cmp_.get('adev_separated_tau_s'):
            lines.append(f'ADEV confidence intervals separate at τ (s): '
                         f'{cmp_["adev_separated_tau_s"]}.')
        lines.append('')
        # ADEV
        if 'adev_real' in diag.plots:
            fig, ax = plt.subplots(figsize=(6, 4))
            _adev_plot(ax, diag.plots['adev_real'], 'real', 'C0')
            _adev_plot(ax, diag.plots['adev_sim'], 'sim (before)', 'C1')
            if 'adev_after' in diag.plots:
                _adev_plot(ax, diag.plots['adev_after'], 'sim after (re-simulated noise)', 'C2')
            elif 'adev_model' in diag.plots:
                tau, ad = diag.plots['adev_model']
                ax.loglog(tau, ad, 'C2--', label='sim + fitted terms (model)')
            ax.set_xlabel('cluster time tau (s)')
            ax.set_ylabel('Allan deviation (deg/h)')
            ax.grid(True, which='both', alpha=0.3)
            ax.legend(loc='lower left')
            ax.set_title(f'axis {axis}: ADEV of the errors less the fitted terms (95 % CI)',
                         fontsize=10)
            name = f'adev_{axis}.png'
            fig.tight_layout()
            save_fig(fig, out / name, dpi=90)
            lines += [f'![ADEV {axis}]({name})', '']
        # PSD of the residual before / after
        e = pair.real_dph[:, i] - pair.ref_dph[:, i]
        after = e - diag.plots.get('det_full_dph', 0.0)
        # segments of half the record: the lowest frequency shown is 2 / T, so a slow term
        # found (a temperature of a few minutes' period) is in the plot
        seg = int(max(16, e.shape[0] // 2))
        psd1 = welch_psd(e, pair.rate_hz, nperseg=seg)
        psd2 = welch_psd(after, pair.rate_hz, nperseg=seg)
        f1, p1 = _log_binned(psd1.freq_hz, psd1.psd)
        f2, p2 = _log_binned(psd2.freq_hz, psd2.psd)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog(f1, p1, label='residual real − sim')
        ax.loglog(f2, p2, label='after the fitted terms', alpha=0.8)
        ax.set_xlabel('frequency (Hz)')
        ax.set_ylabel('PSD ((deg/h)^2/Hz)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='upper right')
        name = f'psd_{axis}.png'
        fig.tight_layout()
        save_fig(fig, out / name, dpi=90)
        lines += [f'![PSD {axis}]({name})', '']
        # residual vs time and vs the channel of each term
        tb = diag.plots['block_t_s']
        yb = diag.plots['block_residual_dph']
        terms = diag.plots.get('terms', [])
        fig, axs = plt.subplots(1, 1 + min(len(terms), 2), figsize=(5 * (1 + min(len(terms),
                                                                              2)), 3.6))
        axs = np.atleast_1d(axs)
        axs[0].plot(tb, yb, lw=0.5, label='block residual')
        for eff, _ch, contrib in terms:
            axs[0].plot(tb, contrib, lw=1.2, label=eff)
        axs[0].set_xlabel('time (s)')
        axs[0].set_ylabel('block residual (deg/h)')
        axs[0].legend(fontsize=7, loc='upper right')
        for ax, (eff, ch, contrib) in zip(axs[1:], terms[:2], strict=False):
            others = sum(c for e2, _, c in terms if e2 != eff) if len(terms) > 1 else 0.0
            ax.plot(contrib, yb - others, ',', alpha=0.5)
            lim = [float(np.min(contrib)), float(np.max(contrib))]
            ax.plot(lim, lim, 'k-', lw=1)
            ax.set_xlabel(f'fitted {eff} (deg/h; channel {ch})')
            ax.set_ylabel('residual minus other terms (deg/h)')
        name = f'residual_{axis}.png'
        fig.tight_layout()
        save_fig(fig, out / name, dpi=90)
        lines += [f'![residual {axis}]({name})', '']
        corr = list(cmp_['channel_correlation'].items())[:5]
        if corr:
            lines.append('Residual correlation with the channels: '
                         + ', '.join(f'{k} {v:+.2f}' for k, v in corr) + '.')
            lines.append('')
    if result.get('notes'):
        lines += ['## Notes', ''] + [f'- {n}' for n in result['notes']] + ['']
    page = out / 'report.md'
    atomic_write_text(page, '\n'.join(lines) + '\n', what='report page')
    return page


def _fmt(v):
    if isinstance(v, str):
        return v
    if v is None:
        return '—'
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if v == 0 or 1e-3 <= abs(v) < 1e5:
        return f'{v:.4g}'
    return f'{v:.3e}'
