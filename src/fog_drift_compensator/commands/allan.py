"""``fogdc allan``: overlapping Allan deviation of a bag's gyro axes, IEEE 952 fit, Kalibr."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import BagReadError, ConfigError

DESCRIPTION = """\
Overlapping Allan deviation (ADEV) of each gyro axis of a bag (MCAP, rosbag2 directory or
ROS 1 .bag), with 68.3 % confidence intervals from equivalent degrees of freedom
(Greenhall & Riley, as Stable32, chi-squared), and the IEEE Std 952 five-term fit

    sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2

reported with the names and units of shared PHYSICS.md: q_urad (urad), arw_deg_rt_h
(deg/sqrt(h)), bi_dph (deg/h), rrw_dph_rt_h ((deg/h)/sqrt(h)), ramp_dph_per_h ((deg/h)/h).
Each term has a 68.3 % interval, or value null with the reason when the data cannot
support it (slope region not reached, not significant).

The rate comes from the angular velocity of sensor_msgs/Imu (rad/s; also
geometry_msgs/Vector3Stamped such as /truth/drift), converted to deg/h; the sample rate
from the header stamps (ADEV assumes uniform sampling: gaps are reported). Allan
analysis characterises a *static* sensor: a warning is printed when the record moves.

JSON: {"rate_hz": ..., "axes": {"x": {"tau_s": [...], "adev_dph": [...],
"ci_low_dph": [...], "ci_high_dph": [...], "fit": {"terms": {...}, ...}}, "y": ..., "z": ...}}
Kalibr imu.yaml: gyroscope_noise_density (rad/s/sqrt(Hz)) = N, gyroscope_random_walk
(rad/s^2/sqrt(Hz)) = K, the largest over the axes; accelerometer_noise_density /
accelerometer_random_walk from the same fit of the Imu linear acceleration (null when the
acceleration is absent or noise-free). Unsupported terms use their 95 % upper bound.
"""

DPH_PER_RADPS = 180.0 / math.pi * 3600.0
AXES = ('x', 'y', 'z')


def _taus(text: str):
    if text in ('octave', 'decade', 'all'):
        return text
    try:
        count = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be octave, decade, all or a count of taus, got {text!r}") from None
    if count < 2:
        raise argparse.ArgumentTypeError(f'tau count must be >= 2, got {count}')
    return count


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'allan',
        help='Allan deviation with confidence intervals, IEEE 952 fit, Kalibr export',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('bag', metavar='IN_BAG', help='input bag (.mcap, rosbag2 dir, .bag)')
    p.add_argument('--json', required=True, metavar='OUT.json', help='result JSON file')
    p.add_argument('--plot', metavar='OUT.png', help='ADEV plot (deg/h vs s), PNG')
    p.add_argument('--kalibr-yaml', metavar='OUT.yaml',
                   help='Kalibr imu.yaml (gyro and accelerometer terms, SI)')
    p.add_argument('--taus', type=_taus, default='octave',
                   help="cluster times: octave (default), decade, all (every cluster size, "
                        "short records), or a count of log-spaced taus")
    p.add_argument('--topic', default='/imu/data_raw',
                   help='Imu or Vector3Stamped topic (default /imu/data_raw)')
    p.set_defaults(func=run)
    return p


def _read_rates(path: str, topic: str):
    """(stamp_ns, rate rad/s (N, 3), acceleration m/s² (N, 3) or None) of ``topic``."""
    from fog_drift_compensator.io.reader import read_bag

    contents = read_bag(path, [topic])
    if topic in contents.imu:
        arr = contents.imu[topic]
        return arr.stamp_ns, arr.angular_velocity, arr.linear_acceleration
    if topic in contents.vector3:
        arr = contents.vector3[topic]
        return arr.stamp_ns, arr.xyz, None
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


def _clean(v):
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_clean(float(x)) for x in v]
    if isinstance(v, np.integer):
        return int(v)
    return v


def _atomic_write(path: str, write) -> None:
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                   dir=target.parent if str(target.parent) else '.')
    except OSError as err:
        raise ConfigError(f'cannot write {path!r}: {err.strerror}') from err
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: 1-s mean rates varying by more than this (deg/h) mean the sensor moved
MOTION_DPH = 3600.0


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


def analyse(stamp_ns: np.ndarray, rate_radps: np.ndarray, taus='octave', path: str = ''
            ) -> tuple[dict, list]:
    """(JSON-ready result, per-axis (AllanResult, Ieee952Fit)) of rates in rad/s."""
    from fog_drift_compensator.analysis.allan import allan_deviation, fit_ieee952

    rate_hz = _sampling(np.asarray(stamp_ns), path)
    out = {'rate_hz': rate_hz, 'axes': {}}
    results = []
    for i, axis in enumerate(AXES):
        y = np.asarray(rate_radps[:, i], dtype=np.float64) * DPH_PER_RADPS
        if not np.all(np.isfinite(y)):
            raise BagReadError(f'{path}: non-finite angular rates on axis {axis}')
        _warn_motion(y, rate_hz, axis)
        res = allan_deviation(y, rate_hz, taus)
        fit = fit_ieee952(res)
        results.append((res, fit))
        out['axes'][axis] = {'tau_s': res.tau_s, 'adev_dph': res.adev,
                             'ci_low_dph': res.ci_low, 'ci_high_dph': res.ci_high,
                             'fit': fit.to_dict()}
    return _clean(out), results


def _accel_fits(accel, rate_hz: float):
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


def plot(results: list, rate_hz: float, title: str, path: str) -> None:
    """Log-log ADEV per axis with CI bands and the fitted IEEE 952 model (Agg, PNG)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    for (res, fit), axis, color in zip(results, AXES, ('C0', 'C1', 'C2'), strict=True):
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

    def write(tmp):
        fig.savefig(tmp, format='png')

    try:
        _atomic_write(path, write)
    finally:
        plt.close(fig)


def run(args: argparse.Namespace) -> int:
    stamp_ns, rates, accel = _read_rates(args.bag, args.topic)
    result, per_axis = analyse(stamp_ns, rates, args.taus, args.bag)

    def write_json(tmp):
        with open(tmp, 'w') as fh:
            json.dump(result, fh, indent=1, allow_nan=False)
            fh.write('\n')

    _atomic_write(args.json, write_json)
    if args.plot:
        plot(per_axis, result['rate_hz'], f'{Path(args.bag).name} {args.topic}', args.plot)
    if args.kalibr_yaml:
        from fog_drift_compensator.analysis.allan import kalibr_imu_yaml

        accel_fits = _accel_fits(accel, result['rate_hz'])
        text = kalibr_imu_yaml([f for _, f in per_axis], result['rate_hz'], args.topic,
                               accel_fits)

        def write_yaml(tmp):
            Path(tmp).write_text(text)

        _atomic_write(args.kalibr_yaml, write_yaml)
    for axis in AXES:
        terms = result['axes'][axis]['fit']['terms']
        parts = [f'{k}={v["value"]:.4g}' if v['value'] is not None else f'{k}=n/a'
                 for k, v in terms.items()]
        sys.stderr.write(f'{axis}: ' + ' '.join(parts) + '\n')
    return 0
