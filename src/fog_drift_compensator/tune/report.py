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


def _completed(study) -> list:
    from optuna.trial import TrialState

    return [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]


def history_fig(study, metrics: list[str], base_score: list[float] | None = None,
                base_label: str = 'base values'):
    """The optimisation history: every completed trial's scores, the best so far and the
    base values' score (dashed, ``base_label``) per metric, over the trial number (integer
    ticks)."""
    from matplotlib.ticker import MaxNLocator

    from fog_drift_compensator.report.plots import pyplot
    from fog_drift_compensator.tune.metrics import metric_label

    plt = pyplot()
    done = _completed(study)
    fig, axs = plt.subplots(len(metrics), 1, figsize=(7, 2.6 * len(metrics) + 0.6),
                            squeeze=False, sharex=True)
    for i, m in enumerate(metrics):
        ax = axs[i, 0]
        x = [t.number for t in done]
        y = [t.values[i] for t in done]
        ax.plot(x, y, 'o', ms=3, label='trial')
        if y:
            ax.plot(x, np.minimum.accumulate(y), '-', label='best so far')
        if base_score is not None and np.isfinite(base_score[i]):
            ax.axhline(base_score[i], ls='--', color='0.4', lw=1, label=base_label)
        ax.set_ylabel(metric_label(m))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axs[-1, 0].set_xlabel('trial number')
    fig.suptitle('Optimisation history')
    fig.tight_layout()
    return fig


def _history_png(study, metrics, path, base_score=None, base_label='base values') -> None:
    from fog_drift_compensator.report.plots import save_fig

    save_fig(history_fig(study, metrics, base_score, base_label), path)


def importance_or_why(study, metrics: list[str]) -> tuple[dict, str]:
    """Optuna's parameter importance of the first metric, or ``({}, why not)``: fewer than
    two completed trials, or scores that do not differ beyond numerical noise (then any
    importance is fitted to float rounding and would credit a parameter at random)."""
    import warnings

    import optuna

    from fog_drift_compensator.tune.metrics import METRIC_UNITS
    from fog_drift_compensator.tune.study import same_score

    done = _completed(study)
    if len(done) < 2:
        return {}, f'not computed: {len(done)} completed trial(s), at least 2 are needed'
    v = [t.values[0] for t in done]
    if all(same_score(x, v[0]) for x in v):
        return {}, (f'not computed: all {len(done)} completed trials scored {metrics[0]} '
                    f'{v[0]:.6g} {METRIC_UNITS[metrics[0]]} (spread {max(v) - min(v):.2g}, '
                    'numerical noise): the searched parameters do not change the score on '
                    'these bags, so no parameter is more important than another')
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            imp = optuna.importance.get_param_importances(
                study, target=(lambda t: t.values[0]) if len(metrics) > 1 else None)
    except (RuntimeError, ValueError, ImportError, ZeroDivisionError) as err:
        return {}, f'not computed: {" ".join(str(err).split()) or type(err).__name__}'
    return dict(imp), ''


def _importance_png(imp: dict, metrics, path) -> None:
    from fog_drift_compensator.report.plots import pyplot, save_fig

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 0.4 * max(3, len(imp)) + 1))
    names = list(imp)[::-1]
    ax.barh(names, [imp[n] for n in names])
    ax.set_xlabel(f'importance for {metrics[0]} (fraction of 1, optuna.importance, default '
                  'evaluator)')
    ax.set_ylabel('parameter')
    fig.tight_layout()
    save_fig(fig, path)


def _pareto_png(study, metrics, path) -> None:
    from fog_drift_compensator.report.plots import pyplot, save_fig
    from fog_drift_compensator.tune.metrics import metric_label

    plt = pyplot()
    done = _completed(study)
    front = {t.number for t in study.best_trials}
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for on, style, lab in ((False, 'o', 'trial'), (True, 's', 'Pareto front')):
        pts = [t.values for t in done if (t.number in front) == on]
        if pts:
            a = np.array(pts)
            ax.plot(a[:, 0], a[:, 1], style, ms=4 if not on else 6, label=lab)
    ax.set_xlabel(metric_label(metrics[0]))
    ax.set_ylabel(metric_label(metrics[1]))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_fig(fig, path)


def trials_csv(study, metrics) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    trials = study.get_trials(deepcopy=False)
    names = sorted({k for t in trials for k in t.params})
    from fog_drift_compensator.tune.metrics import metric_column

    w.writerow(['trial', 'state', *(metric_column(m) for m in metrics), *names, 'note'])
    for t in trials:
        vals = list(t.values) if t.values else [''] * len(metrics)
        w.writerow([t.number, t.state.name, *vals, *(t.params.get(n, '') for n in names),
                    t.user_attrs.get('why', '')])
    return buf.getvalue()


