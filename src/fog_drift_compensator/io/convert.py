"""Convert recordings to MCAP: CSV files with a column mapping, and BROAD ``.mat`` trials.

Output topics (ROS conventions: REP 103 SI units, REP 145 IMU messages):

``/imu/data_raw`` (CSV: ``--imu-topic``)
    ``sensor_msgs/msg/Imu``: angular velocity in rad/s, linear acceleration in m/s^2 and, when
    known, the orientation ``[x, y, z, w]``. Unknown orientation is written as the identity
    with ``orientation_covariance[0] = -1`` (REP 145, "orientation not provided").
``/imu/temperature`` (CSV with a temperature column)
    ``sensor_msgs/msg/Temperature`` in degC.
``/imu/mag`` (BROAD)
    ``sensor_msgs/msg/MagneticField`` in tesla.
``/truth/angular_velocity`` (BROAD)
    ``geometry_msgs/msg/Vector3Stamped``, body-frame angular rate in rad/s derived from the
    optical quaternions, see :func:`quat_body_rate`. Samples whose optical quaternions are
    missing (NaN while tracking is lost) are left out, so the topic may have gaps; without
    one sample left (tracking lost throughout) the topic is not written and a warning says
    why. A trial too short for a single truth sample (at most ``2 h`` samples) is refused.
``/truth/movement`` (BROAD)
    ``geometry_msgs/msg/Vector3Stamped`` with ``x`` = the dataset's ``movement`` flag (1 during
    the movement phase where errors are scored, 0 otherwise), ``y = z = 0``, written only at
    the first sample and at every change of the flag: the flag holds from that stamp until
    the next message. :func:`flag_at` expands it to any stamps. A stamped vector rather than
    ``std_msgs/Bool`` (no header) so that the change carries the stamp of its sample and is
    read by the same array reader as every other topic; change-only because a per-sample
    copy would add ~1.7 MB (record + index) to a BROAD bag for 8 bits of information.

Angle outputs (CSV, ``gyro_kind``): many FOG drivers deliver angle increments (the angle
turned since the previous sample, rad or deg) or the integrated angle (a heading) instead of
a rate. They become Imu rates with the stamp spacing as the integration interval,
``ω_k = Δθ_k / (t_k − t_{k−1})``, so that integrating the written rates over their stamps
(backward rectangle) gives back the logged angle; an integrated angle is unwrapped first
(period 2π) and its first sample, which has no interval, is dropped. ``rate_hz`` replaces
the stamp spacing by 1/rate_hz; a stated nominal rate that disagrees with the median stamp
spacing by more than :data:`NOMINAL_RATE_TOLERANCE` gives a warning (a mis-set sample rate
scales every angle: 1000 Hz declared, 962.4 Hz delivered turns 180° into 173°). Gyro
column ``_`` (or ``-``) is an axis without a gyro (zeros), e.g. a single-axis heading FOG.

The BROAD data are CC BY 4.0 (Laidig, Caruso, Cereatti, Seel, Data 2021, 6(7), 72); the
converter writes that attribution into the MCAP metadata record ``attribution``.
"""

from __future__ import annotations

import csv
import math
import os
import struct
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import BagWriteError, ConfigError
from fog_drift_compensator.fileio import atomic_path
from fog_drift_compensator.frames import (
    DPH_PER_RADPS,
    G0,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    wxyz_to_xyzw,
)
from fog_drift_compensator.io.mcap import (
    _MAGIC,
    _OP_DATA_END,
    _OP_FOOTER,
    _OP_METADATA,
    _OP_METADATA_INDEX,
    _OP_STATISTICS,
    _OP_SUMMARY_OFFSET,
    _record,
    _s,
)
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays

__all__ = [
    'BROAD_ATTRIBUTION',
    'CsvMapping',
    'DECIMALS',
    'TIME_UNITS',
    'GYRO_UNITS',
    'ACCEL_UNITS',
    'ANGLE_UNITS',
    'GYRO_KINDS',
    'NOMINAL_RATE_TOLERANCE',
    'angles_to_rates',
    'add_mcap_metadata',
    'check_input_file',
    'convert_broad',
    'convert_csv',
    'flag_at',
    'quat_body_rate',
    'read_broad',
    'read_csv',
]

