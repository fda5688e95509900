"""Which axes of an (N, 3) rate record carry a gyro (issue 13, item 1).

Many FOG units are single-axis (heading) or two-axis; their drivers still fill a 3-axis
``sensor_msgs/Imu`` with zeros (or NaN) on the axes without a gyro. ``gyro_axes`` is
``'auto'`` (the axes whose rate is neither constant nor all NaN over the first window) or
an explicit list such as ``('z',)``. Either way an axis that is constant, all NaN, has
non-finite samples or goes dead part-way through (its rate stuck at one value, or NaN,
from some sample to the end for at least a window) is left out, with a note saying why;
none of these makes a command fail.

Core module (no rclpy): used by ``fogdc allan`` and ``fogdc diagnose``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES

__all__ = ['FIRST_WINDOW_MIN_SAMPLES', 'FIRST_WINDOW_S', 'AxisCheck', 'check_axes',
           'fill_nonfinite', 'parse_gyro_axes']

#: length of the first window the ``auto`` choice looks at, s ...
FIRST_WINDOW_S = 10.0
#: ... and at least this many samples (and never more than the record)
FIRST_WINDOW_MIN_SAMPLES = 100


def parse_gyro_axes(text: str | None) -> str | tuple[str, ...]:
    """``'auto'`` or a tuple of distinct axes from ``'auto'`` / ``'x,y,z'`` / ``'[z]'``."""
    if text is None:
        return 'auto'
    if not isinstance(text, str):
        text = ','.join(str(a) for a in text)
    s = text.strip().strip('[]').strip()
    if s.lower() == 'auto':
        return 'auto'
    axes = tuple(a.strip().strip('\'"').lower() for a in s.split(',') if a.strip())
    if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
        raise ConfigError(f'gyro axes must be auto or a comma list of distinct x, y, z; '
                          f'got {text!r}')
    return tuple(a for a in AXES if a in axes)


@dataclass
class AxisCheck:
    """Outcome of :func:`check_axes`.

    Attributes
    ----------
    axes : the axes to analyse, in x, y, z order.
    status : per axis ``'gyro'``, ``'not requested'``, ``'constant'``, ``'all NaN'``,
        ``'non-finite'`` or ``'dead'``.
    notes : one sentence per left-out axis (``axis y: ...; left out``).
    dead_from : per dead axis, the first sample index of the dead tail.
    """

    axes: tuple[str, ...]
    status: dict[str, str]
    notes: list[str] = field(default_factory=list)
    dead_from: dict[str, int] = field(default_factory=dict)


def _window(n: int, rate_hz: float | None) -> int:
    w = FIRST_WINDOW_MIN_SAMPLES
    if rate_hz is not None and np.isfinite(rate_hz) and rate_hz > 0:
        w = max(w, int(round(FIRST_WINDOW_S * rate_hz)))
    return max(2, min(n, w))


def _dead_tail(y: np.ndarray) -> int:
    """Index where the trailing run of one repeated value (or of NaN) starts."""
    fin = np.isfinite(y)
    if not fin[-1]:
        live = np.flatnonzero(fin)
        return 0 if live.size == 0 else int(live[-1]) + 1
    change = np.flatnonzero(y[1:] != y[:-1])
    return 0 if change.size == 0 else int(change[-1]) + 1


def check_axes(rate: np.ndarray, gyro_axes='auto', rate_hz: float | None = None,
               t_s: np.ndarray | None = None) -> AxisCheck:
    """Decide which columns of ``rate`` (N, 3) carry a gyro.

    ``gyro_axes``: ``'auto'`` or a sequence of axis names (see :func:`parse_gyro_axes`).
    ``rate_hz`` sets the first window (:data:`FIRST_WINDOW_S`, at least
    :data:`FIRST_WINDOW_MIN_SAMPLES` samples); ``t_s`` (optional) puts times in the notes.
    """
    req = parse_gyro_axes(gyro_axes) if isinstance(gyro_axes, str) else tuple(gyro_axes)
    rate = np.asarray(rate, dtype=np.float64)
    if rate.ndim != 2 or rate.shape[1] != 3:
        raise ConfigError(f'rates must be (N, 3), got {rate.shape}')
    n = rate.shape[0]
    win = _window(n, rate_hz)
    status: dict[str, str] = {}
    notes: list[str] = []
    dead_from: dict[str, int] = {}

    def when(i: int) -> str:
        if t_s is not None and 0 <= i < len(t_s):
            return f'sample {i} (t = {float(t_s[i] - t_s[0]):.6g} s)'
        if rate_hz:
            return f'sample {i} (t = {i / rate_hz:.6g} s)'
        return f'sample {i}'

    for j, axis in enumerate(AXES):
        y = rate[:, j]
        if req != 'auto' and axis not in req:
            status[axis] = 'not requested'
            continue
        fin = np.isfinite(y)
        first = y[:win]
        first_fin = first[np.isfinite(first)]
        if n == 0 or not fin.any():
            status[axis] = 'all NaN'
            notes.append(f'axis {axis}: all rates are NaN (no gyro on this axis); left out')
            continue
        if np.ptp(y[fin]) == 0:
            status[axis] = 'constant'
            notes.append(f'axis {axis}: rate constant ({float(y[fin][0]):.6g}) over the whole '
                         'record (no gyro on this axis); left out')
            continue
        if req == 'auto' and (first_fin.size == 0 or np.ptp(first_fin) == 0):
            what = ('NaN' if first_fin.size == 0 else
                    f'constant ({float(first_fin[0]):.6g})')
            status[axis] = 'constant' if first_fin.size else 'all NaN'
            notes.append(f'axis {axis}: rate {what} over the first {win} samples (no gyro '
                         'on this axis by the auto rule; name it in the gyro axes to '
                         'analyse it); left out')
            continue
        k = _dead_tail(y)
        if n - k >= win:
            status[axis] = 'dead'
            dead_from[axis] = k
            how = 'NaN' if not fin[-1] else f'stuck at {float(y[-1]):.6g}'
            notes.append(f'axis {axis}: the rate is {how} from {when(k)} to the end '
                         f'({n - k} of {n} samples): the gyro went dead part-way; left out')
            continue
        if not fin.all():
            status[axis] = 'non-finite'
            notes.append(f'axis {axis}: {int(np.count_nonzero(~fin))} non-finite rate '
                         f'samples (first at {when(int(np.argmin(fin)))}); left out')
            continue
        status[axis] = 'gyro'
    axes = tuple(a for a in AXES if status[a] == 'gyro')
    return AxisCheck(axes, status, notes, dead_from)


def fill_nonfinite(rate: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Copy of ``rate`` (N, 3) with non-finite samples replaced by the last finite value
    of their axis (0 before the first one, for an all-NaN axis everywhere), and one note per
    axis that had any. Lets alignment and interpolation run; :func:`check_axes` on the raw
    rates says which axes then stay out."""
    out = np.array(rate, dtype=np.float64, copy=True)
    notes: list[str] = []
    for j, axis in enumerate(AXES[:out.shape[1]]):
        y = out[:, j]
        bad = ~np.isfinite(y)
        if not bad.any():
            continue
        idx = np.where(bad, 0, np.arange(y.shape[0]))
        np.maximum.accumulate(idx, out=idx)
        filled = y[idx]
        filled[~np.isfinite(filled)] = 0.0
        out[:, j] = filled
        notes.append(f'axis {axis}: {int(bad.sum())} of {y.shape[0]} rate samples are not '
                     'finite; held at the last finite value for the alignment')
    return out, notes
