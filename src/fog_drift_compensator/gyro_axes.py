"""Which axes of an (N, 3) rate record carry a gyro (issue 13, item 1).

Many FOG units are single-axis (heading) or two-axis; their drivers still fill a 3-axis
``sensor_msgs/Imu`` with zeros (or NaN) on the axes without a gyro. ``gyro_axes`` is
``'auto'`` (the axes whose rate is neither constant nor all NaN over the first window) or
an explicit list such as ``('z',)``. Either way an axis that is constant, all NaN, has
non-finite samples or goes dead part-way through (its rate stuck at one value, or NaN,
from some sample to the end for at least a window) is left out, with a note saying why;
none of these makes a command fail.

Core module (no rclpy): :func:`check_axes` (a whole record) is used by ``fogdc allan`` and
``fogdc diagnose``; :class:`AxisGate` (the same rule online, sample by sample) by the node and
``fogdc replay``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES
from fog_drift_compensator.jit import njit

__all__ = ['FIRST_WINDOW_MIN_SAMPLES', 'FIRST_WINDOW_S', 'AxisCheck', 'AxisGate', 'GateStep',
           'check_axes', 'fill_nonfinite', 'parse_gyro_axes']

#: length of the first window the ``auto`` choice looks at, s ...
FIRST_WINDOW_S = 10.0
#: ... and at least this many samples (and never more than the record)
FIRST_WINDOW_MIN_SAMPLES = 100


def parse_gyro_axes(text: str | Sequence[str] | None) -> str | tuple[str, ...]:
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
               t_s: np.ndarray | None = None, dropouts: float = 0.0) -> AxisCheck:
    """Decide which columns of ``rate`` (N, 3) carry a gyro.

    ``gyro_axes``: ``'auto'`` or a sequence of axis names (see :func:`parse_gyro_axes`).
    ``rate_hz`` sets the first window (:data:`FIRST_WINDOW_S`, at least
    :data:`FIRST_WINDOW_MIN_SAMPLES` samples); ``t_s`` (optional) puts times in the notes.
    ``dropouts``: an axis whose non-finite samples are at most this share of the record
    (and not a dead tail) keeps its gyro status, with a note; the caller drops them.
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
        if not fin.all() and np.count_nonzero(~fin) <= dropouts * n:
            c = int(np.count_nonzero(~fin))
            notes.append(f'axis {axis}: {c} non-finite rate sample{"s" if c > 1 else ""} '
                         f'({100.0 * c / n:.2g} % of {n}, first at {when(int(np.argmin(fin)))}'
                         '): dropped, the samples around them joined as across a gap')
        elif not fin.all():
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


# ------------------------------------------------------------------------------ online
# Per-axis modes of :class:`AxisGate`.
_UNDECIDED, _LIVE, _OUT, _DEAD = 0, 1, 2, 3
# Event codes the kernel writes per (sample, axis); 0 = nothing happened.
_EV_GYRO, _EV_CONSTANT, _EV_ALL_NAN, _EV_STUCK, _EV_NAN, _EV_BACK = 1, 2, 3, 4, 5, 6
# state rows (per axis, columns 0..2): mode, wmin, wmax, wfin, last, run_n, run_t0, nan_n, passed
# global row 9: [n_seen, t_first, decided]
_S_MODE, _S_WMIN, _S_WMAX, _S_WFIN, _S_LAST, _S_RUN, _S_RUN_T0, _S_NAN, _S_PASSED = range(9)
_S_GLOBAL = 9


