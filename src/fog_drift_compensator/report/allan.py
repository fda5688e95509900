"""The ``fogdc allan`` outputs: result JSON, ADEV plot and Kalibr ``imu.yaml`` of a bag.

:func:`read_rates` takes the angular rate (and acceleration) of a topic, :func:`analyse`
runs ``analysis.allan`` (overlapping ADEV with EDF intervals, IEEE Std 952-1997 Annex C
five-term fit, eq. C.14) per axis in deg/h, :func:`plot` draws it and :func:`write_outputs`
writes every requested file atomically (``fileio``).

Only the axes that carry a gyro are analysed (``gyro_axes``: ``'auto'`` or a list, see
:mod:`fog_drift_compensator.gyro_axes`): a constant, all-NaN or dead axis (a single- or
two-axis FOG in a 3-axis message) is left out of the JSON ``axes``, the plot and the Kalibr
terms, listed in ``skipped_axes`` with the reason and printed as a ``warning:`` line.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import BagReadError, ConfigError
from fog_drift_compensator.fileio import atomic_write_text, to_json_safe, write_json
from fog_drift_compensator.frames import AXES, DPH_PER_RADPS
from fog_drift_compensator.report.plots import AXIS_COLORS, pyplot, save_fig

__all__ = ['MOTION_DPH', 'accel_fits', 'analyse', 'plot', 'read_rates', 'write_outputs']

#: 1-s mean rates varying by more than this (deg/h) mean the sensor moved
MOTION_DPH = 3600.0
#: An axis with at most this share of non-finite rate samples (driver dropouts) is analysed
#: without them, the samples around each joined as across a gap (a warning line says how
#: many); more, and the axis is left out.
DROPOUT_FRACTION = 0.01


def read_rates(path: str, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(stamp_ns, rate rad/s (N, 3), acceleration m/s² (N, 3) or None) of ``topic``.

    The (N, 3) arrays are views of the per-axis rows ``io.columns.read_rate_columns``
    reads (only these fields are decoded)."""
    from fog_drift_compensator.io.columns import read_rate_columns

    cols = read_rate_columns(path, topic, accel=True)
    return cols.stamp_ns, cols.rate.T, None if cols.accel is None else cols.accel.T


class _StampSeconds:
    """``stamp_ns[i] * 1e-9`` on demand: the times ``check_axes`` puts in its notes, without
    a float copy of every stamp."""

    def __init__(self, stamp_ns: np.ndarray) -> None:
        self._st = stamp_ns

    def __len__(self) -> int:
        return int(self._st.shape[0])

    def __getitem__(self, i: int) -> float:
        return float(self._st[i]) * 1e-9


def _sampling(stamp_ns: np.ndarray, path: str) -> float:
    """Sample rate from the stamps; refuses non-increasing stamps, warns about gaps
    (integer nanosecond differences, the median found in place: 8 B per sample)."""
    st = np.asarray(stamp_ns)
    if st.shape[0] < 3:
        raise BagReadError(f'{path}: need at least 3 messages for an Allan deviation, got '
                           f'{st.shape[0]}')
    st = st.astype(np.int64, copy=False)
    dt = np.diff(st)
    if np.any(dt <= 0):
        bad = int(np.count_nonzero(dt <= 0))
        raise BagReadError(f'{path}: header stamps are not strictly increasing ({bad} of '
                           f'{dt.shape[0] + 1} messages{"; all zero" if not st.any() else ""}: '
                           'an Allan deviation needs the measurement times)')
    k = dt.shape[0]
    mid = k // 2
    if k % 2:
        dt.partition(mid)
        med = float(dt[mid])
    else:
        dt.partition([mid - 1, mid])
        med = (float(dt[mid - 1]) + float(dt[mid])) / 2.0
    long = dt > 1.5 * med
    gaps = int(np.count_nonzero(long))
    # the mean step without the gaps: a gap does not lower the rate (the median alone
    # would take 2 ms for a 400 Hz driver stamping on a 1 ms clock, steps of 2 and 3 ms)
    rate = (k - gaps) / (float(dt[~long].sum()) * 1e-9)
    del dt, long
    if gaps:
        sys.stderr.write(f'warning: {gaps} gap(s) longer than 1.5 sample periods; the Allan '
                         'deviation assumes uniform sampling: the samples around a gap are '
                         f'joined, at the rate without the gaps ({rate:.6g} Hz)\n')
    return float(rate)


