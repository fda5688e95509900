"""Model and show: the sim model with the added terms, re-simulated and scored held out.

``updated_model`` adds (or corrects) the found terms in the ``{axis: {effect: params}}``
model; ``resimulate`` simulates the deterministic part of the model fitted on fold A only
on the real recording's context and scores the residual on the held-out fold B blocks
(before: the original sim model; after: the corrected one), and compares the ADEV of a
full re-simulation with the real errors.
"""

from __future__ import annotations

import copy

import numpy as np

from fog_drift_compensator.diagnose import stats
from fog_drift_compensator.diagnose.bags import split_model
from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.fileio import atomic_write_text, to_plain
from fog_drift_compensator.frames import AXES


def updated_model(base: dict | None, findings: list[dict], key: str = 'parameters') -> dict:
    """``base`` model plus the findings (their parameters are totals: sim value + fit).

    ``key='_params_fold_a'`` uses the fold-A fits (for the held-out re-simulation).
    """
    model = copy.deepcopy(base) if base else {}
    for f in findings:
        params = f.get(key) or f['parameters']
        model.setdefault(f['axis'], {})
        if model[f['axis']] is None:
            model[f['axis']] = {}
        model[f['axis']][f['effect']] = {k: (float(v) if isinstance(v, (int, float, np.floating))
                                             else v) for k, v in params.items()}
    return model


def _config_with_model(config: dict | None, model: dict) -> dict:
    """The sim config (``config/sim/README.md`` format) with ``effects`` = ``model``."""
    if config is None:
        return {'description': 'fogdc diagnose: found terms only (no sim config given); '
                               'add rate_hz, duration_s and scenario to simulate it',
                'effects': model}
    out = copy.deepcopy(config)
    out['effects'] = model
    desc = out.get('description') or ''
    out['description'] = (desc + ' + ' if desc else '') + 'terms found by fogdc diagnose'
    return out


def write_model_out(path, pair: DiagnosisPair, findings: list[dict]) -> dict:
    """Write the corrected sim config as YAML (temp file + os.replace); returns it."""
    import yaml

    config = _config_with_model(pair.sim_config, updated_model(pair.sim_model, findings))
    header = ('# fogdc diagnose --model-out: the simulation model with the terms the '
              'diagnosis found\n')
    atomic_write_text(path, header + yaml.safe_dump(to_plain(config), sort_keys=False),
                      what='--model-out')
    return config


def resimulate(pair: DiagnosisPair, per_axis: dict, ctx, seed: int = 1) -> dict:
    """Before/after of a re-simulation on the held-out fold B (needs the simulator).

    Parameters
    ----------
    pair : the pair that was diagnosed (its ``sim_model`` is "before").
    per_axis : ``AxisDiagnosis`` per axis (findings with their fold-A parameters).
    ctx : the :class:`SimContext` of the real recording.
    """
    from fog_drift_compensator.sim import simulate_model

    raw = [f for a in per_axis.values() for f in a.findings]
    before_model = pair.sim_model or {}
    after_model = updated_model(before_model, raw, key='_params_fold_a')
    rng = np.random.default_rng(seed)
    out: dict = {'metric': 'held_out_block_residual_rms_dph', 'held_out': True,
                 'fit_on': 'fold A (even blocks)', 'scored_on': 'fold B (odd blocks)',
                 'axes': {}}
    det_b, _ = split_model(before_model)
    det_a, _ = split_model(after_model)
    ref_b = np.asarray(simulate_model(det_b, ctx, rng).measured_dph)
    ref_a = np.asarray(simulate_model(det_a, ctx, rng).measured_dph)
    full_a = np.asarray(simulate_model(after_model, ctx, rng).measured_dph)
    full_b = np.asarray(simulate_model(before_model, ctx, rng).measured_dph)
    true = np.asarray(ctx.true_rate_dph)
    for axis, diag in per_axis.items():
        i = AXES.index(axis)
        m = diag.plots['block_m']
        rows = diag.plots['fold_b_rows']
        yb = stats.block_mean(pair.real_dph[:, i] - ref_b[:, i], m)[rows]
        ya = stats.block_mean(pair.real_dph[:, i] - ref_a[:, i], m)[rows]
        entry = {'before': float(np.sqrt(np.mean(yb ** 2))),
                 'after': float(np.sqrt(np.mean(ya ** 2)))}
        if pair.real_error_dph is not None:
            ar = stats.oadev(pair.real_error_dph[:, i], pair.rate_hz)
            ab = stats.oadev(full_b[:, i] - true[:, i], pair.rate_hz, ms=None)
            aa = stats.oadev(full_a[:, i] - true[:, i], pair.rate_hz, ms=None)
            k = min(ar.tau_s.size, ab.tau_s.size, aa.tau_s.size)
            entry['adev_log_rms_error_before'] = float(np.sqrt(np.mean(
                np.log(ar.adev[:k] / ab.adev[:k]) ** 2)))
            entry['adev_log_rms_error_after'] = float(np.sqrt(np.mean(
                np.log(ar.adev[:k] / aa.adev[:k]) ** 2)))
            # the plot's real and sim curves are the noise left by the deterministic fit:
            # the re-simulated model's noise beside them (its full error, above, holds the
            # deterministic terms too)
            diag.plots['adev_after'] = stats.oadev(full_a[:, i] - ref_a[:, i], pair.rate_hz,
                                                   ms=None)
        diag.plots['resim_fold_b'] = (yb, ya)
        out['axes'][axis] = entry
    return out
