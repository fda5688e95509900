"""The Compensator's inputs, built the same way by the ROS node and by ``fogdc replay``.

DESIGN.md "one pipeline, two drivers": the node (a streaming driver: Imu samples one by one
or in small batches, side inputs arriving asynchronously) and replay (a batch driver: arrays
of a whole chunk) both turn their samples into the arrays :meth:`Compensator.process` takes
with the objects of this module, so a bag gives the same numbers live and replayed
(``tests/test_node_replay_equivalence.py``). Nothing here estimates anything and nothing
imports rclpy.

- :class:`TimeBase`: the strictly increasing time the core sees, from header stamps (clock
  jumps back, gaps, rate changes). One compiled state machine serves both drivers.
- :class:`HeldInput`: a side input (temperature, reference rate, external stationary flag)
  held for each Imu sample: the last value stamped at or before the sample, not older than
  a timeout (the timeout only looks back: a value stamped after the sample is not used for
  it). Values are grouped by clock epoch (see below).
- :func:`orientation_ok` / :func:`orientation_rows`: the orientation rule (the message's
  quaternion when it carries one, else the fixed ``mounting``, else NaN).
- :func:`accel_rows`: the acceleration input, None when the messages mark it absent.
- :func:`header_stamps_unusable`: the rule by which both drivers, set to ``auto``, stamp
  the samples with their arrival times (replay: the bag's log times; the node: the
  middleware's receive times) instead of header stamps that do not increase.

Clock epochs. A stamp more than ``jump_threshold_s`` before the previous one starts a new
clock epoch (a bag loop, a clock reset): the Imu stream's epochs are counted by its
:class:`TimeBase`, each side input counts its own from its own stamps. Epoch k of a side
input serves epoch k of the Imu stream, so a value from before a reset is not held into the
samples after it once the input has reset too, and a value stamped after the reset that
arrives early is kept for them. An input that saw no reset (silent across it, then resuming
with later stamps) serves the new Imu epochs from its newest epoch, by stamp as always. A
side input's first value belongs to the Imu epoch in which it arrives (replay: the first
epoch). The result does not depend on how the streams interleave as long as each value
arrives before the Imu samples stamped after it (a bag played in log-time order, values
logged no later than their stamps), which is what makes replay equal the node.

Stamps of held values are compared in integer nanoseconds (exact, the same in both drivers);
the time base works in float seconds ``sec + nanosec * 1e-9`` (:func:`stamp_s`), the value a
node computes from a ``builtin_interfaces/Time``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fog_drift_compensator.jit import njit

__all__ = [
    'EVENTS',
    'EVENT_BACKWARDS',
    'EVENT_DUPLICATE',
    'EVENT_GAP',
    'EVENT_JUMP_BACKWARDS',
    'EVENT_NON_FINITE_STAMP',
    'EVENT_RATE_CHANGE',
    'HeldInput',
    'ImuClock',
    'TimeBase',
    'accel_rows',
    'header_stamps_unusable',
    'increasing_arrivals',
    'hold_last',
    'orientation_ok',
    'orientation_rows',
    'stamp_s',
    'stamps_s',
]

#: Step events reported by :class:`TimeBase` (code = index + 1; 0 = no event).
EVENT_JUMP_BACKWARDS = 'time_jump_backwards'
EVENT_DUPLICATE = 'duplicate_stamp'
EVENT_BACKWARDS = 'backwards_stamp'
EVENT_GAP = 'gap'
EVENT_RATE_CHANGE = 'rate_change'
EVENT_NON_FINITE_STAMP = 'non_finite_stamp'
EVENTS = (
    EVENT_JUMP_BACKWARDS,
    EVENT_DUPLICATE,
    EVENT_BACKWARDS,
    EVENT_GAP,
    EVENT_RATE_CHANGE,
    EVENT_NON_FINITE_STAMP,
)
_NS = 1_000_000_000

#: :func:`header_stamps_unusable`: the header stamps are unusable when at least this share
#: of them does not increase on the previous one ...
STAMPS_BAD_FRACTION = 0.5
#: ... while at least this share of the arrival times does.
STAMPS_ARRIVAL_FRACTION = 0.99


def header_stamps_unusable(stamp_ns, arrival_ns) -> int | None:
    """How many of these header stamps do not increase, when that makes them unusable.

    ``stamp_ns`` are the header stamps of the first Imu messages of a stream, ``arrival_ns``
    the times the same messages arrived (a bag's log times, the middleware's receive times),
    int64 ns. When at least :data:`STAMPS_BAD_FRACTION` of the header stamps do not increase
    on the previous one while at least :data:`STAMPS_ARRIVAL_FRACTION` of the arrival times
    do (a driver that leaves ``header.stamp`` at zero, or stamps with a coarse clock: the
    compensator would refuse nearly every sample as not later than the one before), the
    number of those stamps; else ``None`` (keep the header stamps). Fewer than three
    messages: ``None``.
    """
    h = np.asarray(stamp_ns, dtype=np.int64)
    a = np.asarray(arrival_ns, dtype=np.int64)
    if h.size < 3 or a.size != h.size:
        return None
    dh = np.diff(h)
    da = np.diff(a)
    bad = int(np.count_nonzero(dh <= 0))
    if bad < STAMPS_BAD_FRACTION * dh.size:
        return None
    if np.count_nonzero(da > 0) < STAMPS_ARRIVAL_FRACTION * da.size:
        return None
    return bad


#: :func:`increasing_arrivals`: an arrival time this little (ns) behind the previous one is
#: the batching's, not a clock step ...
ARRIVAL_REORDER_TOLERANCE_NS = 50_000_000
#: ... and is moved to this long (ns) after it: more than the float64 resolution of a stamp
#: in seconds since 1970 (2.4e-7 s), so the compensator sees it later.
ARRIVAL_MIN_STEP_NS = 1_000


def increasing_arrivals(arrival_ns: list[int], last_ns: int) -> int:
    """Arrival times used as stamps (``stamp_source`` receive), made strictly increasing in
    place: one that is not at least :data:`ARRIVAL_MIN_STEP_NS` after the one before, by
    less than :data:`ARRIVAL_REORDER_TOLERANCE_NS`, is set to that. Such an order comes from
    how they are read, not from the sensor: the message a callback brings is timed at the
    callback, later than those taken from the queue behind it and after its own arrival, and
    messages taken in one burst arrive within the float resolution of a stamp; each was
    refused as a duplicate or earlier stamp (a lost angle increment). A larger step back
    (the system clock set back) is left as it is, for the time base. ``last_ns``: the
    previous batch's last arrival time (-1 at the start); returns this batch's."""
    last = int(last_ns)
    for k, r in enumerate(arrival_ns):
        r = int(r)
        if last >= 0 and r < last + ARRIVAL_MIN_STEP_NS and last - r < \
                ARRIVAL_REORDER_TOLERANCE_NS:
            r = last + ARRIVAL_MIN_STEP_NS
        arrival_ns[k] = r
        last = r
    return last


def stamp_s(sec: int, nanosec: int) -> float:
    """Header stamp (sec, nanosec) -> float seconds, as both drivers compute it."""
    return sec + nanosec * 1e-9


def stamps_s(stamp_ns) -> np.ndarray:
    """int64 ns stamps -> float seconds, bit-identical to :func:`stamp_s` of (sec, nanosec)."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    return (ns // _NS).astype(np.float64) + (ns % _NS).astype(np.float64) * 1e-9


