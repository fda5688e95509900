"""Scores of one replayed bag (lower is better), with or without truth topics.

With truth (``/truth/drift`` or ``/truth/angular_velocity``, as ``fogdc replay --report``):

- ``drift_rms``: RMS over samples and axes of (drift estimate - true drift), deg/h, after
  warm-up (``report.replay.build_report``'s ``drift_rms_error_dph.corrected``). Rewards an
  estimate that follows the true drift; it cannot be fooled by the output alone, but it
  is only as honest as the truth (a simulator's drift model).
- ``heading_end``: |heading error| at the end of the bag, deg (gyro-only strapdown of the
  corrected rate vs the truth). Rewards a small *integrated* error: errors of opposite
  sign cancel, so one lucky bag can score well with a poor estimate; use it with
  ``heading_rms`` or on many bags.
- ``heading_rms``: RMS of the heading error over the bag, deg.

Without truth (real recordings):

- ``rest_rate``: the corrected rate at rest phases found by a fixed detector on the raw
  gyro (1 s blocks whose std is below 3x the 10th percentile of all blocks and whose
  |mean| is below 0.02 rad/s, the MEMS preset: a steady turn slower than 1.1 deg/s passes
  as rest), only phases starting after the first third of the bag, and
  only their first D + H samples (``window_lag`` + ``window_hop``): the model has no
  training target from that rest phase yet, so these samples are a *prediction* from
  earlier evidence. Score: RMS over phases and axes of the mean corrected rate, deg/h,
  minus the Earth rate in the sensor frame when ``latitude_deg`` is set and the bag
  carries an orientation (the first one: right only if the attitude at rest is the same).
  The detector does not depend on the tuned parameters, so a trial cannot choose where
  it is scored. How it can be fooled: it rewards whatever the output is at rest onsets,
  so a model that tracks the last rest phase (short memory, high forgetting) and a
  setting that never trains (corrected = raw at a small-bias sensor) can both score well
  while doing badly in motion; with ``latitude_deg`` unset, the Earth rate counts as
  error (it is the floor of the score); few rest phases give a noisy score.
- ``allan_100s``: corrected Allan deviation at tau = 100 s (nearest computed tau), mean
  over axes, deg/h. Rewards low long-term instability of the output; it is fooled by a
  correction that removes the sensor's real slow motion (a turning vehicle) and is blind
  to a constant offset.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import DPH_PER_RADPS, EARTH_RATE_RADPS

TRUTH_METRICS = ('drift_rms', 'heading_end', 'heading_rms')
NO_TRUTH_METRICS = ('rest_rate', 'allan_100s')
METRICS = TRUTH_METRICS + NO_TRUTH_METRICS
#: Unit of each metric (plot labels, report tables).
METRIC_UNITS = {'drift_rms': 'deg/h', 'heading_end': 'deg', 'heading_rms': 'deg',
                'rest_rate': 'deg/h', 'allan_100s': 'deg/h'}

#: Rest detector of ``rest_rate``: block length (s), std factor, |mean| bound (rad/s).
REST_BLOCK_S = 1.0
REST_STD_FACTOR = 3.0
REST_MEAN_MAX_RADPS = 0.02  # GRADE_PRESETS['mems']['gyro_max_radps']: MEMS biases pass


def check_metrics(names: list[str]) -> list[str]:
    """The metric names, checked (ConfigError naming the allowed ones)."""
    bad = [m for m in names if m not in METRICS]
    if bad:
        raise ConfigError(f'unknown metric(s) {", ".join(bad)}; choose from '
                          f'{", ".join(METRICS)}')
    if len(set(names)) != len(names):
        raise ConfigError('a metric is given twice')
    return list(names)


def metric_label(name: str) -> str:
    """``'drift_rms (deg/h)'``: a metric's name with its unit."""
    return f'{name} ({METRIC_UNITS[name]})'


#: Unit suffixes of the CSV columns (``metric_column``), as in the JSON keys.
_UNIT_SUFFIX = {'deg/h': 'dph', 'deg': 'deg'}


def metric_column(name: str) -> str:
    """``'drift_rms_dph'``: a metric's CSV column name with its unit, as the JSON keys."""
    return f'{name}_{_UNIT_SUFFIX[METRIC_UNITS[name]]}'


def rest_phases(gyro: np.ndarray, rate_hz: float) -> list[tuple[int, int]]:
    """(start, stop) sample indices of rest phases (see ``rest_rate``)."""
    m = max(2, int(round(REST_BLOCK_S * rate_hz)))
    nb = gyro.shape[0] // m
    if nb < 3:
        return []
    b = gyro[:nb * m].reshape(nb, m, 3)
    sd = np.max(b.std(axis=1), axis=1)
    mean = np.max(np.abs(b.mean(axis=1)), axis=1)
    still = (sd < REST_STD_FACTOR * np.percentile(sd, 10)) & (mean < REST_MEAN_MAX_RADPS)
    out = []
    k = 0
    while k < nb:
        if still[k]:
            j = k
            while j < nb and still[j]:
                j += 1
            if j - k >= 3:
                out.append((k * m, j * m))
            k = j
        else:
            k += 1
    return out


