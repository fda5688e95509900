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


def read_rates(path: str, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(stamp_ns, rate rad/s (N, 3), acceleration m/s² (N, 3) or None) of ``topic``."""
    from fog_drift_compensator.io.reader import read_bag

    contents = read_bag(path, [topic])
    if topic in contents.imu:
        arr = contents.imu[topic]
        return arr.stamp_ns, arr.angular_velocity, arr.linear_acceleration
    if topic in contents.vector3:
        arr3 = contents.vector3[topic]
        return arr3.stamp_ns, arr3.xyz, None
    kind = contents.topics.get(topic, 'missing')
    raise BagReadError(f'{path}: topic {topic} ({kind}) carries no angular rate '
                       '(need sensor_msgs/Imu or geometry_msgs/Vector3Stamped)')


def _sampling(stamp_ns: np.ndarray, path: str) -> float:
    if stamp_ns.shape[0] < 3:
        raise BagReadError(f'{path}: need at least 3 messages for an Allan deviation, got '
                           f'{stamp_ns.shape[0]}')
    dt = np.diff(stamp_ns.astype(np.float64)) * 1e-9
    if np.any(dt <= 0):
        raise BagReadError(f'{path}: header stamps are not strictly increasing')
    rate = (stamp_ns.shape[0] - 1) / ((stamp_ns[-1] - stamp_ns[0]) * 1e-9)
    med = float(np.median(dt))
    gaps = int(np.sum(dt > 1.5 * med))
    if gaps:
        sys.stderr.write(f'warning: {gaps} gap(s) longer than 1.5 sample periods; the Allan '
                         'deviation assumes uniform sampling\n')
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
    from fog_drift_compensator.analysis.allan import allan_deviation, fit_ieee952
    from fog_drift_compensator.gyro_axes import check_axes

    rate_hz = _sampling(np.asarray(stamp_ns), path)
    rate_radps = np.asarray(rate_radps, dtype=np.float64)
    check = check_axes(rate_radps, gyro_axes, rate_hz,
                       np.asarray(stamp_ns, dtype=np.float64) * 1e-9)
    for note in check.notes:
        sys.stderr.write(f'warning: {note}\n')
    if not check.axes:
        raise BagReadError(f'{path}: no axis carries a gyro signal ('
                           + '; '.join(check.notes or ['none requested']) + ')')
    out: dict = {'rate_hz': rate_hz, 'axes': {}}
    skipped = {a: n for a in AXES for n in check.notes if n.startswith(f'axis {a}:')}
    if skipped:
        out['skipped_axes'] = skipped
    results = []
    for i, axis in enumerate(AXES):
        if axis not in check.axes:
            continue
        y = rate_radps[:, i] * DPH_PER_RADPS
        _warn_motion(y, rate_hz, axis)
        res = allan_deviation(y, rate_hz, taus)
        fit = fit_ieee952(res)
        results.append((res, fit, axis))
        out['axes'][axis] = {'tau_s': res.tau_s, 'adev_dph': res.adev,
                             'ci_low_dph': res.ci_low, 'ci_high_dph': res.ci_high,
                             'fit': fit.to_dict()}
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
    stamp_ns, rates, accel = read_rates(bag, topic)
    result, per_axis = analyse(stamp_ns, rates, taus, bag, gyro_axes)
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
