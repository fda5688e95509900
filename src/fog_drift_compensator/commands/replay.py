"""``fogdc replay``: run a bag through the node's Compensator, write the corrected outputs.

Heavy imports (numpy, numba, the reader) happen in :func:`run`, not at import time: ``cli``
imports every subcommand module to build ``--help``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: Heavy modules ``run`` imports (``cli`` imports them first with the collector paused).
STARTUP_IMPORTS = ('fog_drift_compensator.replay',)

DESCRIPTION = """\
Replay the Imu messages of a bag (bare .mcap, rosbag2 directory with MCAP or sqlite3
storage, ROS 1 .bag) through the same Compensator the ROS node runs, with the node's
inputs: header-stamp order within each clock epoch, the node's time base (a clock reset or
a bag loop goes on, gaps are counted), the temperature and reference topics held as the
node holds them (last value stamped at or before each Imu stamp, NaN after the node's
temperature_timeout_s / reference_timeout_s), configured from the node's parameter YAML
(section 'fog_drift_compensator: ros__parameters:' or '/**:').

Writes OUT.mcap (atomically) with /imu/data_corrected (sensor_msgs/Imu: input header and
stamp, corrected angular_velocity in rad/s, other fields copied, angular_velocity_covariance
+ drift variance) and /imu/drift (geometry_msgs/Vector3Stamped, rad/s), one message per
valid input sample, plus a copy of the input Imu and temperature topics (--no-copy-inputs
leaves them out), so that the Foxglove layout config/foxglove/fog_drift_compensator.json
opens OUT.mcap alone. Units on the wire: rad/s, m/s^2; reports: deg/h, s, deg.

--gyro-axes (node parameter gyro_axes): auto (the axes whose rate is neither constant nor
NaN over the first 10 s) or a list such as z or x,y. The other axes, and a gyro axis while it
is dead (stuck for 10 s, NaN for 100 samples), are passed through unchanged (corrected =
input, NaN as 0, drift 0, covariance + 1e6 (rad/s)^2) with a warning: line, and are left out
of the report's figures and plots (null in report.json).

--report DIR writes report.json (units in every key: identification error
RMS(y-d)/RMS(d) and RMS(y-d)/std(d) in %, training residuals, Allan deviation raw vs
corrected; with /truth/angular_velocity or /truth/drift in the bag: drift RMS error in
deg/h and heading error vs time) and PNG plots (identification.png as the seed paper's
Fig. 5, allan.png, heading_error.png), and prints a summary table."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'replay', help='replay a bag through the compensator (outputs, report, plots)',
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='IN_BAG', nargs='+',
                   help='input bag: .mcap, rosbag2 directory, .bag; several bags or a '
                        'directory of bags with --out-dir (DIR/NAME.mcap, DIR/NAME/ report)')
    p.add_argument('-o', '--output', metavar='OUT.mcap',
                   help='output MCAP file (replaced atomically); omit to only report')
    p.add_argument('--params', metavar='YAML',
                   help="node parameter file (e.g. config/fog_drift_compensator.yaml); "
                        'default: the compensator defaults')
    p.add_argument('--report', metavar='DIR', help='write report.json and PNG plots here')
    p.add_argument('--imu-topic', default=None,
                   help="input Imu topic (default: the file's imu_topic, else /imu/data_raw)")
    p.add_argument('--temperature-topic', default=None,
                   help="temperature topic, '' to disable (default: the file's "
                        'temperature_topic, else /imu/temperature)')
    p.add_argument('--gyro-axes', default=None, metavar='AXES',
                   help="axes that carry a gyro: auto or a list such as z, x,y or '[z]' "
                        "(default: the file's gyro_axes, else auto)")
    p.add_argument('--no-copy-inputs', dest='copy_inputs', action='store_false',
                   help='do not copy the input Imu and temperature topics into OUT.mcap')
    p.add_argument('--compression', choices=('lz4', 'zstd', 'none'), default='lz4',
                   help='MCAP chunk compression of OUT.mcap (default lz4: about 3x faster '
                        'to write than zstd for 1.2x the size; all three open in Foxglove '
                        'and rosbags)')
    p.add_argument('--stamps', choices=('auto', 'header', 'log'), default=None,
                   help="stamps of every topic: the messages' header stamps, the bag's log "
                        'times (receive times), or auto: the header stamps unless most of '
                        'the first Imu ones do not increase (a driver that leaves them at '
                        "zero), said in a warning (default: the file's stamp_source, the "
                        "node's receive read as log, else auto)")
    p.add_argument('--chunk-size', type=int, default=1 << 16,
                   help='Imu messages per compensator call (default 65536)')
    p.add_argument('--progress', choices=('auto', 'always', 'never'), default='auto',
                   help='progress on stderr: auto = for bags over 200000 messages or unknown '
                        'size on a tty (a bar on a tty, periodic lines otherwise)')
    from fog_drift_compensator.fleet import add_fleet_arguments

    add_fleet_arguments(p)
    p.set_defaults(func=run)
    return p