#: Factors to ns / rad/s / m/s^2.
TIME_UNITS = {'s': 1e9, 'ms': 1e6, 'us': 1e3, 'ns': 1.0}
GYRO_UNITS = {'rad/s': 1.0, 'deg/s': math.pi / 180.0, 'deg/h': 1.0 / DPH_PER_RADPS}
ACCEL_UNITS = {'m/s2': 1.0, 'g': G0}  # standard gravity (CGPM 1901)
#: Factors to rad of angle outputs (increments or integrated angle).
ANGLE_UNITS = {'rad': 1.0, 'deg': math.pi / 180.0}
#: What the gyro columns hold: a rate, the angle per sample, or the integrated angle.
GYRO_KINDS = ('rate', 'increment', 'angle')
#: Stamp spacing and a stated nominal rate may disagree by this fraction before a warning.
NOMINAL_RATE_TOLERANCE = 0.005
#: Decimal separators of the values (``CsvMapping.decimal``, ``--decimal``).
DECIMALS = ('.', ',')
#: Gyro column names of an axis without a gyro (written as zeros); ``_`` needs no quoting
#: on a command line (``-,-,1`` must be given as ``--gyro-cols=-,-,1``).
NO_GYRO_COLS = ('_', '-')

BROAD_ATTRIBUTION = {
    'dataset': 'BROAD - Berlin Robust Orientation Estimation Assessment Dataset',
    'citation': (
        'D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD - A Benchmark for Robust Inertial '
        'Orientation Estimation", Data 2021, 6(7), 72, doi:10.3390/data6070072'
    ),
    'license': 'CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/)',
    'credit': 'Data recorded by Kai Brands and converted by Daniel Laidig',
    'source': 'https://github.com/dlaidig/broad',
    'changes': (
        'converted to MCAP by fog_drift_compensator (fogdc convert): imu_mag uT -> T, '
        'opt_quat [w,x,y,z] -> Imu orientation [x,y,z,w], angular rate derived from opt_quat '
        '(/truth/angular_velocity), movement flag as /truth/movement x'
    ),
}