def write_report(out_dir, study, metrics, rows, best, tuned: dict, opts,
                 base_score: list[float] | None = None, kept: bool = False,
                 base_name: str = 'the defaults') -> list[Path]:
    """Write trials.csv, compare.csv, history.png, importance.png (pareto.png) and index.md.

    ``best`` is the study's chosen trial and ``tuned`` its values; ``base_score`` is the
    base values' score on the tuning bags and ``kept`` says that best.yaml holds the base
    values because no trial beat them (the report's "tuned" columns are then the best
    trial's, not written). importance.png only when the trials' scores differ beyond
    numerical noise (index.md says why not otherwise; an older one is removed).
    """
    from fog_drift_compensator.fileio import atomic_write_text
    from fog_drift_compensator.tune.metrics import metric_column, metric_label
    from fog_drift_compensator.tune.study import _compare_table

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(d / 'trials.csv', trials_csv(study, metrics), 'report')]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    cols = ['set', 'bag'] + [f'{m}_{k}' for m in metrics for k in ('default', 'tuned')]
    w.writerow(['set', 'bag'] + [f'{metric_column(m)}_{k}' for m in metrics
                                 for k in ('default', 'tuned')] + ['error'])
    for r in rows:
        w.writerow([r.get(c, '') for c in cols] + [r.get('error') or ''])
    files.append(atomic_write_text(d / 'compare.csv', buf.getvalue(), 'report'))
    _history_png(study, metrics, d / 'history.png', base_score, base_name.removeprefix('the '))
    imp, no_imp = importance_or_why(study, metrics)
    if imp:
        _importance_png(imp, metrics, d / 'importance.png')
    else:
        (d / 'importance.png').unlink(missing_ok=True)  # of an earlier run: not this one's
    if len(metrics) > 1:
        _pareto_png(study, metrics, d / 'pareto.png')

    def med(set_name: str, m: str, k: str) -> float:
        v = [r.get(f'{m}_{k}') for r in rows if r['set'] == set_name and not r.get('error')]
        v = [x for x in v if x is not None and np.isfinite(x)]
        return float(np.median(v)) if v else float('nan')

    scores = ', '.join(f'{m} {v:.4g}' for m, v in zip(metrics, best.values, strict=True))
    lines: list[Any] = [
        '# fogdc tune report', '',
        f'Study `{opts.study}`, {len(study.trials)} trials, metric(s): {", ".join(metrics)} '
        '(lower is better; a trial scores the mean over the tuning bags).', '']
    if base_score is not None:
        lines += [f'{base_name[0].upper()}{base_name[1:]} on the tuning bags: '
                  + ', '.join(f'{metric_label(m)} {v:.4g}'
                              for m, v in zip(metrics, base_score, strict=True)) + '.', '']
    if kept:
        lines += [f'**No trial beat {base_name}**: the best trial, {best.number} ({scores}), '
                  f'scores no better on {metrics[0]}, so best.yaml holds {base_name}, not '
                  'tuned values. The "tuned" columns below are that best trial\'s values '
                  '(not written).', '',
                  '## Best trial\'s parameters (not written)', '']
    else:
        lines += [f'Chosen: trial {best.number} ({scores})'
                  + (' (Pareto front, lowest first metric)' if len(metrics) > 1 else '')
                  + '.', '', '## Tuned parameters', '']
    lines += ['| parameter | value |', '|---|---|',
              *(f'| {k} | {v} |' for k, v in tuned.items()), '',
              '## Defaults vs tuned (median over bags)', '',
              '| set | metric | default | tuned |', '|---|---|---|---|']
    for s in ('tuning', 'holdout'):
        if any(r['set'] == s for r in rows):
            for m in metrics:
                lines.append(f'| {s} | {metric_label(m)} | {med(s, m, "default"):.4g} | '
                             f'{med(s, m, "tuned"):.4g} |')
    lines += ['', 'The holdout bags were never used to choose the parameters.', '',
              '## Per bag', '', _compare_table(rows, metrics), '',
              '## Plots', '', '![history](history.png)', '']
    if imp:
        lines += ['![importance](importance.png)', '']
    else:
        lines += [f'Parameter importance: {no_imp}.', '']
    if len(metrics) > 1:
        lines += ['![pareto](pareto.png)', '']
    lines += ['All trials: [trials.csv](trials.csv); per bag: [compare.csv](compare.csv).', '']
    files.append(atomic_write_text(d / 'index.md', '\n'.join(lines), 'report'))
    return files
