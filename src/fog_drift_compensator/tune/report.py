"""``fogdc tune --report DIR``: trials table, optimisation history, importance, Pareto front,
defaults vs tuned per bag on the tuning and holdout sets, and a Markdown page."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np


def default_vs_tuned(bag: str, default: dict, tuned: dict, metrics: list[str]) -> dict:
    """One bag scored with both parameter sets (``<metric>_default`` / ``_tuned``)."""
    from fog_drift_compensator.tune.metrics import evaluate_bag

    d = evaluate_bag(bag, default, metrics)
    t = evaluate_bag(bag, tuned, metrics)
    return {**{f'{m}_default': d[m] for m in metrics}, **{f'{m}_tuned': t[m] for m in metrics}}


def compare(bags: list[str], holdout: list[str], default: dict, tuned: dict,
            metrics: list[str], opts) -> list[dict]:
    """Per bag (tuning then holdout): every metric with the base values and the tuned ones."""
    from fog_drift_compensator import fleet

    allb = list(bags) + list(holdout)
    rows = fleet.map_bags(default_vs_tuned, allb, default, tuned, metrics, jobs=opts.jobs,
                          scheduler=opts.scheduler)
    out = []
    for r in rows:
        out.append({'set': 'holdout' if r.bag in holdout else 'tuning', 'bag': r.bag,
                    'error': r.error, **r.values})
    return out


def _history_png(study, metrics, path) -> None:
    from optuna.trial import TrialState

    from fog_drift_compensator.report.plots import pyplot, save_fig

    plt = pyplot()
    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    fig, axs = plt.subplots(len(metrics), 1, figsize=(7, 2.6 * len(metrics)), squeeze=False)
    for i, m in enumerate(metrics):
        ax = axs[i, 0]
        x = [t.number for t in done]
        y = [t.values[i] for t in done]
        ax.plot(x, y, 'o', ms=3, label='trial')
        if y:
            ax.plot(x, np.minimum.accumulate(y), '-', label='best so far')
        ax.set_ylabel(m)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axs[-1, 0].set_xlabel('trial')
    fig.suptitle('Optimisation history')
    save_fig(fig, path)


def _importance_png(study, metrics, path) -> dict:
    import warnings

    import optuna

    from fog_drift_compensator.report.plots import pyplot, save_fig

    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            imp = optuna.importance.get_param_importances(
                study, target=(lambda t: t.values[0]) if len(metrics) > 1 else None)
    except (RuntimeError, ValueError, ImportError, ZeroDivisionError):
        return {}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 0.4 * max(3, len(imp)) + 1))
    names = list(imp)[::-1]
    ax.barh(names, [imp[n] for n in names])
    ax.set_xlabel(f'importance for {metrics[0]} (optuna.importance, default evaluator)')
    fig.tight_layout()
    save_fig(fig, path)
    return dict(imp)


def _pareto_png(study, metrics, path) -> None:
    from optuna.trial import TrialState

    from fog_drift_compensator.report.plots import pyplot, save_fig

    plt = pyplot()
    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    front = {t.number for t in study.best_trials}
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for on, style, lab in ((False, 'o', 'trial'), (True, 's', 'Pareto front')):
        pts = [t.values for t in done if (t.number in front) == on]
        if pts:
            a = np.array(pts)
            ax.plot(a[:, 0], a[:, 1], style, ms=4 if not on else 6, label=lab)
    ax.set_xlabel(metrics[0])
    ax.set_ylabel(metrics[1])
    ax.grid(alpha=0.3)
    ax.legend()
    save_fig(fig, path)


def trials_csv(study, metrics) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    trials = study.get_trials(deepcopy=False)
    names = sorted({k for t in trials for k in t.params})
    w.writerow(['trial', 'state', *metrics, *names, 'note'])
    for t in trials:
        vals = list(t.values) if t.values else [''] * len(metrics)
        w.writerow([t.number, t.state.name, *vals, *(t.params.get(n, '') for n in names),
                    t.user_attrs.get('why', '')])
    return buf.getvalue()


def write_report(out_dir, study, metrics, rows, best, tuned: dict, opts) -> list[Path]:
    """Write trials.csv, compare.csv, history.png, importance.png (pareto.png) and index.md."""
    from fog_drift_compensator.fileio import atomic_write_text
    from fog_drift_compensator.tune.study import _compare_table

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(d / 'trials.csv', trials_csv(study, metrics), 'report')]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    cols = ['set', 'bag'] + [f'{m}_{k}' for m in metrics for k in ('default', 'tuned')]
    w.writerow(cols + ['error'])
    for r in rows:
        w.writerow([r.get(c, '') for c in cols] + [r.get('error') or ''])
    files.append(atomic_write_text(d / 'compare.csv', buf.getvalue(), 'report'))
    _history_png(study, metrics, d / 'history.png')
    imp = _importance_png(study, metrics, d / 'importance.png')
    if len(metrics) > 1:
        _pareto_png(study, metrics, d / 'pareto.png')

    def med(set_name: str, m: str, k: str) -> float:
        v = [r.get(f'{m}_{k}') for r in rows if r['set'] == set_name and not r.get('error')]
        v = [x for x in v if x is not None and np.isfinite(x)]
        return float(np.median(v)) if v else float('nan')

    lines: list[Any] = [
        '# fogdc tune report', '',
        f'Study `{opts.study}`, {len(study.trials)} trials, metric(s): {", ".join(metrics)} '
        '(lower is better; a trial scores the mean over the tuning bags). Chosen: trial '
        f'{best.number}'
        + (' (Pareto front, lowest first metric)' if len(metrics) > 1 else '') + '.', '',
        '## Tuned parameters', '', '| parameter | value |', '|---|---|',
        *(f'| {k} | {v} |' for k, v in tuned.items()), '',
        '## Defaults vs tuned (median over bags)', '',
        '| set | metric | default | tuned |', '|---|---|---|---|',
    ]
    for s in ('tuning', 'holdout'):
        if any(r['set'] == s for r in rows):
            for m in metrics:
                lines.append(f'| {s} | {m} | {med(s, m, "default"):.4g} | '
                             f'{med(s, m, "tuned"):.4g} |')
    lines += ['', 'The holdout bags were never used to choose the parameters.', '',
              '## Per bag', '', _compare_table(rows, metrics), '',
              '## Plots', '', '![history](history.png)', '']
    if imp:
        lines += ['![importance](importance.png)', '']
    if len(metrics) > 1:
        lines += ['![pareto](pareto.png)', '']
    lines += ['All trials: [trials.csv](trials.csv); per bag: [compare.csv](compare.csv).', '']
    files.append(atomic_write_text(d / 'index.md', '\n'.join(lines), 'report'))
    return files