@njit(cache=True)
def _gate_kernel(t, g, state, window_s, min_samples, through, events):
    """Returns the bit mask of the columns passed through on any sample (bits 0..2) plus 8
    when an event was written (``events`` is written only there; ``through`` everywhere)."""
    n = t.shape[0]
    flags = 0
    for i in range(n):
        ti = t[i]
        tfin = np.isfinite(ti)
        decided = state[_S_GLOBAL, 2] != 0.0
        if not decided:
            state[_S_GLOBAL, 0] += 1.0
            if tfin and np.isnan(state[_S_GLOBAL, 1]):
                state[_S_GLOBAL, 1] = ti
        for j in range(3):
            y = g[i, j]
            fin = np.isfinite(y)
            mode = state[_S_MODE, j]
            if fin:
                if state[_S_RUN, j] > 0.0 and y == state[_S_LAST, j]:
                    state[_S_RUN, j] += 1.0
                else:
                    state[_S_RUN, j] = 1.0
                    state[_S_RUN_T0, j] = ti
                state[_S_LAST, j] = y
                state[_S_NAN, j] = 0.0
            else:
                state[_S_NAN, j] += 1.0
                state[_S_RUN, j] = 0.0
            if mode == _UNDECIDED:
                if fin:
                    if state[_S_WFIN, j] == 0.0:
                        state[_S_WMIN, j] = y
                        state[_S_WMAX, j] = y
                    else:
                        state[_S_WMIN, j] = min(state[_S_WMIN, j], y)
                        state[_S_WMAX, j] = max(state[_S_WMAX, j], y)
                    state[_S_WFIN, j] += 1.0
            elif mode == _LIVE:
                if fin:
                    if (state[_S_RUN, j] >= min_samples
                            and ti - state[_S_RUN_T0, j] >= window_s):
                        state[_S_MODE, j] = _DEAD
                        events[i, j] = _EV_STUCK
                        flags |= 8
                elif state[_S_NAN, j] >= min_samples:
                    state[_S_MODE, j] = _DEAD
                    events[i, j] = _EV_NAN
                    flags |= 8
            elif mode == _DEAD:
                if fin and state[_S_RUN, j] == 1.0:  # a new value: the gyro is back
                    state[_S_MODE, j] = _LIVE
                    events[i, j] = _EV_BACK
                    flags |= 8
        if (not decided and tfin and state[_S_GLOBAL, 0] >= min_samples
                and ti - state[_S_GLOBAL, 1] >= window_s):
            state[_S_GLOBAL, 2] = 1.0
            flags |= 8
            for j in range(3):
                if state[_S_MODE, j] != _UNDECIDED:
                    continue
                if state[_S_WFIN, j] == 0.0:
                    state[_S_MODE, j] = _OUT
                    events[i, j] = _EV_ALL_NAN
                elif state[_S_WMAX, j] == state[_S_WMIN, j]:
                    state[_S_MODE, j] = _OUT
                    events[i, j] = _EV_CONSTANT
                else:
                    state[_S_MODE, j] = _LIVE
                    events[i, j] = _EV_GYRO
        for j in range(3):
            mode = state[_S_MODE, j]
            p = mode == _OUT or mode == _DEAD or (
                mode == _UNDECIDED and state[_S_NAN, j] >= min_samples)
            through[i, j] = p
            if p:
                state[_S_PASSED, j] += 1.0
                flags |= 1 << j
    return flags


@dataclass
class GateStep:
    """What :meth:`AxisGate.step` decided for N samples.

    Attributes
    ----------
    core_gyro : (N, 3) rates for the Compensator: the input, with 0 on the passed-through
        entries (the input array itself when nothing is passed through).
    through : (N, 3) bool, the entries passed through unchanged (no gyro on that axis);
        read-only (shared) when ``any_through`` is False.
    any_through : whether ``through`` has any True.
    notes : the axes left out (or back) in these samples, one sentence each, with why.
    decided_now : the ``auto`` decision was taken in these samples.
    """

    core_gyro: np.ndarray
    through: np.ndarray
    any_through: bool
    notes: list[str]
    decided_now: bool = False