def check_input_file(path: str | os.PathLike[str]) -> None:
    """Raise ConfigError unless ``path`` is a file; a directory is named as one."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f'{path}: is a directory, not a CSV or .mat file')
    if not path.exists():
        raise ConfigError(f'{path}: no such file')
    if not path.is_file():
        raise ConfigError(f'{path}: not a regular file; give a CSV or .mat file')


# ------------------------------------------------------------------------------------------
# CSV
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CsvMapping:
    """Which CSV columns hold what, in which units.

    Columns are header names, or 0-based indices when the file has no header row.

    Attributes
    ----------
    gyro_cols : three columns x, y, z of the gyro (``_`` or ``-``: no gyro on the axis, zeros).
    gyro_unit : one of :data:`GYRO_UNITS` for rates, :data:`ANGLE_UNITS` for angle kinds
        (the default ``'rad/s'`` stands for ``'rad'`` there).
    gyro_kind : ``'rate'``, ``'increment'`` (angle per sample) or ``'angle'`` (integrated
        angle, e.g. heading; unwrapped), see the module docstring.
    time_col : time column; None means uniform sampling at ``rate_hz`` from t = 0.
    time_unit : one of :data:`TIME_UNITS`.
    rate_hz : sampling rate when there is no time column; for angle kinds also allowed with
        a time column, where 1/rate_hz replaces the stamp spacing as the integration
        interval (and is checked against it).
    nominal_rate_hz : the rate the sensor is stated to deliver; a warning when the median
        stamp spacing disagrees by more than :data:`NOMINAL_RATE_TOLERANCE`.
    accel_cols, accel_unit : optional acceleration columns (zeros when absent).
    temp_col : optional temperature column (degC), written as ``sensor_msgs/Temperature``.
    quat_cols, quat_order : optional orientation quaternion, ``'wxyz'`` or ``'xyzw'``.
    frame_id : header frame id.
    delimiter : None sniffs ``,``, ``;``, tab or whitespace (not ``,`` with a decimal comma).
    decimal : decimal separator of the values, ``'.'`` or ``','`` (European exports,
        ``0,0125``); it cannot be the delimiter. With ``','`` a value holding a ``'.'`` is
        not a number (a thousands separator, or point and comma numbers mixed: ambiguous).
    """

    gyro_cols: tuple[str, str, str] = ('gx', 'gy', 'gz')
    gyro_unit: str = 'rad/s'
    gyro_kind: str = 'rate'
    time_col: str | None = 't'
    time_unit: str = 's'
    rate_hz: float | None = None
    accel_cols: tuple[str, str, str] | None = None
    accel_unit: str = 'm/s2'
    temp_col: str | None = None
    quat_cols: tuple[str, str, str, str] | None = None
    quat_order: str = 'wxyz'
    frame_id: str = 'imu_link'
    delimiter: str | None = None
    nominal_rate_hz: float | None = None
    decimal: str = '.'

    def __post_init__(self) -> None:
        if self.time_unit not in TIME_UNITS:
            raise ConfigError(f'time unit {self.time_unit!r}: use one of {list(TIME_UNITS)}')
        if self.gyro_kind not in GYRO_KINDS:
            raise ConfigError(f'gyro kind {self.gyro_kind!r}: use one of {list(GYRO_KINDS)}')
        if self.gyro_kind != 'rate':
            if self.gyro_unit == 'rad/s':  # the default: the angle is in rad
                object.__setattr__(self, 'gyro_unit', 'rad')
            if self.gyro_unit not in ANGLE_UNITS:
                raise ConfigError(f'gyro unit {self.gyro_unit!r} for {self.gyro_kind} '
                                  f'outputs: use one of {list(ANGLE_UNITS)}')
        elif self.gyro_unit not in GYRO_UNITS:
            raise ConfigError(f'gyro unit {self.gyro_unit!r}: use one of {list(GYRO_UNITS)}')
        if all(c in NO_GYRO_COLS for c in self.gyro_cols):
            raise ConfigError('every gyro column is a no-gyro placeholder: name at least one')
        if self.nominal_rate_hz is not None and not (
                math.isfinite(self.nominal_rate_hz) and self.nominal_rate_hz > 0):
            raise ConfigError(f'nominal rate must be a positive number, got '
                              f'{self.nominal_rate_hz}')
        if self.decimal not in DECIMALS:
            raise ConfigError(f"decimal separator {self.decimal!r}: use '.' or ','")
        if self.decimal == self.delimiter:
            raise ConfigError(
                f'decimal separator {self.decimal!r} and delimiter {self.delimiter!r} are the '
                f'same: a value like 0{self.decimal}5 would be split in two; choose another '
                "--delimiter (e.g. ';' with --decimal ,)")
        if self.accel_unit not in ACCEL_UNITS:
            raise ConfigError(f'accel unit {self.accel_unit!r}: use one of {list(ACCEL_UNITS)}')
        if self.quat_order not in ('wxyz', 'xyzw'):
            raise ConfigError(f"quaternion order {self.quat_order!r}: use 'wxyz' or 'xyzw'")
        for name, cols, n in (
            ('gyro', self.gyro_cols, 3),
            ('accel', self.accel_cols, 3),
            ('quaternion', self.quat_cols, 4),
        ):
            if cols is not None and len(cols) != n:
                raise ConfigError(f'{name} needs {n} columns, got {len(cols)}: {list(cols)}')
        if self.time_col is not None and self.rate_hz is not None and self.gyro_kind == 'rate':
            raise ConfigError(
                f'both a time column ({self.time_col!r}) and a sampling rate ({self.rate_hz} '
                f'Hz) given: use one (time_col=None for uniform sampling)'
            )
        if self.time_col is None and self.rate_hz is None:
            raise ConfigError('no time column: give the sampling rate (--rate-hz)')
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f'rate_hz must be a positive number, got {self.rate_hz}')


def _sniff_delimiter(first: str, decimal: str = '.') -> str | None:
    for d in (',', ';', '\t'):
        if d in first and d != decimal:
            return d
    return None  # whitespace


def _split(lines: list[str], delimiter: str | None) -> list[list[str]]:
    if delimiter is None:
        return [ln.split() for ln in lines]
    return [[c.strip() for c in row] for row in csv.reader(lines, delimiter=delimiter)]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _with_point(cells: list[str], decimal: str) -> list[str]:
    """``cells`` as ``float`` reads them: with a decimal comma ``'0,5'`` becomes ``'0.5'``
    and a cell that holds a ``'.'`` becomes ``''`` (not a number, see ``CsvMapping``)."""
    if decimal == '.':
        return cells
    return ['' if '.' in c else c.replace(',', '.') for c in cells]


def _decimal_hint(cell: str, decimal: str, delimiter: str | None) -> str:
    """The note of a non-numeric ``cell`` that the other decimal separator explains."""
    if decimal == ',' and '.' in cell:
        return " (with --decimal , a '.' is not a decimal point)"
    if (decimal == '.' and delimiter != ',' and ',' in cell and '.' not in cell
            and _is_number(cell.replace(',', '.'))):
        return ' (a decimal comma? pass --decimal ,)'
    return ''


def read_csv(
    path: str | os.PathLike[str], mapping: CsvMapping
) -> tuple[ImuArrays, ScalarArrays | None]:
    """Read an IMU CSV file into arrays (SI units, int64 ns stamps).

    Raises
    ------
    ConfigError
        A missing path or a directory, unreadable or empty file, missing columns (the
        message lists those present), ragged rows, non-numeric or non-finite values (row and
        column named), times that do not increase.
    """
    path = Path(path)
    check_input_file(path)
    try:
        text = path.read_text(encoding='utf-8-sig')
    except FileNotFoundError as err:
        raise ConfigError(f'{path}: no such file') from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f'{path}: cannot read as a text CSV file ({err})') from err
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith('#')]
    if not lines:
        raise ConfigError(f'{path}: empty CSV file')
    delimiter = (mapping.delimiter if mapping.delimiter is not None
                 else _sniff_delimiter(lines[0], mapping.decimal))
    try:
        rows = _split(lines, delimiter)
    except csv.Error as err:
        raise ConfigError(f'{path}: malformed CSV ({err})') from err
    has_header = not all(_is_number(c.replace(mapping.decimal, '.')) for c in rows[0])
    if has_header:
        header, body, first_line = rows[0], rows[1:], 2
    else:
        header, body, first_line = [str(i) for i in range(len(rows[0]))], rows, 1
    if not body:
        raise ConfigError(f'{path}: no data rows')
    width = len(header)
    for i, row in enumerate(body):
        if len(row) != width:
            raise ConfigError(
                f'{path}: line {first_line + i} has {len(row)} fields, the header {width}'
            )
    index = {name: i for i, name in enumerate(header)}

    def col_index(name: str, what: str) -> int:
        if name in index:
            return index[name]
        if not has_header and name.isdigit() and int(name) < width:
            return int(name)
        shown = ', '.join(header) if has_header else f'0..{width - 1} (no header row)'
        option = {'time': '--time-col', 'gyro': '--gyro-cols', 'accel': '--accel-cols',
                  'temperature': '--temp-col', 'quaternion': '--quat-cols'}.get(what)
        hint = f' (name it with {option})' if option and has_header else ''
        raise ConfigError(f'{path}: {what} column {name!r} not found; columns: {shown}{hint}')

    def column(name: str, what: str) -> np.ndarray:
        j = col_index(name, what)
        cells = [row[j] for row in body]
        numbers = _with_point(cells, mapping.decimal)
        try:
            values = np.array(numbers, dtype=np.float64)
        except ValueError:
            for i, c in enumerate(numbers):
                if not _is_number(c):
                    raise ConfigError(
                        f'{path}: non-numeric value {cells[i]!r} in {what} column {name!r} at '
                        f'line {first_line + i}'
                        f'{_decimal_hint(cells[i], mapping.decimal, delimiter)}'
                    ) from None
            raise  # pragma: no cover - float() and numpy agree
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ConfigError(
                f'{path}: non-finite value {cells[i]!r} in {what} column {name!r} at line '
                f'{first_line + i}'
            )
        return values

    n = len(body)
    if mapping.time_col is not None:
        j = col_index(mapping.time_col, 'time')
        cells = [row[j] for row in body]
        stamp = None
        if mapping.time_unit != 's' and all(c.lstrip('-').isdigit() for c in cells):
            ints = np.array([int(c) for c in cells], dtype=np.int64)  # exact integer times
            factor = int(TIME_UNITS[mapping.time_unit])
            if np.abs(ints).max(initial=0) > (2**63 - 1) // factor:
                raise ConfigError(f'{path}: time values overflow int64 nanoseconds')
            stamp = ints * factor
        if stamp is None:
            t = column(mapping.time_col, 'time')
            stamp_f = np.round(t * TIME_UNITS[mapping.time_unit])
            if np.abs(stamp_f).max(initial=0) >= 2**63:
                raise ConfigError(f'{path}: time values overflow int64 nanoseconds')
            stamp = stamp_f.astype(np.int64)
        steps = np.diff(stamp)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ConfigError(
                f'{path}: time column {mapping.time_col!r} does not increase at line '
                f'{first_line + i + 1} ({cells[i]} -> {cells[i + 1]})'
            )
        if stamp[0] < 0:
            raise ConfigError(f'{path}: negative times cannot be stored as ROS stamps')
    else:
        assert mapping.rate_hz is not None  # checked in CsvMapping.__post_init__
        stamp = np.round(np.arange(n) * (1e9 / mapping.rate_hz)).astype(np.int64)

    gyro = np.stack([np.zeros(n) if c in NO_GYRO_COLS else column(c, 'gyro')
                     for c in mapping.gyro_cols], axis=1)
    if mapping.time_col is not None:
        _check_nominal_rate(stamp, mapping, path)
    keep = slice(None)
    if mapping.gyro_kind == 'rate':
        gyro *= GYRO_UNITS[mapping.gyro_unit]
    else:
        if n < 2:
            raise ConfigError(f'{path}: angle outputs need at least 2 samples')
        gyro = angles_to_rates(gyro * ANGLE_UNITS[mapping.gyro_unit], stamp,
                               mapping.gyro_kind, mapping.rate_hz)
        if mapping.gyro_kind == 'angle':
            keep = slice(1, None)  # the first angle has no interval
            gyro = gyro[1:]
    if mapping.accel_cols is not None:
        acc = np.stack([column(c, 'accel') for c in mapping.accel_cols], axis=1)
        acc *= ACCEL_UNITS[mapping.accel_unit]
    else:
        acc = np.zeros((n, 3))
    ocov = np.zeros((n, 9))
    if mapping.quat_cols is not None:
        q = np.stack([column(c, 'quaternion') for c in mapping.quat_cols], axis=1)
        quat = wxyz_to_xyzw(q) if mapping.quat_order == 'wxyz' else q
    else:
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        ocov[:, 0] = -1.0  # REP 145: orientation not provided
    stamp = stamp[keep]
    imu = ImuArrays(
        stamp_ns=stamp,
        orientation=quat[keep],
        angular_velocity=gyro,
        linear_acceleration=acc[keep],
        orientation_covariance=ocov[keep],
        frame_id=mapping.frame_id,
    )
    temp = None
    if mapping.temp_col is not None:
        temp = ScalarArrays(
            stamp.copy(), column(mapping.temp_col, 'temperature')[keep], None,
            mapping.frame_id
        )
    return imu, temp


def _check_nominal_rate(stamp: np.ndarray, mapping: CsvMapping, path) -> None:
    """Warn when the median stamp spacing and a stated rate (``nominal_rate_hz``, or
    ``rate_hz`` overriding the stamps) disagree by more than NOMINAL_RATE_TOLERANCE."""
    if stamp.shape[0] < 2:
        return
    stamp_hz = 1e9 / float(np.median(np.diff(stamp)))
    for what, hz in (('nominal rate', mapping.nominal_rate_hz),
                     ('--rate-hz', mapping.rate_hz)):
        if hz is None:
            continue
        off = hz / stamp_hz - 1.0
        if abs(off) > NOMINAL_RATE_TOLERANCE:
            used = ('the stamps are used as the integration interval' if what != '--rate-hz'
                    else f'1/{hz:g} s is used as the integration interval (as asked)')
            warnings.warn(
                f'{path}: the stamp spacing gives {stamp_hz:.6g} Hz, the {what} is {hz:g} Hz '
                f'({100 * off:+.2f} %, more than {100 * NOMINAL_RATE_TOLERANCE:g} %); a '
                f'mis-set sample rate scales every integrated angle by that much: {used}',
                stacklevel=3)


def angles_to_rates(angle_rad: np.ndarray, stamp_ns: np.ndarray, kind: str,
                    rate_hz: float | None = None) -> np.ndarray:
    """Rates (N, 3) rad/s from angle increments or an integrated angle (rad), see the module
    docstring.

    ``kind='increment'``: ``ω_k = Δθ_k / dt_k`` with ``dt_k = t_k − t_{k−1}`` (the first
    sample: the median spacing). ``kind='angle'``: the angle is unwrapped (period 2π) and
    ``ω_k = (θ_k − θ_{k−1}) / dt_k``; row 0 has no interval and is NaN (callers drop it).
    ``rate_hz``: every ``dt_k = 1 / rate_hz`` instead of the stamp spacing.
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    n = a.shape[0]
    if kind not in ('increment', 'angle'):
        raise ConfigError(f'angle kind {kind!r}: use increment or angle')
    if rate_hz is not None:
        dt = np.full(n, 1.0 / float(rate_hz))
    else:
        steps = np.diff(np.asarray(stamp_ns, dtype=np.int64)).astype(np.float64) * 1e-9
        dt = np.concatenate([[float(np.median(steps)) if steps.size else np.nan], steps])
    if kind == 'increment':
        return a / dt[:, None]
    u = np.unwrap(a, axis=0, period=2.0 * math.pi)
    out = np.full_like(u, np.nan)
    out[1:] = np.diff(u, axis=0) / dt[1:, None]
    return out


