"""``fogdc allan``: overlapping Allan deviation of a bag's gyro axes, IEEE 952 fit, Kalibr.

Parse, call :func:`fog_drift_compensator.report.allan.write_outputs`, print the fitted
terms; the analysis is ``analysis/allan.py``, the files ``report/allan.py``.
"""

from __future__ import annotations

import argparse
import sys

from fog_drift_compensator.frames import AXES

#: Heavy modules ``run`` imports (``cli`` imports them first with the collector paused).
STARTUP_IMPORTS = ('fog_drift_compensator.report.allan',)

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
Only the axes that carry a gyro are analysed (--gyro-axes; a single-axis FOG on z gives
"axes": {"z": ...}); the others are listed in "skipped_axes" {axis: reason} with a warning.
Kalibr imu.yaml: gyroscope_noise_density (rad/s/sqrt(Hz)) = N, gyroscope_random_walk
(rad/s^2/sqrt(Hz)) = K, the largest over the axes; accelerometer_noise_density /
accelerometer_random_walk from the same fit of the Imu linear acceleration (null when the
acceleration is absent or noise-free). Unsupported terms use their 95 % upper bound.
"""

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


def _gyro_axes(text: str):
    from fog_drift_compensator.errors import ConfigError
    from fog_drift_compensator.gyro_axes import parse_gyro_axes

    try:
        return parse_gyro_axes(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'allan',
        help='Allan deviation with confidence intervals, IEEE 952 fit, Kalibr export',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('bag', metavar='IN_BAG', nargs='+',
                   help='input bag (.mcap, rosbag2 dir, .bag); several bags or a directory '
                        'with --out-dir (DIR/NAME.json, DIR/NAME.png, summary table)')
    p.add_argument('--json', metavar='OUT.json', help='result JSON file (one bag: required)')
    p.add_argument('--plot', metavar='OUT.png', help='ADEV plot (deg/h vs s), PNG')
    p.add_argument('--kalibr-yaml', metavar='OUT.yaml',
                   help='Kalibr imu.yaml (gyro and accelerometer terms, SI)')
    p.add_argument('--taus', type=_taus, default='octave',
                   help="cluster times: octave (default), decade, all (every cluster size, "
                        "short records), or a count of log-spaced taus")
    p.add_argument('--topic', default='/imu/data_raw',
                   help='Imu or Vector3Stamped topic (default /imu/data_raw)')
    p.add_argument('--gyro-axes', type=_gyro_axes, default='auto', metavar='auto|x,y,z',
                   help='axes that carry a gyro: auto (default: the axes whose rate is not '
                        'constant and not all NaN over the first 10 s) or a list such as z '
                        'or x,y; constant, NaN or dead axes are left out with a warning')
    from fog_drift_compensator.fleet import add_fleet_arguments

    add_fleet_arguments(p)
    p.set_defaults(func=run)
    return p


def _fleet_outputs(out_dir, name: str) -> dict:
    return {'json': str(out_dir / f'{name}.json'), 'plot': str(out_dir / f'{name}.png'),
            'kalibr_yaml': None}


def _fleet_summary(out_dir, name: str) -> dict:
    import json

    res = json.loads((out_dir / f'{name}.json').read_text())
    row = {}
    for axis in (a for a in AXES if a in res['axes']):
        for k, v in res['axes'][axis]['fit']['terms'].items():
            row[f'{axis}_{k}'] = v['value']
    return row


def run(args: argparse.Namespace) -> int:
    from fog_drift_compensator import fleet

    return fleet.dispatch(args, 'allan', 'bag', _fleet_outputs, _fleet_summary,
                          refuse=('json', 'plot', 'kalibr_yaml'), required=('json',),
                          run_one=_run_one)


def _run_one(args: argparse.Namespace) -> int:
    from fog_drift_compensator.fileio import check_writable, refuse_overwriting_inputs
    from fog_drift_compensator.report.allan import write_outputs

    bags = args.bag if isinstance(args.bag, list) else [args.bag]
    outputs = {'--json': args.json, '--plot': args.plot, '--kalibr-yaml': args.kalibr_yaml}
    refuse_overwriting_inputs(outputs, bags)
    check_writable(outputs)
    result = write_outputs(args.bag, args.topic, args.taus, json_path=args.json,
                           plot_path=args.plot, kalibr_yaml=args.kalibr_yaml,
                           gyro_axes=getattr(args, 'gyro_axes', 'auto'))
    for axis in (a for a in AXES if a in result['axes']):
        terms = result['axes'][axis]['fit']['terms']
        parts = [f'{k}={v["value"]:.4g}' if v['value'] is not None else f'{k}=n/a'
                 for k, v in terms.items()]
        sys.stderr.write(f'{axis}: ' + ' '.join(parts) + '\n')
    return 0