def _warn_motion(y: np.ndarray, rate_hz: float, axis: str) -> None:
    """Warn when the record is not static: Allan terms would describe the motion."""
    block = max(1, int(round(rate_hz)))
    nb = y.shape[0] // block
    if nb < 2:
        return
    means = y[:nb * block].reshape(nb, block).mean(axis=1)
    spread = float(np.max(np.abs(means - np.median(means))))
    if spread > MOTION_DPH:
        sys.stderr.write(f'warning: axis {axis}: 1-s mean rates vary by {spread / 3600:.3g} '
                         'deg/s; the record is not static, so the Allan terms describe the '
                         'motion, not the sensor noise\n')


def analyse(stamp_ns: np.ndarray, rate_radps: np.ndarray, taus='octave', path: str = '',
            gyro_axes='auto') -> tuple[dict, list]:
    """(JSON-ready result, per analysed axis (AllanResult, Ieee952Fit, axis)) of rates in
    rad/s.

    ``gyro_axes``: ``'auto'`` or axis names (:func:`gyro_axes.check_axes`); the axes left
    out are in ``result['skipped_axes']`` ({axis: reason}, present only when an axis is left
    out) and each gives a ``warning:`` line on stderr. No axis with a gyro: BagReadError.
    """
    rate_hz, check = _prepare(stamp_ns, rate_radps, path, gyro_axes)
    return _analyse_axes(rate_radps, rate_hz, check, taus)


def _prepare(stamp_ns: np.ndarray, rate_radps: np.ndarray, path: str, gyro_axes):
    """(sample rate, ``check_axes`` outcome), warnings printed: all that needs the stamps."""
    from fog_drift_compensator.gyro_axes import check_axes

    rate_hz = _sampling(np.asarray(stamp_ns), path)
    check = check_axes(np.asarray(rate_radps, dtype=np.float64), gyro_axes, rate_hz,
                       _StampSeconds(np.asarray(stamp_ns)), dropouts=DROPOUT_FRACTION)
    for note in check.notes:
        sys.stderr.write(f'warning: {note}\n')
    if not check.axes:
        raise BagReadError(f'{path}: no axis carries a gyro signal ('
                           + '; '.join(check.notes or ['none requested']) + ')')
    return rate_hz, check


def _analyse_axes(rate_radps: np.ndarray, rate_hz: float, check, taus) -> tuple[dict, list]:
    from fog_drift_compensator.analysis.allan import (
        fit_ieee952,
        oadev_phase,
        rate_to_phase_inplace,
    )

    rate_radps = np.asarray(rate_radps, dtype=np.float64)
    out: dict = {'rate_hz': rate_hz, 'axes': {}}
    skipped = {a: n for a in AXES if a not in check.axes
               for n in check.notes if n.startswith(f'axis {a}:')}
    if skipped:
        out['skipped_axes'] = skipped
    results = []
    # one phase buffer for every axis: rate in deg/h written into buf[1:], then turned into
    # the phase in place (the same numbers as allan_deviation(rate * DPH_PER_RADPS)); the
    # ADEV may overwrite it (noise identification at m = 1 in place)
    buf = np.empty(rate_radps.shape[0] + 1)
    for i, axis in enumerate(AXES):
        if axis not in check.axes:
            continue
        y = buf[1:]
        np.multiply(rate_radps[:, i], DPH_PER_RADPS, out=y)
        x = buf
        fin = np.isfinite(y)
        kept = y.shape[0]
        if not fin.all():  # a few dropouts (check_axes' note): joined as across a gap
            kept = int(np.count_nonzero(fin))
            y[:kept] = y[fin]
            x = buf[: kept + 1]
            y = x[1:]
        _warn_motion(y, rate_hz, axis)
        res = oadev_phase(rate_to_phase_inplace(x, rate_hz), rate_hz, taus, overwrite_x=True)
        fit = fit_ieee952(res)
        results.append((res, fit, axis))
        out['axes'][axis] = {'tau_s': res.tau_s, 'adev_dph': res.adev,
                             'ci_low_dph': res.ci_low, 'ci_high_dph': res.ci_high,
                             'fit': fit.to_dict(),
                             'dropped_samples': rate_radps.shape[0] - kept}
    del buf
    return to_json_safe(out), results