# ------------------------------------------------------------------------------ time base
# state: [offset_s, last_s (NaN = none), nominal_dt_s (NaN = none), off_count, off_sum, epoch]
@njit(cache=True, nogil=True)
def _timebase_kernel(t, state, jump, gap_factor, tol, confirm, out_t, out_code, out_epoch):
    offset, last, nominal = state[0], state[1], state[2]
    off_count, off_sum, epoch = state[3], state[4], state[5]
    for k in range(t.shape[0]):
        ts = t[k]
        code = 0
        if not np.isfinite(ts):
            out_t[k] = ts
            out_code[k] = 6
            out_epoch[k] = epoch
            continue
        if np.isnan(last):
            last = ts
        else:
            dt = ts - last
            if dt <= 0.0:
                if dt < -jump:
                    step = nominal if (np.isfinite(nominal) and nominal != 0.0) else 1e-3
                    offset += last - ts + step
                    last = ts
                    off_count = 0.0
                    epoch += 1.0
                    code = 1
                elif dt == 0.0:
                    code = 2
                else:
                    code = 3
            else:
                last = ts
                if np.isnan(nominal):
                    nominal = dt
                elif dt > gap_factor * nominal:
                    code = 4
                    off_count = 0.0
                elif abs(dt - nominal) > tol * nominal:
                    off_count += 1.0
                    off_sum += dt
                    if off_count >= confirm:
                        nominal = off_sum / off_count
                        off_count = 0.0
                        off_sum = 0.0
                        code = 5
                else:
                    off_count = 0.0
                    off_sum = 0.0
                    nominal = nominal + 0.01 * (dt - nominal)
        out_t[k] = ts + offset
        out_code[k] = code
        out_epoch[k] = epoch
    state[0], state[1], state[2] = offset, last, nominal
    state[3], state[4], state[5] = off_count, off_sum, epoch