# ------------------------------------------------------------------------------------------
# Quaternions -> body rate
# ------------------------------------------------------------------------------------------


def quat_body_rate(q_wxyz: np.ndarray, rate_hz: float, half_width: int = 2) -> np.ndarray:
    """Body-frame angular rate from sampled orientation quaternions (central difference).

    With ``q_k`` the sensor-to-reference rotation (``v_ref = q v_body q*``), a body-frame rate
    ω held over ``dt`` gives ``q_{k+1} = q_k ⊗ exp(ω dt / 2)``. Over the window
    ``[k - h, k + h]`` the central estimate is

        ω_k = 2 log(q_{k-h}^{-1} ⊗ q_{k+h}) / (2 h dt),

    with ``log`` of a unit quaternion ``(cos(θ/2), u sin(θ/2))`` equal to ``u θ / 2``; the
    relative quaternion is taken with ``w >= 0`` (shortest rotation, so the sign ambiguity
    of q does not matter). ``h = 1`` is the plain central difference; a larger ``h`` averages
    the optical noise, which differentiation amplifies, at the cost of bandwidth.

    Parameters
    ----------
    q_wxyz : (N, 4) unit quaternions ``[w, x, y, z]``; NaN rows (lost tracking) allowed.
    rate_hz : sampling rate.
    half_width : h >= 1 samples.

    Returns
    -------
    (N, 3) float64 rad/s; NaN for the first and last h samples and wherever either end of
    the window is not finite.
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ConfigError(f'quaternions must be (N, 4), got shape {q.shape}')
    h = int(half_width)
    if h < 1:
        raise ConfigError(f'half_width must be >= 1, got {half_width}')
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ConfigError(f'rate_hz must be positive, got {rate_hz}')
    n = q.shape[0]
    out = np.full((n, 3), np.nan)
    if n <= 2 * h:
        return out
    q = wxyz_to_xyzw(quat_normalize(q))
    # conjugate = inverse of a unit quaternion
    dq = quat_multiply(quat_conjugate(q[: n - 2 * h]), q[2 * h :])
    dq *= np.where(dq[:, 3:] < 0.0, -1.0, 1.0)
    v = dq[:, :3]
    sin_half = np.linalg.norm(v, axis=1)
    theta = 2.0 * np.arctan2(sin_half, dq[:, 3])
    with np.errstate(invalid='ignore', divide='ignore'):
        # θ/sin(θ/2) -> 2 as θ -> 0: use the limit below 1e-12 to stay finite
        scale = np.where(sin_half > 1e-12, theta / np.where(sin_half > 0, sin_half, 1.0), 2.0)
    out[h : n - h] = v * scale[:, None] * (rate_hz / (2 * h))
    return out


# ------------------------------------------------------------------------------------------
# BROAD
# ------------------------------------------------------------------------------------------


@dataclass
class BroadTrial:
    """One BROAD trial as arrays (SI units); sample k at k / rate_hz seconds."""

    name: str
    rate_hz: float
    imu: ImuArrays
    mag: Vector3Arrays
    truth_rate: Vector3Arrays
    movement: Vector3Arrays
    info: str
    #: (N,) bool: the optical quaternion of the sample is missing (NaN: tracking lost)
    lost: np.ndarray


def read_broad(path: str | os.PathLike[str], half_width: int = 2) -> BroadTrial:
    """Load a BROAD ``.mat`` trial (``scipy.io.loadmat(path, squeeze_me=True)``).

    Raises
    ------
    ConfigError
        A missing path or a directory, not a readable .mat file, required fields missing or
        misshapen, or at most ``2 * half_width`` samples (not one truth sample).
    """
    import scipy.io

    path = Path(path)
    check_input_file(path)
    try:
        d = scipy.io.loadmat(path, squeeze_me=True)
    except Exception as err:  # scipy raises ValueError, TypeError, OSError, ... on bad files
        raise ConfigError(f'{path}: not a readable .mat file ({err})') from err
    need = {'imu_gyr': 3, 'imu_acc': 3, 'imu_mag': 3, 'opt_quat': 4}
    arrays = {}
    for key, width in need.items():
        if key not in d:
            raise ConfigError(f'{path}: field {key!r} missing; not a BROAD trial')
        a = np.asarray(d[key], dtype=np.float64)
        if a.size == 0 or a.shape == (width,):  # no sample, one sample: squeezed by loadmat
            a = a.reshape(-1, width)
        if a.ndim != 2 or a.shape[1] != width:
            raise ConfigError(f'{path}: {key} must be (N, {width}), got {a.shape}')
        arrays[key] = a
    n = arrays['imu_gyr'].shape[0]
    if any(a.shape[0] != n for a in arrays.values()):
        raise ConfigError(f'{path}: fields have different lengths')
    if 'sampling_rate' not in d:
        raise ConfigError(f'{path}: field sampling_rate missing; not a BROAD trial')
    rate = float(d['sampling_rate'])
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f'{path}: invalid sampling_rate {rate}')
    if n <= 2 * half_width:  # no window [k - h, k + h] fits: not one truth sample
        raise ConfigError(f'{path}: {n} sample{"" if n == 1 else "s"}, too short: the truth '
                          f'rate needs more than 2 x --truth-half-width = {2 * half_width} '
                          'samples')
    movement = np.asarray(d.get('movement', np.zeros(n)), dtype=np.float64).reshape(-1)
    if movement.shape[0] != n:
        raise ConfigError(f'{path}: movement has {movement.shape[0]} samples, expected {n}')
    stamp = np.round(np.arange(n) * (1e9 / rate)).astype(np.int64)
    q = arrays['opt_quat']
    lost = ~np.isfinite(q).all(axis=1)
    quat = wxyz_to_xyzw(q).copy()
    quat[lost] = [0.0, 0.0, 0.0, 1.0]
    ocov = np.zeros((n, 9))
    ocov[lost, 0] = -1.0  # REP 145: orientation unknown for this sample
    frame = 'imu'
    imu = ImuArrays(
        stamp_ns=stamp,
        orientation=quat,
        angular_velocity=arrays['imu_gyr'],
        linear_acceleration=arrays['imu_acc'],
        orientation_covariance=ocov,
        frame_id=frame,
    )
    rate_truth = quat_body_rate(q, rate, half_width)
    ok = np.isfinite(rate_truth).all(axis=1)
    info = str(d.get('info', ''))
    return BroadTrial(
        name=path.stem,
        rate_hz=rate,
        imu=imu,
        mag=Vector3Arrays(stamp.copy(), arrays['imu_mag'] * 1e-6, None, frame),
        truth_rate=Vector3Arrays(stamp[ok], rate_truth[ok], None, frame),
        movement=_changes(stamp, movement, frame),
        info=info,
        lost=lost,
    )


def _changes(stamp: np.ndarray, flag: np.ndarray, frame: str) -> Vector3Arrays:
    """The first sample and every change of ``flag`` as Vector3Stamped x values."""
    if flag.shape[0] == 0:
        return Vector3Arrays(stamp[:0], np.zeros((0, 3)), None, frame)
    idx = np.concatenate([[0], np.flatnonzero(np.diff(flag) != 0) + 1])
    xyz = np.zeros((idx.shape[0], 3))
    xyz[:, 0] = flag[idx]
    return Vector3Arrays(stamp[idx], xyz, None, frame)


def flag_at(stamp_ns: np.ndarray, changes: Vector3Arrays) -> np.ndarray:
    """Value of a change-only flag topic (e.g. ``/truth/movement``) at the given stamps.

    The flag is ``changes.xyz[i, 0]`` from ``changes.stamp_ns[i]`` until the next change;
    stamps before the first change get 0.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    i = np.searchsorted(changes.stamp_ns, stamp_ns, side='right') - 1
    out = np.zeros(stamp_ns.shape[0])
    ok = i >= 0
    out[ok] = changes.xyz[i[ok], 0]
    return out