def accel_fits(accel: np.ndarray | None, rate_hz: float) -> list | None:
    """IEEE 952 fits of the linear acceleration (m/s², octave taus), or None when it is
    absent or has no noise (e.g. an ideal simulated accelerometer)."""
    from fog_drift_compensator.analysis.allan import allan_deviation, fit_ieee952

    if accel is None:
        return None
    fits = []
    for i in range(3):
        a = np.asarray(accel[:, i], dtype=np.float64)
        if not np.all(np.isfinite(a)) or np.ptp(a) == 0:
            return None
        try:
            fits.append(fit_ieee952(allan_deviation(a, rate_hz)))
        except ConfigError:
            return None
    return fits


def plot(results: list, rate_hz: float, title: str, path: str | os.PathLike[str]) -> Path:
    """Log-log ADEV per axis with CI bands and the fitted IEEE 952 model (Agg, PNG)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    for res, fit, axis in results:
        color = AXIS_COLORS[AXES.index(axis)]
        ax.fill_between(res.tau_s, res.ci_low, res.ci_high, color=color, alpha=0.2, lw=0)
        ax.loglog(res.tau_s, res.adev, 'o-', color=color, ms=3, lw=1, label=f'{axis} ADEV')
        ax.loglog(fit.tau_s, fit.model_adev, '--', color=color, lw=1,
                  label=f'{axis} IEEE 952 fit')
    ax.set_xlabel('cluster time tau (s)')
    ax.set_ylabel('Allan deviation (deg/h)')
    ax.set_title(f'{title}  ({rate_hz:.6g} Hz, 68.3 % CI)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return save_fig(fig, path)


def write_outputs(bag: str, topic: str, taus='octave', json_path: str | None = None,
                  plot_path: str | None = None, kalibr_yaml: str | None = None,
                  gyro_axes='auto') -> dict:
    """Read ``topic`` of ``bag``, analyse its gyro axes (``gyro_axes``, see
    :func:`analyse`) and write the requested files; return the JSON-ready result."""
    from fog_drift_compensator.io.columns import read_rate_columns

    # only the columns the outputs need: the acceleration for the Kalibr file alone
    cols = read_rate_columns(bag, topic, accel=bool(kalibr_yaml))
    accel = None if cols.accel is None else cols.accel.T
    rate_hz, check = _prepare(cols.stamp_ns, cols.rate.T, bag, gyro_axes)
    cols.stamp_ns = np.zeros(0, dtype=np.int64)  # not needed any more: 8 B per message freed
    result, per_axis = _analyse_axes(cols.rate.T, rate_hz, check, taus)
    del cols
    if json_path:
        write_json(json_path, result, indent=1, what='JSON')
    if plot_path:
        plot(per_axis, result['rate_hz'], f'{Path(bag).name} {topic}', plot_path)
    if kalibr_yaml:
        from fog_drift_compensator.analysis.allan import kalibr_imu_yaml

        text = kalibr_imu_yaml([f for _, f, _ in per_axis], result['rate_hz'], topic,
                               accel_fits(accel, result['rate_hz']))
        atomic_write_text(kalibr_yaml, text, what='Kalibr YAML')
    return result
