"""``fogdc convert``: CSV or BROAD ``.mat`` recordings to an MCAP bag."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import check_writable, refuse_overwriting_inputs
from fog_drift_compensator.io.convert import (
    ACCEL_UNITS,
    ANGLE_UNITS,
    DECIMALS,
    GYRO_KINDS,
    GYRO_UNITS,
    TIME_UNITS,
    CsvMapping,
    check_input_file,
    convert_broad,
    convert_csv,
)

DESCRIPTION = """\
Convert an IMU recording to MCAP (ROS 2 CDR, readable by rosbags, the mcap library and
Foxglove).

CSV: one row per sample; columns chosen by header name (or 0-based index when there is no
header row). Output: sensor_msgs/Imu on --imu-topic (default /imu/data_raw; angular rate in
rad/s, acceleration in m/s^2 per REP 103; orientation from --quat-cols, else unknown:
orientation_covariance[0] = -1 per REP 145) and, with --temp-col, sensor_msgs/Temperature
(degC) on --temp-topic. Times come from --time-col in --time-unit, or, with --rate-hz and no
--time-col, sample k is at k / rate s. Values with a decimal comma (0,0125; European
exports): --decimal , (the delimiter is then ';', tab or whitespace, e.g. --delimiter ';').

Angle outputs (--gyro-kind): 'increment' columns hold the angle turned since the previous
sample, 'angle' columns the integrated angle (a heading; unwrapped, the first sample
dropped), in rad or deg (--gyro-unit). They become rates with the stamp spacing as the
integration interval, rate_k = dtheta_k / (t_k - t_{k-1}); --rate-hz with --time-col
replaces the spacing by 1/rate. A gyro column '_' is an axis without a gyro (zeros). A
warning is printed when the median stamp spacing and a stated rate (--nominal-rate-hz, or
--rate-hz) disagree by more than 0.5 %: a mis-set sample rate scales every angle.
  KVH-style increments, t in us:  --time-col t_us --time-unit us --gyro-kind increment
                                  --gyro-cols dx,dy,dz --nominal-rate-hz 1000
  integrated heading (kvh.csv: microseconds, heading rad; no header row):
                                  --time-col 0 --time-unit us --gyro-kind angle
                                  --gyro-cols _,_,1

BROAD .mat trial (Laidig et al., Data 2021, CC BY 4.0; the attribution is written into the
MCAP metadata record 'attribution'): /imu/data_raw (Imu, orientation = optical quaternion
[x,y,z,w]), /imu/mag (MagneticField, T), /truth/angular_velocity (Vector3Stamped, rad/s,
body-frame rate from the optical quaternions, samples with lost tracking left out; not
written, with a warning, when tracking is lost throughout) and /truth/movement
(Vector3Stamped, x = movement flag, one message per change). A trial of at most
2 x --truth-half-width samples is refused.