# ------------------------------------------------------------------------------------------
# Writing
# ------------------------------------------------------------------------------------------

def add_mcap_metadata(src: Path, dst: Path, name: str, data: dict[str, str]) -> None:
    """Copy the MCAP file ``src`` to ``dst`` (may be ``src`` itself) with a Metadata record
    ``name`` added; ``dst`` is written atomically (``fileio.atomic_path``).

    ``io.writer.McapWriter`` has no metadata call, so the record is spliced in: the data
    section is copied unchanged up to its DataEnd record, the Metadata record (op 0x0C)
    follows, and the summary is re-emitted with a MetadataIndex (op 0x0D), the Statistics
    metadata count, new SummaryOffset records and footer CRC (MCAP spec). Offsets stored in
    the summary point into the unchanged data section, so they stay valid.
    """
    size = src.stat().st_size
    with src.open('rb') as f:
        f.seek(size - 8 - 29)
        tail = f.read(37)
        if tail[-8:] != _MAGIC or tail[0] != _OP_FOOTER:
            raise BagWriteError(f'{src}: not a finished MCAP file')
        summary_start, summary_offset_start, _crc = struct.unpack_from('<QQI', tail, 9)
        if summary_start == 0:
            raise BagWriteError(f'{src}: MCAP without summary; cannot add metadata')
        f.seek(summary_start - 13)
        data_end = f.read(13)
        if data_end[0] != _OP_DATA_END:
            raise BagWriteError(f'{src}: unexpected MCAP layout (no DataEnd before summary)')
        end = summary_offset_start if summary_offset_start else size - 37
        f.seek(summary_start)
        summary = f.read(end - summary_start)
        records: list[tuple[int, bytes]] = []
        pos = 0
        while pos < len(summary):
            op = summary[pos]
            (ln,) = struct.unpack_from('<Q', summary, pos + 1)
            body = bytearray(summary[pos + 9 : pos + 9 + ln])
            # Statistics: metadata_count u32 at 8+2+4+4
            if op == _OP_STATISTICS and len(body) >= 22:
                (count,) = struct.unpack_from('<I', body, 18)
                struct.pack_into('<I', body, 18, count + 1)
            records.append((op, bytes(body)))
            pos += 9 + ln
        meta_map = b''.join(_s(k) + _s(v) for k, v in data.items())
        meta_rec = _record(_OP_METADATA, _s(name) + struct.pack('<I', len(meta_map)) + meta_map)
        # written to a temp beside dst, moved onto it at the end (dst may be src itself)
        with atomic_path(dst, 'output', BagWriteError) as tmp:
            with tmp.open('wb') as out:
                f.seek(0)
                remaining = summary_start - 13
                while remaining:
                    block = f.read(min(remaining, 1 << 22))
                    if not block:
                        raise BagWriteError(f'{src}: short read')
                    out.write(block)
                    remaining -= len(block)
                meta_pos = out.tell()
                out.write(meta_rec)
                out.write(data_end)
                new_summary_start = out.tell()
                index_body = struct.pack('<QQ', meta_pos, len(meta_rec)) + _s(name)
                records.append((_OP_METADATA_INDEX, index_body))
                crc = 0
                groups: list[tuple[int, int, int]] = []
                for op, rec_body in records:
                    blob = _record(op, rec_body)
                    if groups and groups[-1][0] == op:
                        g = groups[-1]
                        groups[-1] = (op, g[1], g[2] + len(blob))
                    else:
                        groups.append((op, out.tell(), len(blob)))
                    crc = zlib.crc32(blob, crc)
                    out.write(blob)
                new_offset_start = out.tell()
                offs = b''.join(_record(_OP_SUMMARY_OFFSET, struct.pack('<BQQ', *g))
                                for g in groups)
                crc = zlib.crc32(offs, crc)
                out.write(offs)
                head = struct.pack('<BQQQ', _OP_FOOTER, 20, new_summary_start, new_offset_start)
                crc = zlib.crc32(head, crc)
                out.write(head + struct.pack('<I', crc) + _MAGIC)