class TimeBase:
    """Map header stamps onto the strictly increasing time base the core sees.

    A stamp more than ``jump_threshold_s`` before the previous one is a time jump (a bag
    played with ``--loop``, a clock reset): the offset is moved so that the mapped time goes
    on one nominal step after the last one, the clock epoch is counted and the event is
    reported. The model is not reset: the sensor is the same. Smaller backward steps and
    repeated stamps are passed through unchanged (the core rejects them as samples) and
    reported. Forward steps above ``gap_factor`` nominal steps are gaps; a new step length
    held for ``confirm`` samples is a rate change (the nominal step then follows it).

    :meth:`map` takes a whole array (replay's chunks, the node's batches), :meth:`update`
    one stamp; both run the same compiled state machine, so the result does not depend on
    how the stamps are split into calls.

    Parameters
    ----------
    jump_threshold_s : float
        Backward step that counts as a time jump, s.
    gap_factor : float
        A step above ``gap_factor * nominal`` is a gap.
    rate_tolerance : float
        Relative step deviation that starts a rate-change candidate.
    confirm : int
        Number of consecutive off-nominal steps that confirm a rate change.
    """

    def __init__(
        self,
        jump_threshold_s: float = 1.0,
        gap_factor: float = 5.0,
        rate_tolerance: float = 0.3,
        confirm: int = 20,
    ) -> None:
        self.jump_threshold_s = float(jump_threshold_s)
        self.gap_factor = float(gap_factor)
        self.rate_tolerance = float(rate_tolerance)
        self.confirm = int(confirm)
        self._state = np.array([0.0, math.nan, math.nan, 0.0, 0.0, 0.0])

    def reset(self) -> None:
        """Forget the stamp history (the offset too); the epoch count is kept."""
        epoch = self._state[5]
        self._state[:] = (0.0, math.nan, math.nan, 0.0, 0.0, epoch)

    @property
    def offset_s(self) -> float:
        """Current offset added to the stamps, s."""
        return float(self._state[0])

    @property
    def last_s(self) -> float | None:
        """Last stamp of a forward step or jump (None before the first one)."""
        v = float(self._state[1])
        return None if math.isnan(v) else v

    @property
    def nominal_dt_s(self) -> float | None:
        """Nominal step from the stamps (None before two samples), s."""
        v = float(self._state[2])
        return None if math.isnan(v) else v

    @property
    def epoch(self) -> int:
        """Number of time jumps seen (the clock epoch of the last stamp)."""
        return int(self._state[5])

    @property
    def nominal_rate_hz(self) -> float:
        """Current nominal input rate from the stamps (0 before two samples)."""
        dt = self.nominal_dt_s
        return 1.0 / dt if dt else 0.0

    def map(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Map stamps (s, in arrival order).

        Returns
        -------
        (t_core, code, epoch) : (N,) float64 time for the core; (N,) int8 event code
        (0 none, i + 1 for ``EVENTS[i]``); (N,) int64 clock epoch of each stamp.
        """
        t = np.ascontiguousarray(t_s, dtype=np.float64).reshape(-1)
        n = t.shape[0]
        out_t = np.empty(n)
        code = np.zeros(n, dtype=np.int8)
        epoch = np.empty(n, dtype=np.int64)
        _timebase_kernel(t, self._state, self.jump_threshold_s, self.gap_factor,
                         self.rate_tolerance, float(self.confirm), out_t, code, epoch)
        return out_t, code, epoch

    def update(self, t_s: float) -> tuple[float, str | None]:
        """Classify the step to ``t_s``; return (time for the core, event or None)."""
        out_t, code, _ = self.map(np.array([t_s], dtype=np.float64))
        c = int(code[0])
        return float(out_t[0]), (EVENTS[c - 1] if c else None)


# ------------------------------------------------------------------------------ held inputs
def _epoch_starts(stamp_ns: np.ndarray, last_ns: int | None, jump_ns: int) -> list[int]:
    """Indices where a new clock epoch starts: a stamp more than ``jump_ns`` before the
    largest stamp since the previous start (``last_ns``: that largest stamp so far)."""
    starts: list[int] = []
    n = stamp_ns.shape[0]
    i = 0
    run = last_ns
    while i < n:
        seg = stamp_ns[i:]
        if run is None:
            run = int(seg[0])
        prev = np.maximum.accumulate(np.concatenate([np.array([run], dtype=np.int64), seg]))
        bad = np.flatnonzero(seg - prev[:-1] < -jump_ns)
        if bad.size == 0:
            break
        j = i + int(bad[0])
        starts.append(j)
        run = int(stamp_ns[j])
        i = j + 1
    return starts


class HeldInput:
    """A side input held for each Imu sample: the last value stamped at or before it.

    For a sample stamped ``t`` (in clock epoch ``e``) the held value is the value of epoch
    ``e`` with the largest stamp ``s <= t`` (of equal stamps, the last one added), if
    ``t - s <= timeout_s``; otherwise NaN ("not available"). See the module docstring for
    the clock epochs; an input with no epoch ``e`` (yet) serves it from its newest older
    epoch.

    Parameters
    ----------
    width : values per stamp (1 for a temperature or a flag, 3 for a rate).
    timeout_s : oldest usable value, s.
    jump_threshold_s : backward stamp step that starts a new clock epoch of this input, s
        (the node's ``time_jump_threshold_s``).
    own_clock : False for an input without stamps of its own (``std_msgs/Bool``): the caller
        stamps each value and gives its epoch.
    """

    def __init__(self, width: int = 1, timeout_s: float = math.inf,
                 jump_threshold_s: float = 1.0, own_clock: bool = True) -> None:
        self.width = int(width)
        self.timeout_s = timeout_s
        self.jump_threshold_s = jump_threshold_s
        self.own_clock = bool(own_clock)
        self.clear()

    @property
    def timeout_s(self) -> float:
        return self._timeout_s

    @timeout_s.setter
    def timeout_s(self, value: float) -> None:
        self._timeout_s = float(value)
        self._timeout_ns = (round(self._timeout_s * 1e9) if math.isfinite(self._timeout_s)
                            else None)

    @property
    def jump_threshold_s(self) -> float:
        return self._jump_s

    @jump_threshold_s.setter
    def jump_threshold_s(self, value: float) -> None:
        self._jump_s = float(value)
        # no jump detection for an infinite threshold (int64 max: never exceeded)
        self._jump_ns = round(self._jump_s * 1e9) if math.isfinite(self._jump_s) else 2**62

    def clear(self) -> None:
        """Forget every value."""
        self._epoch: int | None = None  # epoch of the last value added
        self._run_ns: int | None = None  # largest stamp of the current epoch
        # epoch -> (stamps int64 sorted, values (M, width)); built lazily
        self._stamps: dict[int, np.ndarray] = {}
        self._values: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return sum(int(s.shape[0]) for s in self._stamps.values())

    def add(self, stamp_ns: int, value, epoch: int = 0) -> None:
        """Add one value (arrival order). ``epoch``: the Imu epoch now (used for the first
        value of an input with its own clock, and for every value of one without)."""
        s = int(stamp_ns)
        v = np.asarray(value, dtype=np.float64).reshape(1, self.width)
        if not self.own_clock:
            e = int(epoch)
        else:  # one value: the rule of _epoch_starts without the arrays
            if self._epoch is None:
                self._epoch = int(epoch)
            elif self._run_ns is not None and s - self._run_ns < -self._jump_ns:
                self._epoch += 1
                self._run_ns = None
            self._run_ns = s if self._run_ns is None else max(self._run_ns, s)
            e = self._epoch
        self._append(e, np.array([s], dtype=np.int64), v)

    def extend(self, stamp_ns, values, epoch: int = 0) -> None:
        """Add values in arrival order (replay: a whole topic at once)."""
        st = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        v = np.asarray(values, dtype=np.float64).reshape(st.shape[0], self.width)
        if st.shape[0] == 0:
            return
        if not self.own_clock:
            self._append(int(epoch), st, v)
            return
        if self._epoch is None:
            self._epoch = int(epoch)
        starts = _epoch_starts(st, self._run_ns, self._jump_ns)
        bounds = [0, *starts, st.shape[0]]
        for k in range(len(bounds) - 1):
            a, b = bounds[k], bounds[k + 1]
            if k > 0:
                self._epoch += 1
                self._run_ns = None
            if b > a:
                seg = st[a:b]
                mx = int(seg.max())
                self._run_ns = mx if self._run_ns is None else max(self._run_ns, mx)
                self._append(self._epoch, seg, v[a:b])

    def _append(self, epoch: int, st: np.ndarray, v: np.ndarray) -> None:
        old = self._stamps.get(epoch)
        if old is not None:
            st = np.concatenate([old, st])
            v = np.concatenate([self._values[epoch], v])
        if st.shape[0] > 1 and np.any(st[1:] < st[:-1]):
            order = np.argsort(st, kind='stable')  # equal stamps keep arrival order
            st, v = st[order], v[order]
        self._stamps[epoch] = st
        self._values[epoch] = v

    def lookup(self, t_ns, epoch, out: np.ndarray | None = None) -> np.ndarray:
        """Held value for each sample: (N,) stamps in ns and (N,) epochs (or one int).

        Returns (N, width) float64 (``out`` when given), NaN where nothing is held.
        """
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        n = t.shape[0]
        if out is None:
            out = np.empty((n, self.width))
        out = out.reshape(n, self.width)
        ep = np.asarray(epoch, dtype=np.int64)
        if n == 0:
            return out
        if ep.ndim == 0:
            self._lookup_epoch(int(ep), t, out)
            return out
        first = int(ep[0])
        if int(ep[-1]) == first and (n < 3 or bool(np.all(ep == first))):
            self._lookup_epoch(first, t, out)  # the usual case: one epoch
            return out
        for e in np.unique(ep).tolist():
            sel = np.flatnonzero(ep == e)
            part = np.empty((sel.shape[0], self.width))
            self._lookup_epoch(int(e), t[sel], part)
            out[sel] = part
        return out

    def _serving(self, e: int) -> int | None:
        """The epoch of this input that serves Imu epoch ``e``: ``e``, else the newest one
        before it (an input that saw no reset, e.g. silent across it)."""
        if e in self._stamps:
            return e
        older = [k for k in self._stamps if k < e]
        return max(older) if older else None

    def _lookup_epoch(self, e: int, t: np.ndarray, out: np.ndarray) -> None:
        se = self._serving(e)
        vs = None if se is None else self._stamps[se]
        if se is None or vs is None or vs.shape[0] == 0:
            out.fill(np.nan)
            return
        vals = self._values[se]
        timeout = self._timeout_ns
        i = np.searchsorted(vs, t, side='right') - 1
        if t.shape[0] == 1:  # the node's one-sample batches: no temporary arrays
            k = int(i[0])
            if k >= 0 and (timeout is None or int(t[0]) - int(vs[k]) <= timeout):
                out[0] = vals[k]
            else:
                out.fill(np.nan)
            return
        ok = i >= 0
        i = np.maximum(i, 0)
        if timeout is not None:
            ok &= (t - vs[i]) <= timeout
        out[:] = vals[i]
        out[~ok] = np.nan

    def prune(self, t_ns: int, epoch: int) -> None:
        """Drop what no later sample (stamp >= ``t_ns``, epoch >= ``epoch``) can use.

        The node calls it after each batch to keep the memory bounded; the results of
        later lookups are unchanged (a dropped value would be older than the timeout).
        """
        se = self._serving(int(epoch))
        if se is None:
            return
        for e in [e for e in self._stamps if e < se]:
            del self._stamps[e]
            del self._values[e]
        epoch = se
        vs = self._stamps[se]
        if self._timeout_ns is None:
            return
        cut = int(np.searchsorted(vs, t_ns - self._timeout_ns, side='left'))
        # keep the last value before the cut too: a timeout raised later may use it
        cut = max(0, cut - 1)
        if cut:
            self._stamps[epoch] = vs[cut:]
            self._values[epoch] = self._values[epoch][cut:]


class ImuClock:
    """Stamps for a side input without a header (``std_msgs/Bool``), the node's way.

    The node stamps such a value 1 ns after the stamp (in the clock epoch) of the last Imu
    sample it processed before the value arrived, so that it serves the samples after that
    one. For a bag, "before" is the log time: feed the Imu stream in log-time order with
    :meth:`advance`, then :meth:`stamp` the values whose log times fall up to the end of
    what was fed (in log-time order too).
    """

    def __init__(self) -> None:
        self._log: np.ndarray = np.zeros(0, dtype=np.int64)
        self._stamp: np.ndarray = np.zeros(0, dtype=np.int64)
        self._epoch: np.ndarray = np.zeros(0, dtype=np.int64)
        self._last: tuple[int, int] | None = None  # (stamp, epoch) before self._log[0]

    def advance(self, log_ns, stamp_ns, epoch) -> None:
        """The next Imu samples in log-time order: log times, header stamps, clock epochs."""
        if self._log.shape[0]:
            self._last = (int(self._stamp[-1]), int(self._epoch[-1]))
        self._log = np.asarray(log_ns, dtype=np.int64).reshape(-1)
        self._stamp = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        self._epoch = np.broadcast_to(np.asarray(epoch, dtype=np.int64), self._log.shape)

    def stamp(self, log_ns) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(has, stamp_ns, epoch) for values logged at ``log_ns`` (after the samples fed
        before the last :meth:`advance`); ``has`` is False before the first Imu sample."""
        lt = np.asarray(log_ns, dtype=np.int64).reshape(-1)
        k = np.searchsorted(self._log, lt, side='right') - 1  # an Imu at the same time: first
        has = k >= 0
        st = np.where(has, self._stamp[np.maximum(k, 0)] if self._log.shape[0] else 0, 0)
        ep = np.where(has, self._epoch[np.maximum(k, 0)] if self._log.shape[0] else 0, 0)
        if self._last is not None:
            st = np.where(has, st, self._last[0])
            ep = np.where(has, ep, self._last[1])
            has = np.ones_like(has)
        return has, st.astype(np.int64) + 1, ep.astype(np.int64)


def hold_last(stamp_ns, value_stamp_ns, values, timeout_s: float = math.inf) -> np.ndarray:
    """Causal zero-order hold: for each stamp, the last value stamped at or before it.

    The one-epoch case of :class:`HeldInput` (no clock jump among the stamps).

    Parameters
    ----------
    stamp_ns : (N,) int64 query stamps.
    value_stamp_ns : (M,) int64 stamps of the values (any order; equal stamps: the last).
    values : (M,) or (M, k) values.
    timeout_s : a value older than this is not available (NaN).

    Returns
    -------
    (N,) or (N, k) float64, NaN before the first value or past the timeout.
    """
    v = np.asarray(values, dtype=np.float64)
    h = HeldInput(1 if v.ndim == 1 else v.shape[1], timeout_s, math.inf)
    h.extend(value_stamp_ns, v.reshape(v.shape[0], -1))
    out = h.lookup(stamp_ns, 0)
    return out[:, 0] if v.ndim == 1 else out


# ------------------------------------------------------------------------------ orientation
def orientation_ok(x: float, y: float, z: float, w: float, cov0: float) -> bool:
    """Whether an Imu message carries an orientation.

    sensor_msgs/Imu: ``orientation_covariance[0] == -1`` means "no orientation"; a zero,
    far-from-unit or non-finite quaternion is treated the same way.
    """
    n2 = x * x + y * y + z * z + w * w
    return cov0 != -1.0 and 0.25 < n2 < 4.0  # also False for NaN


def orientation_rows(q_xyzw, cov0=None, mounting: Sequence[float] | None = None
                     ) -> np.ndarray | None:
    """Orientation per sample (sensor->ENU, [x, y, z, w]) as the core takes it.

    The message's quaternion where :func:`orientation_ok`, else the fixed ``mounting``
    (the node parameter), else NaN. ``cov0``: (N,) ``orientation_covariance[0]`` (None: not
    known, taken as carrying an orientation). Returns None when no sample has one (the
    core then gets no orientation).
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    n2 = x * x + y * y + z * z + w * w
    has = (n2 > 0.25) & (n2 < 4.0)
    if cov0 is not None:
        has &= np.asarray(cov0, dtype=np.float64) != -1.0
    if np.all(has):
        return q
    if mounting is None:
        if not np.any(has):
            return None
        fill = np.full(4, np.nan)
    else:
        fill = np.asarray(mounting, dtype=np.float64).reshape(4)
    return np.where(has[:, None], q, fill[None, :])


def accel_rows(accel, cov0=None):
    """The acceleration rows for :meth:`Compensator.process`, or None when every message
    marks its acceleration absent (``linear_acceleration_covariance[0] == -1``, REP 145: a
    gyro-only driver, whose NaN or zeros there are no specific force and would be refused
    or taken for free fall). ``cov0``: that first covariance entry per message, or None
    (unknown: the rows as they are). The node applies the rule per batch in its message
    loop.
    """
    if cov0 is not None and len(cov0) and bool(np.all(np.asarray(cov0) == -1.0)):
        return None
    return accel