def _earth_in_sensor(q_xyzw, latitude_deg: float) -> np.ndarray:
    from fog_drift_compensator.frames import quat_to_matrix

    lat = np.deg2rad(latitude_deg)
    w_enu = EARTH_RATE_RADPS * np.array([0.0, np.cos(lat), np.sin(lat)])
    r = np.asarray(quat_to_matrix(q_xyzw)).reshape(3, 3)  # sensor -> ENU
    return r.T @ w_enu


def rest_rate_dph(series: dict, cfg, first_orientation=None) -> float:
    """The ``rest_rate`` score of one replay (NaN when the bag has no later rest phase)."""
    st = series['stamp_ns']
    if st.shape[0] < 10:
        return float('nan')
    rate_hz = 1e9 / float(np.median(np.diff(st)))
    gyro, corr = series['gyro_radps'], series['corrected_radps']
    n = gyro.shape[0]
    probe = int(cfg.window_lag + cfg.window_hop)
    earth = np.zeros(3)
    if np.isfinite(cfg.latitude_deg) and first_orientation is not None:
        earth = _earth_in_sensor(first_orientation, cfg.latitude_deg)
    live = _gyro_columns(gyro)
    means = [(corr[a:min(b, a + probe)].mean(axis=0) - earth)[live]
             for a, b in rest_phases(gyro, rate_hz) if a >= n // 3]
    if not means or not live.any():
        return float('nan')
    return float(np.sqrt(np.mean(np.square(means))) * DPH_PER_RADPS)


def _gyro_columns(gyro: np.ndarray) -> np.ndarray:
    """(3,) bool: the axes whose raw rate is not constant over the bag (a single- or
    two-axis unit's driver fills the others with a constant; they are passed through and
    left out of every score)."""
    g = np.where(np.isfinite(gyro), gyro, np.nan)
    with np.errstate(invalid='ignore'):
        return np.asarray(np.nanmax(g, axis=0) > np.nanmin(g, axis=0))


def score(rep: dict, series: dict, cfg, metrics: list[str],
          first_orientation=None) -> dict[str, float]:
    """``{metric: value}`` of one bag from its replay report (``build_report``)."""
    out: dict[str, Any] = {}
    for m in metrics:
        v = float('nan')
        if m == 'drift_rms' and 'drift_rms_error_dph' in rep:
            c = np.asarray(rep['drift_rms_error_dph']['corrected'], dtype=float)
            c = c[np.isfinite(c)]  # axes without a gyro are null in the report
            v = float(np.sqrt(np.mean(c ** 2))) if c.size else float('nan')
        elif m == 'heading_end' and 'heading_error' in rep:
            v = abs(float(rep['heading_error']['end_corrected_deg']))
        elif m == 'heading_rms' and 'heading_error' in rep:
            v = float(np.sqrt(np.mean(np.square(rep['heading_error']['corrected_deg']))))
        elif m == 'rest_rate':
            v = rest_rate_dph(series, cfg, first_orientation)
        elif m == 'allan_100s' and 'allan' in rep:
            tau = np.asarray(rep['allan']['tau_s'])
            if tau.size:
                k = int(np.argmin(np.abs(np.log(tau / 100.0))))
                a = np.asarray(rep['allan']['corrected_adev_dph'][k], dtype=float)
                a = a[np.isfinite(a)]  # axes without a gyro are null in the report
                v = float(np.mean(a)) if a.size else float('nan')
        elif m in TRUTH_METRICS:
            raise ConfigError(f'metric {m} needs /truth/drift or /truth/angular_velocity in '
                              f'the bag {rep.get("input_bag")!r}; without truth use '
                              f'{" or ".join(NO_TRUTH_METRICS)}')
        out[m] = v
    return out


def evaluate_bag(bag: str, values: dict, metrics: list[str]) -> dict[str, float]:
    """Replay ``bag`` with the node parameters ``values`` and score it (runs in a worker)."""
    return evaluate_bag_with_warnings(bag, values, metrics)[0]


def evaluate_bag_with_warnings(bag: str, values: dict, metrics: list[str]
                               ) -> tuple[dict[str, float], list[str]]:
    """:func:`evaluate_bag` and the replay's warning lines (what ``fogdc replay`` prints:
    no training, input rejected, a FOG without ``latitude_deg``, the stamps used...)."""
    from fog_drift_compensator.config import CompensatorConfig
    from fog_drift_compensator.node_params import split
    from fog_drift_compensator.replay import ParamFile, build_report, read_truth, replay_bag

    alg, node = split(values)
    pf = ParamFile(CompensatorConfig.from_params(alg), node)
    res = replay_bag(bag, None, params=pf, collect=True)
    need_rep = any(m != 'rest_rate' for m in metrics)
    rep: dict = {}
    if need_rep:
        truth = read_truth(bag, res.series['stamp_ns'], res.topics,
                           log=res.stamp_source == 'log')
        rep = build_report(res, bag, truth)
    return (score(rep, res.series, res.config, metrics, res.first_orientation_xyzw),
            list(res.warnings))