def _write(
    out: Path,
    write_fn: Callable[[object], None],
    metadata: dict[str, dict[str, str]] | None = None,
) -> None:
    """Write through McapWriter into a temp name beside ``out``, add metadata, replace."""
    from fog_drift_compensator.io.writer import McapWriter

    out = Path(out)
    if out.suffix.lower() != '.mcap':
        raise ConfigError(f'{out}: the output must be an .mcap file')
    if not out.parent.exists():
        raise ConfigError(f'{out.parent}: output directory does not exist')
    with atomic_path(out, 'output') as stage:
        with McapWriter(stage) as writer:
            write_fn(writer)
        for name, data in (metadata or {}).items():
            add_mcap_metadata(stage, stage, name, data)


def convert_csv(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    mapping: CsvMapping,
    imu_topic: str = '/imu/data_raw',
    temp_topic: str = '/imu/temperature',
) -> dict[str, int]:
    """CSV -> MCAP. Returns message counts per topic."""
    imu, temp = read_csv(path, mapping)

    def write(w) -> None:
        w.write_imu(imu_topic, imu)
        if temp is not None:
            w.write_temperature(temp_topic, temp)

    meta = {'source': {'file': Path(path).name, 'converter': 'fogdc convert (csv)'}}
    _write(Path(out), write, meta)
    counts = {imu_topic: len(imu)}
    if temp is not None:
        counts[temp_topic] = len(temp)
    return counts