class AxisGate:
    """The online ``gyro_axes`` rule shared by the node and ``fogdc replay``.

    Per sample and axis it says whether the axis carries a gyro (its rate goes through the
    Compensator) or is *passed through*: published unchanged (``corrected = input``, a
    non-finite input as 0, ``drift = 0``), its covariance marked by the driver, and fed to the
    Compensator as 0 so that no stuck or saturated value reaches the model.

    - An explicit list (``('z',)``): the other axes are passed through from the first sample.
    - ``'auto'``: every axis goes through the Compensator over the first window
      (:data:`FIRST_WINDOW_S` of stamps and at least :data:`FIRST_WINDOW_MIN_SAMPLES`
      samples, the window :func:`check_axes` looks at offline); at its last sample the axes
      whose rate stayed constant or NaN throughout are passed through from then on (an axis
      with no gyro outputs ``input - drift estimate`` over that first window only).
    - Any gyro axis that goes dead part-way (the same value for a whole window, or NaN for
      :data:`FIRST_WINDOW_MIN_SAMPLES` samples running) is passed through from there on, until
      its rate changes again. Shorter NaN runs are the Compensator's: the sample is rejected.

    The decisions depend on the sample sequence only (not on how it is cut into calls), so
    the node (1..max_batch samples a call) and replay (chunks) decide at the same samples.
    """

    def __init__(self, gyro_axes='auto', window_s: float = FIRST_WINDOW_S,
                 min_samples: int = FIRST_WINDOW_MIN_SAMPLES) -> None:
        req = parse_gyro_axes(gyro_axes) if isinstance(gyro_axes, (str, type(None))) \
            else parse_gyro_axes(list(gyro_axes))
        self.requested = req
        self.window_s = float(window_s)
        self.min_samples = int(min_samples)
        self.notes: list[str] = []
        self.ever_through = np.zeros(3, dtype=bool)
        self._went_dead = np.zeros(3, dtype=bool)
        self.reset()

    def reset(self) -> None:
        """Forget every decision (the node's ``~/reset``); explicit lists stay as given."""
        s = np.zeros((10, 3))
        s[_S_WMIN:_S_WMAX + 1] = np.nan
        s[_S_LAST] = np.nan
        s[_S_RUN_T0] = np.nan
        s[_S_GLOBAL] = (0.0, np.nan, 0.0)
        if self.requested == 'auto':
            s[_S_MODE] = _UNDECIDED
        else:
            s[_S_MODE] = [_LIVE if a in self.requested else _OUT for a in AXES]
            s[_S_GLOBAL, 2] = 1.0
        self._state = s
        self._t_first = math.nan
        self._last_through = s[_S_MODE] == _OUT
        self._min_f = float(self.min_samples)
        self._through_buf = np.zeros((0, 3), dtype=np.bool_)
        self._events_buf = np.zeros((0, 3), dtype=np.int8)
        self._none = np.zeros((0, 3), dtype=np.bool_)
        self.notes.clear()
        self.ever_through[:] = False
        self._went_dead[:] = False
        if self.requested != 'auto':
            out = [a for a in AXES if a not in self.requested]
            if out:
                self.notes.append(
                    f'gyro axes {",".join(self.requested)} (set): axis {", ".join(out)} '
                    'passed through unchanged (corrected = input, drift 0)')

    # ---------------------------------------------------------------- queries
    @property
    def decided(self) -> bool:
        return bool(self._state[_S_GLOBAL, 2])

    @property
    def axes(self) -> tuple[str, ...]:
        """The axes whose rate goes through the Compensator now (all three while undecided)."""
        mode = self._state[_S_MODE]
        return tuple(a for j, a in enumerate(AXES) if mode[j] in (_UNDECIDED, _LIVE))

    @property
    def through_now(self) -> np.ndarray:
        """(3,) bool: the axes passed through at the last sample."""
        return self._last_through.copy()

    @property
    def dead(self) -> tuple[str, ...]:
        """Gyro axes that are dead now (stuck or NaN)."""
        mode = self._state[_S_MODE]
        return tuple(a for j, a in enumerate(AXES) if mode[j] == _DEAD)

    @property
    def passed_samples(self) -> np.ndarray:
        """(3,) int: samples passed through per axis so far."""
        return self._state[_S_PASSED].astype(np.int64)

    def status(self) -> dict[str, str]:
        """Per axis ``'gyro'``, ``'undecided'``, ``'not requested'``, ``'no gyro'``, ``'dead'``
        (now) or ``'gyro (was dead)'``."""
        out = {}
        for j, a in enumerate(AXES):
            m = self._state[_S_MODE, j]
            if m == _UNDECIDED:
                out[a] = 'undecided'
            elif m == _OUT:
                out[a] = 'not requested' if self.requested != 'auto' else 'no gyro'
            elif m == _DEAD:
                out[a] = 'dead'
            else:
                out[a] = 'gyro (was dead)' if self._went_dead[j] else 'gyro'
        return out

    def report_axes(self) -> tuple[str, ...]:
        """Axes that carried a gyro on every sample (never passed through): the ones a
        report analyses."""
        return tuple(a for j, a in enumerate(AXES)
                     if not self.ever_through[j] and self._state[_S_MODE, j] != _OUT)

    # ---------------------------------------------------------------- the step
    def step(self, t_s: np.ndarray, gyro: np.ndarray) -> GateStep:
        """Decide for N samples in stream order (``t_s``: the Compensator's time, s)."""
        t = np.ascontiguousarray(t_s, dtype=np.float64)
        g = np.ascontiguousarray(gyro, dtype=np.float64)
        n = t.shape[0]
        if math.isnan(self._t_first) and n:
            fin = np.isfinite(t)
            if fin.any():
                self._t_first = float(t[np.argmax(fin)])
        if n > self._through_buf.shape[0]:  # buffers reused across calls (the node's hot path)
            self._through_buf = np.zeros((n, 3), dtype=np.bool_)
            self._events_buf = np.zeros((n, 3), dtype=np.int8)
            self._none = np.zeros((n, 3), dtype=np.bool_)
            self._none.flags.writeable = False
        through = self._through_buf[:n]
        events = self._events_buf[:n]
        flags = _gate_kernel(t, g, self._state, self.window_s, self._min_f, through, events)
        notes: list[str] = []
        decided_now = False
        if n:
            self._last_through[:] = through[-1]
        if flags & 8:
            for i, j in zip(*np.nonzero(events), strict=True):
                if events[i, j] == _EV_GYRO:  # not a note: the axes that stay are news only
                    decided_now = True  # when none is left out (node: an info line)
                    continue
                if events[i, j] in (_EV_CONSTANT, _EV_ALL_NAN):
                    decided_now = True
                notes.append(self._note(int(events[i, j]), AXES[j], float(t[i]),
                                        float(g[i, j])))
                if events[i, j] in (_EV_STUCK, _EV_NAN):
                    self._went_dead[j] = True
            self.notes.extend(notes)
            events[...] = 0
        if flags & 7:
            for j in range(3):
                if flags & (1 << j):
                    self.ever_through[j] = True
            through = through.copy()  # the caller's to keep
            return GateStep(np.where(through, 0.0, g), through, True, notes, decided_now)
        return GateStep(g, self._none[:n], False, notes, decided_now)

    def _note(self, code: int, axis: str, t: float, y: float) -> str:
        at = f't = {t - self._t_first:.6g} s' if math.isfinite(t) else 'a bad stamp'
        first = f'the first {self.window_s:g} s'
        s = self._state
        j = AXES.index(axis)
        if code == _EV_CONSTANT:
            return (f'axis {axis}: rate constant ({s[_S_WMIN, j]:.6g} rad/s) over {first} '
                    '(no gyro on this axis by the auto rule): passed through unchanged '
                    f'from {at} (corrected = input, drift 0)')
        if code == _EV_ALL_NAN:
            return (f'axis {axis}: rate NaN over {first} (no gyro on this axis by the auto '
                    f'rule): passed through from {at} (published as 0, drift 0)')
        if code == _EV_STUCK:
            return (f'axis {axis}: rate stuck at {y:.6g} rad/s for {self.window_s:g} s '
                    f'(gyro dead part-way): passed through unchanged from {at}')
        if code == _EV_NAN:
            return (f'axis {axis}: rate NaN for {self.min_samples} samples running (gyro '
                    f'dead part-way): passed through from {at} (published as 0, drift 0)')
        return f'axis {axis}: rate changes again at {at}: compensated again'

    def apply(self, step: GateStep, gyro: np.ndarray, corrected: np.ndarray,
              drift: np.ndarray) -> None:
        """In place: the passed-through entries get ``corrected = input`` (non-finite -> 0)
        and ``drift = 0``."""
        if not step.any_through:
            return
        th = step.through
        g = np.asarray(gyro, dtype=np.float64)
        corrected[th] = np.where(np.isfinite(g[th]), g[th], 0.0)
        drift[th] = 0.0