The output is written to a temporary name and moved into place only on success.
"""


def check_mcap_output(out: Path, overwrite: bool) -> None:
    """Refuse an output that does not end in ``.mcap``, or that exists without
    ``--overwrite`` (``convert`` and ``simulate``: one wording for both)."""
    if out.suffix.lower() != '.mcap':
        raise ConfigError(f'{out}: the output must end in .mcap')
    if out.exists() and not overwrite:
        raise ConfigError(f'{out} exists; pass --overwrite to replace it')
    check_writable({'-o/--output': out})


def _cols(text: str, n: int, what: str) -> tuple[str, ...]:
    cols = tuple(c.strip() for c in text.split(','))
    if len(cols) != n or not all(cols):
        hint = ''
        if what == 'gyro' and len(cols) < n and all(cols):  # a one- or two-axis gyro
            pad = ['_'] * (n - len(cols)) + list(cols)
            hint = f" ('_' for an axis without a gyro, e.g. --gyro-cols {','.join(pad)})"
        raise ConfigError(f'--{what}-cols needs {n} comma-separated column names, got '
                          f'{text!r}{hint}')
    return cols


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'convert',
        help='convert a CSV or BROAD .mat recording to MCAP',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('input', metavar='CSV_OR_MAT', help='input .csv/.tsv/.txt or BROAD .mat')
    p.add_argument('-o', '--output', required=True, metavar='OUT.mcap', help='output MCAP file')
    p.add_argument(
        '--format',
        choices=('auto', 'csv', 'broad'),
        default='auto',
        help='input format (default: from the extension; .mat = BROAD)',
    )
    p.add_argument('--overwrite', action='store_true', help='replace an existing output file')
    g = p.add_argument_group('CSV column mapping')
    g.add_argument(
        '--time-col',
        default=None,
        help="time column (default 't'; omit and give --rate-hz for uniformly sampled data)",
    )
    g.add_argument('--time-unit', choices=tuple(TIME_UNITS), default='s', help='default s')
    g.add_argument('--rate-hz', type=float, default=None,
                   help='sampling rate without times; with --time-col and an angle '
                        '--gyro-kind, 1/rate replaces the stamp spacing')
    g.add_argument('--gyro-cols', default='gx,gy,gz',
                   help="x,y,z gyro columns (gx,gy,gz; '_' = no gyro on that axis)")
    g.add_argument('--gyro-unit', choices=tuple(GYRO_UNITS) + tuple(ANGLE_UNITS),
                   default=None, help='rad/s for rates, rad for angles (default)')
    g.add_argument('--gyro-kind', choices=GYRO_KINDS, default='rate',
                   help='what the gyro columns hold: rate (default), increment (angle per '
                        'sample) or angle (integrated angle, e.g. heading)')
    g.add_argument('--nominal-rate-hz', type=float, default=None,
                   help='the rate the sensor is stated to deliver: warn when the stamps '
                        'disagree by more than 0.5 %%')
    g.add_argument('--accel-cols', default=None, help='x,y,z acceleration columns (none)')
    g.add_argument('--accel-unit', choices=tuple(ACCEL_UNITS), default='m/s2', help='m/s2')
    g.add_argument('--temp-col', default=None, help='temperature column in degC (none)')
    g.add_argument('--quat-cols', default=None, help='quaternion columns, e.g. qw,qx,qy,qz')
    g.add_argument(
        '--quat-order',
        choices=('wxyz', 'xyzw'),
        default='wxyz',
        help='component order of --quat-cols (default wxyz)',
    )
    g.add_argument('--frame-id', default='imu_link', help='header frame_id (imu_link)')
    g.add_argument('--delimiter', default=None, help='field separator (default: sniffed)')
    g.add_argument('--decimal', choices=DECIMALS, default='.', metavar='{.|,}',
                   help="decimal separator of the values (default '.'; ',' for exports such "
                        "as 0,0125, with a delimiter other than ',')")
    g.add_argument('--imu-topic', default='/imu/data_raw', help='default /imu/data_raw')
    g.add_argument('--temp-topic', default='/imu/temperature', help='default /imu/temperature')
    b = p.add_argument_group('BROAD')
    b.add_argument(
        '--truth-half-width',
        type=int,
        default=2,
        help='half width h (samples) of the central quaternion difference for '
        '/truth/angular_velocity (default 2)',
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    src = Path(args.input)
    out = Path(args.output)
    check_input_file(src)
    check_mcap_output(out, args.overwrite)
    refuse_overwriting_inputs({'-o/--output': out}, [src])
    fmt = args.format
    if fmt == 'auto':
        suffix = src.suffix.lower()
        if suffix == '.mat':
            fmt = 'broad'
        elif suffix in ('.csv', '.tsv', '.txt', '.dat'):
            fmt = 'csv'
        else:
            raise ConfigError(
                f'{src}: cannot tell the format from {suffix or "no extension"!r}; '
                f'use --format csv or --format broad'
            )
    if fmt == 'broad':
        counts = convert_broad(src, out, half_width=args.truth_half_width)
    else:
        time_col = args.time_col
        if time_col is None and args.rate_hz is None:
            time_col = 't'
        mapping = CsvMapping(
            gyro_cols=_cols(args.gyro_cols, 3, 'gyro'),  # type: ignore[arg-type]
            gyro_unit=args.gyro_unit or ('rad/s' if args.gyro_kind == 'rate' else 'rad'),
            gyro_kind=args.gyro_kind,
            nominal_rate_hz=args.nominal_rate_hz,
            time_col=time_col or None,
            time_unit=args.time_unit,
            rate_hz=args.rate_hz,
            accel_cols=_cols(args.accel_cols, 3, 'accel') if args.accel_cols else None,  # type: ignore[arg-type]
            accel_unit=args.accel_unit,
            temp_col=args.temp_col,
            quat_cols=_cols(args.quat_cols, 4, 'quat') if args.quat_cols else None,  # type: ignore[arg-type]
            quat_order=args.quat_order,
            frame_id=args.frame_id,
            delimiter=args.delimiter,
            decimal=args.decimal,
        )
        counts = convert_csv(src, out, mapping, args.imu_topic, args.temp_topic)
    for topic, n in counts.items():
        sys.stdout.write(f'{topic}: {n} messages\n')
    sys.stdout.write(f'wrote {out}\n')
    return 0