def convert_broad(
    path: str | os.PathLike[str], out: str | os.PathLike[str], half_width: int = 2
) -> dict[str, int]:
    """BROAD ``.mat`` trial -> MCAP (topics in the module docstring). Returns counts."""
    trial = read_broad(path, half_width)
    truth = len(trial.truth_rate) > 0
    if not truth:
        valid = int((~trial.lost).sum())
        why = ('no valid optical samples (opt_quat is NaN throughout: tracking lost)'
               if valid == 0 else
               f'no truth rate: {valid} of {len(trial.imu)} optical samples valid, no two of '
               f'them 2 x --truth-half-width = {2 * half_width} samples apart')
        warnings.warn(f'{path}: {why}; /truth/angular_velocity is not written', stacklevel=2)

    def write(w) -> None:
        w.write_imu('/imu/data_raw', trial.imu)
        w.write_magnetic_field('/imu/mag', trial.mag)
        if truth:
            w.write_vector3('/truth/angular_velocity', trial.truth_rate)
        w.write_vector3('/truth/movement', trial.movement)

    attribution = dict(BROAD_ATTRIBUTION)
    attribution['trial'] = trial.name
    attribution['sampling_rate_hz'] = repr(trial.rate_hz)
    attribution['truth_rate_half_width_samples'] = str(int(half_width))
    attribution['movement_topic'] = '/truth/movement: x = flag, one message per change'
    _write(Path(out), write, {'attribution': attribution})
    counts = {'/imu/data_raw': len(trial.imu), '/imu/mag': len(trial.mag)}
    if truth:
        counts['/truth/angular_velocity'] = len(trial.truth_rate)
    counts['/truth/movement (changes)'] = len(trial.movement)
    return counts