def _fleet_outputs(out_dir, name: str) -> dict:
    return {'output': str(out_dir / f'{name}.mcap'), 'report': str(out_dir / name),
            'progress': 'never'}


def _fleet_summary(out_dir, name: str) -> dict:
    import json

    import numpy as np

    rep = json.loads((out_dir / name / 'report.json').read_text())
    row = {'messages_in': rep['messages_in'], 'messages_out': rep['messages_out'],
           'duration_s': rep['duration_s'], 'training_fraction': rep['training_fraction']}
    if rep.get('drift_rms_error_dph'):
        for k in ('raw', 'corrected'):  # over the axes that carry a gyro (null elsewhere)
            v = np.asarray([np.nan if x is None else x
                            for x in rep['drift_rms_error_dph'][k]], dtype=float)
            v = v[np.isfinite(v)]
            row[f'drift_rms_{k}_dph'] = float(np.sqrt(np.mean(v ** 2))) if v.size else None
    if rep.get('heading_error'):
        row['heading_end_raw_deg'] = rep['heading_error']['end_raw_deg']
        row['heading_end_corrected_deg'] = rep['heading_error']['end_corrected_deg']
    return row


def run(args: argparse.Namespace) -> int:
    from fog_drift_compensator import fleet
    from fog_drift_compensator.replay import load_params

    if getattr(args, 'params', None):
        load_params(args.params)  # a bad file: one error before any bag (fleet: not per bag)
    return fleet.dispatch(args, 'replay', 'bag', _fleet_outputs, _fleet_summary,
                          refuse=('output', 'report'), run_one=_run_one)


def _run_one(args: argparse.Namespace) -> int:
    from fog_drift_compensator.errors import ConfigError
    from fog_drift_compensator.fileio import check_writable, refuse_overwriting_inputs
    from fog_drift_compensator.node_params import unknown_names_text
    from fog_drift_compensator.replay import (
        Progress,
        build_report,
        load_params,
        message_count,
        read_truth,
        replay_bag,
        summary_table,
        write_report,
    )

    if args.output is None and args.report is None:
        raise ConfigError('nothing to do: give -o OUT.mcap and/or --report DIR')
    if args.chunk_size < 1:
        raise ConfigError(f'--chunk-size must be >= 1, got {args.chunk_size}')
    if args.output is not None and not args.output.endswith('.mcap'):
        raise ConfigError(f'output must be a .mcap file, got {args.output!r}')
    refuse_overwriting_inputs({'output': args.output}, [args.bag, args.params])
    check_writable({'output': args.output}, {'--report': args.report})
    if args.gyro_axes is not None:
        from fog_drift_compensator.gyro_axes import parse_gyro_axes

        try:
            parse_gyro_axes(args.gyro_axes)
        except ConfigError as err:
            raise ConfigError(f'--gyro-axes: {err}') from err
    pf = load_params(args.params)
    unknown = (f'{args.params}: unknown parameter(s) ignored: '
               f'{unknown_names_text(pf.unknown)}' if pf.unknown else None)
    if unknown:
        sys.stderr.write(f'warning: {unknown}\n')
    imu_topic = args.imu_topic if args.imu_topic is not None else pf.node_value('imu_topic')
    progress = None
    if args.progress != 'never':
        total = message_count(args.bag, imu_topic)
        tty = sys.stderr.isatty()
        if args.progress == 'always' or (total is not None and total > 200_000) or (
                total is None and tty):
            progress = Progress(total)
    res = replay_bag(args.bag, args.output, params=pf, imu_topic=args.imu_topic,
                     temperature_topic=args.temperature_topic,
                     collect=args.report is not None, chunk_size=args.chunk_size,
                     progress=progress, gyro_axes=args.gyro_axes,
                     copy_inputs=args.copy_inputs,
                     compression=getattr(args, 'compression', 'lz4'),
                     stamps=getattr(args, 'stamps', None))
    for note in res.warnings:
        sys.stderr.write(f'warning: {note}\n')
    if args.report is not None:
        if progress is not None:  # the analysis of a long bag takes seconds too
            sys.stderr.write('replay: building the report (ADEV, heading, plots) ...\n')
        truth = read_truth(args.bag, res.series['stamp_ns'], res.topics,
                           log=res.stamp_source == 'log')
        rep = build_report(res, args.bag, truth)
        rep['output_bag'] = args.output
        if unknown:
            rep['notes'].insert(0, unknown)
        write_report(rep, args.report)
        print(summary_table(rep))
        print(f'report: {Path(args.report) / "report.json"}')
    else:
        print(f'{res.n_valid} of {res.n_input} messages written to {args.output} '
              f'({res.n_input / max(res.elapsed_s, 1e-9) / 1e3:.0f} k msg/s)')
    return 0
