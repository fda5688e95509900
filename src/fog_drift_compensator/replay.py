"""Offline replay: run a bag through the node's own :class:`Compensator` (the second driver).

DESIGN.md "one pipeline, two drivers": the ROS node pushes one sample at a time, replay
pushes arrays of samples into the same object with the same inputs, so a replayed bag gives
the numbers the node would have given live (``tests/test_replay.py`` checks that replay and
a sample-by-sample loop over ``Compensator.process`` agree exactly).

Inputs the node would see, built the way the node builds them:

- Imu messages of ``imu_topic`` in header-stamp order. They are streamed with
  :func:`~fog_drift_compensator.io.reader.iter_imu_chunks` (log-time order) and re-sorted by
  stamp through a bounded reorder buffer of ``reorder_window`` messages, so memory stays
  bounded; a message delayed by more than that is passed in arrival order and the
  compensator rejects it as a non-increasing stamp, as the node would.
- temperature: the last ``sensor_msgs/Temperature`` value at or before each Imu stamp
  (causal hold), NaN when older than ``temperature_timeout_s`` or before the first one — the
  node's ``temperature_timeout_s`` rule.
- orientation when the message carries one (``orientation_covariance[0] != -1`` and a
  non-degenerate quaternion), else the node's ``mounting`` parameter, else NaN (only used
  for Earth-rate removal when ``latitude_deg`` is set).
- a reference rate topic (``reference_topic`` node parameter; TwistStamped / Odometry /
  Vector3Stamped) held causally with ``reference_timeout_s``.

Outputs per valid input sample (``CompensationResult.valid``): ``/imu/data_corrected``
(input header and stamp, corrected angular_velocity, orientation / acceleration and their
covariances copied, angular_velocity_covariance = input + drift variance as the node does,
the drift variance being the one at the end of each processed chunk) and ``/imu/drift``
(Vector3Stamped, rad/s).

Units: rates rad/s on the wire, deg/h in reports (FOG convention), stamps int64 ns.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.errors import BagReadError, ConfigError, FogDriftError
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays

__all__ = [
    'NODE_NAME',
    'NODE_PARAMETERS',
    'ParamFile',
    'Progress',
    'ReplayResult',
    'allan_deviation',
    'build_report',
    'heading_error_deg',
    'hold_last',
    'load_params',
    'replay_bag',
    'strapdown',
    'write_report',
]

#: Node name whose ``ros__parameters`` section ``--params`` reads (``/**`` is accepted too).
NODE_NAME = 'fog_drift_compensator'

#: Parameters owned by the ROS layer (``ros/params.py`` NODE_PARAMETER_SPECS). Listed here so
#: that replay runs without ROS message packages; a test checks the two lists agree. They are
#: expected in a node parameter file and are not warned about.
NODE_PARAMETERS = frozenset({
    'imu_topic', 'temperature_topic', 'reference_topic', 'reference_type',
    'stationary_topic', 'output_topic', 'drift_topic', 'output_reliability', 'state_file',
    'save_period_s', 'mounting', 'reference_timeout_s', 'stationary_timeout_s',
    'temperature_timeout_s', 'time_jump_threshold_s', 'gap_factor', 'imu_queue_depth',
    'max_batch',
})

#: Node-parameter defaults replay uses (same values as ``ros/params.py``).
NODE_DEFAULTS = {
    'imu_topic': '/imu/data_raw',
    'temperature_topic': '/imu/temperature',
    'reference_topic': '',
    'stationary_topic': '',
    'output_topic': '/imu/data_corrected',
    'drift_topic': '/imu/drift',
    'mounting': None,
    'reference_timeout_s': 0.1,
    'temperature_timeout_s': 5.0,
}

TRUTH_RATE_TOPIC = '/truth/angular_velocity'
TRUTH_DRIFT_TOPIC = '/truth/drift'


# ------------------------------------------------------------------------------ parameters
@dataclass
class ParamFile:
    """A node parameter file read for replay.

    Attributes
    ----------
    config : CompensatorConfig built from the algorithm parameters.
    node : dict of the node-only parameters found (topics, timeouts, state file...).
    unknown : sorted names that are neither algorithm nor node parameters.
    path : the file, or None for the defaults.
    """

    config: CompensatorConfig
    node: dict = field(default_factory=dict)
    unknown: tuple = ()
    path: str | None = None

    def node_value(self, name: str):
        """A node parameter from the file, else the node's default."""
        return self.node.get(name, NODE_DEFAULTS.get(name))


def load_params(path: str | os.PathLike | None) -> ParamFile:
    """Read the ``ros__parameters`` of node ``fog_drift_compensator`` from a ROS 2 YAML file.

    Sections ``/**`` (wildcard) and ``fog_drift_compensator`` / ``/fog_drift_compensator``
    are merged in that order (node-specific values win), as ``rclpy`` does for a params file.
    ``None`` gives the defaults.

    Raises
    ------
    ConfigError
        Missing or unreadable file, invalid YAML, no matching section, or a bad value (the
        message names the key and its allowed range).
    """
    if path is None:
        return ParamFile(CompensatorConfig())
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(f'cannot read parameter file {str(p)!r}: {err.strerror}') from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'parameter file {str(p)!r} is not valid YAML: {err}') from err
    if not isinstance(data, dict):
        raise ConfigError(f'parameter file {str(p)!r}: expected a mapping '
                          f"'{NODE_NAME}: ros__parameters: ...'")
    merged: dict = {}
    found = False
    for key in ('/**', NODE_NAME, '/' + NODE_NAME):
        sec = data.get(key)
        if sec is None:
            continue
        if not isinstance(sec, dict) or not isinstance(sec.get('ros__parameters', {}), dict):
            raise ConfigError(f'parameter file {str(p)!r}: section {key!r} must hold a '
                              "'ros__parameters' mapping")
        if 'ros__parameters' in sec:
            found = True
            merged.update(sec['ros__parameters'] or {})
    if not found:
        raise ConfigError(f"parameter file {str(p)!r} has no '{NODE_NAME}:' or '/**:' section "
                          f"with ros__parameters (sections: {', '.join(map(str, data))})")
    node = {k: v for k, v in merged.items() if k in NODE_PARAMETERS}
    algo = {k: v for k, v in merged.items() if k not in NODE_PARAMETERS}
    try:
        cfg = CompensatorConfig.from_params(algo, ignore_unknown=True)
    except ConfigError as err:
        raise ConfigError(f'parameter file {str(p)!r}: {err}') from err
    return ParamFile(cfg, node, tuple(cfg.unknown), str(p))


# ------------------------------------------------------------------------------ helpers
def hold_last(stamp_ns, value_stamp_ns, values, timeout_s: float = math.inf) -> np.ndarray:
    """Causal zero-order hold: for each stamp, the last value stamped at or before it.

    Parameters
    ----------
    stamp_ns : (N,) int64 query stamps.
    value_stamp_ns : (M,) int64 stamps of the values, non-decreasing.
    values : (M,) or (M, k) values.
    timeout_s : a value older than this is not available (NaN).

    Returns
    -------
    (N,) or (N, k) float64, NaN before the first value or past the timeout.
    """
    q = np.asarray(stamp_ns, dtype=np.int64)
    vs = np.asarray(value_stamp_ns, dtype=np.int64)
    v = np.asarray(values, dtype=np.float64)
    out = np.full((q.shape[0],) + v.shape[1:], np.nan)
    if vs.size == 0:
        return out
    i = np.searchsorted(vs, q, side='right') - 1
    ok = i >= 0
    if math.isfinite(timeout_s):
        age = (q - vs[np.maximum(i, 0)]) * 1e-9
        ok &= age <= timeout_s
    out[ok] = v[i[ok]]
    return out


def _orientation_of(chunk: ImuArrays, mounting) -> np.ndarray:
    """Orientation per message as the node takes it (``conversions.orientation_into``)."""
    q = chunk.orientation
    n2 = np.einsum('ij,ij->i', q, q)
    has = (n2 > 0.25) & (n2 < 4.0)
    if chunk.orientation_covariance is not None:
        has &= chunk.orientation_covariance[:, 0] != -1.0
    if np.all(has):
        return q
    fill = (np.asarray(mounting, dtype=np.float64) if mounting is not None
            else np.full(4, np.nan))
    return np.where(has[:, None], q, fill[None, :])


def _take(chunk: ImuArrays, sel) -> ImuArrays:
    def t(a):
        return None if a is None else a[sel]
    return ImuArrays(chunk.stamp_ns[sel], chunk.orientation[sel], chunk.angular_velocity[sel],
                     chunk.linear_acceleration[sel], t(chunk.orientation_covariance),
                     t(chunk.angular_velocity_covariance),
                     t(chunk.linear_acceleration_covariance), chunk.frame_id,
                     t(chunk.log_time_ns))


def _cat(parts: list[ImuArrays]) -> ImuArrays:
    if len(parts) == 1:
        return parts[0]

    def c(name):
        vals = [getattr(p, name) for p in parts]
        if any(v is None for v in vals):
            return None
        return np.concatenate(vals)
    return ImuArrays(c('stamp_ns'), c('orientation'), c('angular_velocity'),
                     c('linear_acceleration'), c('orientation_covariance'),
                     c('angular_velocity_covariance'), c('linear_acceleration_covariance'),
                     parts[0].frame_id, c('log_time_ns'))


def stamp_ordered(chunks, reorder_window: int = 4096, batch: int = 1) -> Iterator[ImuArrays]:
    """Re-sort a stream of Imu chunks by header stamp with a bounded buffer.

    The last ``reorder_window`` messages (in stamp order) of what has been seen are held back
    until the next chunk arrives, so a message at most that many messages late is put in
    its stamp place. The sort is stable (equal stamps keep arrival order). Pieces are
    coalesced so that every yielded batch but the first and last holds at least ``batch``
    messages
    (a reader may yield smaller pieces, e.g. one per MCAP chunk; fewer, larger compensator
    calls are cheaper). Memory: at most ``batch + reorder_window`` + one reader piece.
    """
    held: ImuArrays | None = None
    pending: list[ImuArrays] = []
    n_pending = 0
    for ch in chunks:
        if len(ch) == 0:
            continue
        pending.append(ch)
        n_pending += len(ch)
        if n_pending < batch:
            continue
        cur = _cat(([held] if held is not None else []) + pending)
        pending, n_pending = [], 0
        st = cur.stamp_ns
        if st.shape[0] > 1 and np.any(st[1:] < st[:-1]):
            cur = _take(cur, np.argsort(st, kind='stable'))
        n = len(cur)
        cut = max(0, n - reorder_window)
        if cut:
            yield _take(cur, slice(0, cut))
        held = _take(cur, slice(cut, n))
    rest = ([held] if held is not None else []) + pending
    if rest:
        cur = _cat(rest)
        st = cur.stamp_ns
        if st.shape[0] > 1 and np.any(st[1:] < st[:-1]):
            cur = _take(cur, np.argsort(st, kind='stable'))
        if len(cur):
            yield cur


class _BackgroundWriter:
    """Run the output writer's calls in one worker thread, overlapping them with the
    compensator (the writer packs records with numpy and compresses in its own pool, both
    mostly outside the GIL). At most ``depth`` batches wait; the first error is re-raised
    in the caller at the next submit or at close."""

    def __init__(self, writer, depth: int = 2) -> None:
        import queue
        import threading

        self.writer = writer
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name='fogdc-replay-writer',
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._q.get()
            if job is None:
                return
            if self._error is None:
                try:
                    for fn, args in job:
                        fn(*args)
                except BaseException as err:  # noqa: BLE001 - re-raised in the caller
                    self._error = err

    def _check(self) -> None:
        if self._error is not None:
            raise self._error

    def submit(self, job) -> None:
        self._check()
        self._q.put(job)

    def close(self) -> None:
        self._q.put(None)
        self._thread.join()
        self._check()
        self.writer.close()

    def abort(self) -> None:
        self._q.put(None)
        self._thread.join()
        self.writer.abort()


# ------------------------------------------------------------------------------ progress
class Progress:
    """Progress on stderr: a bar redrawn in place on a tty, plain periodic lines otherwise.

    Parameters
    ----------
    total : expected number of messages (None if unknown).
    stream : text stream (default ``sys.stderr``).
    min_interval_s : least time between two updates (tty 0.2 s; plain lines 2 s by default).
    """

    def __init__(self, total: int | None, stream=None, label: str = 'replay',
                 min_interval_s: float | None = None) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        isatty = getattr(self.stream, 'isatty', None)
        self.tty = bool(isatty and isatty())
        self.min_interval_s = (min_interval_s if min_interval_s is not None
                               else (0.2 if self.tty else 2.0))
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self.done = 0
        self.lines = 0

    def _text(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        if self.total:
            frac = min(1.0, self.done / self.total)
            if self.tty:
                bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
                return (f'{self.label} [{bar}] {100 * frac:5.1f} % {self.done}/{self.total} msgs '
                        f'{rate / 1e3:.0f} k msg/s')
            return (f'{self.label}: {self.done}/{self.total} msgs ({100 * frac:.0f} %), '
                    f'{el:.1f} s, {rate / 1e3:.0f} k msg/s')
        return f'{self.label}: {self.done} msgs, {el:.1f} s, {rate / 1e3:.0f} k msg/s'

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self._last < self.min_interval_s:
            return
        self._last = now
        self._write()

    def _write(self) -> None:
        if self.tty:
            self.stream.write('\r' + self._text())
        else:
            self.stream.write(self._text() + '\n')
        self.stream.flush()
        self.lines += 1

    def close(self) -> None:
        self._write()
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()


def message_count(path, topic: str) -> int | None:
    """Messages of ``topic`` from the MCAP summary (cheap), None when not available."""
    p = Path(path)
    files = [p] if p.is_file() else sorted(p.glob('*.mcap')) if p.is_dir() else []
    if not files or any(f.suffix != '.mcap' for f in files):
        return None
    try:
        from mcap.reader import make_reader

        total = 0
        for f in files:
            with open(f, 'rb') as fh:
                summary = make_reader(fh).get_summary()
            if summary is None or summary.statistics is None:
                return None
            ids = [c.id for c in summary.channels.values() if c.topic == topic]
            total += sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids)
        return total
    except Exception:  # noqa: BLE001 - only a progress hint; the reader reports real errors
        return None


# ------------------------------------------------------------------------------ replay
@dataclass
class ReplayResult:
    """What a replay did; the series are kept only with ``collect=True`` (for the report).

    Attributes
    ----------
    n_input, n_valid : Imu messages read / accepted by the compensator (= messages written).
    stats : ``Compensator.stats`` at the end.
    config : the CompensatorConfig used.
    elapsed_s : wall time of the replay loop.
    series : dict of full-rate arrays (``collect=True``): ``stamp_ns`` (N,), ``gyro_radps``,
        ``drift_radps``, ``corrected_radps`` (N, 3), ``temperature_degC`` (N,),
        ``training`` (N,) bool — valid samples only.
    topics : topic -> type of the input bag.
    """

    n_input: int
    n_valid: int
    stats: dict
    config: CompensatorConfig
    elapsed_s: float
    training_residual_radps: np.ndarray
    series: dict | None = None
    topics: dict = field(default_factory=dict)
    imu_topic: str = ''
    temperature_topic: str = ''
    warnings: list = field(default_factory=list)
    first_orientation_xyzw: np.ndarray | None = None


def replay_bag(in_path, out_path=None, *, params: ParamFile | None = None,
               imu_topic: str | None = None, temperature_topic: str | None = None,
               collect: bool = False, chunk_size: int = 1 << 16, reorder_window: int = 4096,
               progress: Progress | None = None,
               compensator: Compensator | None = None) -> ReplayResult:
    """Run every Imu message of a bag through the Compensator; optionally write the outputs.

    Parameters
    ----------
    in_path : input bag (``.mcap``, rosbag2 directory, ROS 1 ``.bag``).
    out_path : output ``.mcap`` (written atomically: temp file + rename) or None.
    params : node parameter file (:func:`load_params`); defaults when None.
    imu_topic, temperature_topic : override the file's ``imu_topic`` / ``temperature_topic``
        (``''`` disables the temperature input).
    collect : keep full-rate series for :func:`build_report` (O(N) memory, ~100 B/sample).
    chunk_size : Imu messages per ``Compensator.process`` call.
    reorder_window : bounded stamp re-sort buffer, messages (see module docstring).
    progress : optional :class:`Progress`.
    compensator : use this (e.g. pre-loaded) Compensator instead of a new one.

    Raises
    ------
    BagReadError, BagWriteError, ConfigError
    """
    from fog_drift_compensator.io.reader import iter_imu_chunks, list_topics, read_bag

    pf = params if params is not None else ParamFile(CompensatorConfig())
    cfg = pf.config
    imu_topic = imu_topic if imu_topic is not None else pf.node_value('imu_topic')
    temperature_topic = (temperature_topic if temperature_topic is not None
                         else pf.node_value('temperature_topic'))
    topics = list_topics(in_path)
    if imu_topic not in topics:
        raise BagReadError(f'{in_path}: no topic {imu_topic!r}; topics: '
                           + ', '.join(f'{t} ({m})' for t, m in sorted(topics.items())))
    notes: list[str] = []
    uses_temp = any(i in cfg.inputs for i in ('temperature', 'temperature_rate'))
    temp_st = np.zeros(0, dtype=np.int64)
    temp_val = np.zeros(0)
    if temperature_topic:
        if temperature_topic in topics:
            tb = read_bag(in_path, [temperature_topic]).temperature.get(temperature_topic)
            if tb is None:
                raise BagReadError(f'{in_path}: topic {temperature_topic!r} is '
                                   f'{topics[temperature_topic]}, not sensor_msgs/Temperature')
            order = np.argsort(tb.stamp_ns, kind='stable')
            temp_st, temp_val = tb.stamp_ns[order], tb.value[order]
        elif uses_temp:
            notes.append(f'no temperature topic {temperature_topic!r} in the bag: the '
                         'temperature inputs see NaN (held at mid-range)')
    temp_timeout = float(pf.node_value('temperature_timeout_s'))
    ref_topic = pf.node_value('reference_topic') or ''
    ref_st = ref_val = None
    if ref_topic:
        if ref_topic not in topics:
            raise BagReadError(f'{in_path}: reference_topic {ref_topic!r} not in the bag')
        rv = read_bag(in_path, [ref_topic]).vector3.get(ref_topic)
        if rv is None:
            raise BagReadError(f'{in_path}: reference_topic {ref_topic!r} is '
                               f'{topics[ref_topic]}, not a rate type')
        order = np.argsort(rv.stamp_ns, kind='stable')
        ref_st, ref_val = rv.stamp_ns[order], rv.xyz[order]
    if pf.node_value('stationary_topic'):
        notes.append('stationary_topic (std_msgs/Bool) is not read by replay: the '
                     "compensator's own detector decides")
    ref_timeout = float(pf.node_value('reference_timeout_s'))
    mounting = pf.node_value('mounting')

    comp = compensator if compensator is not None else Compensator(cfg)
    # orientation is only used for Earth-rate removal, i.e. when a latitude is set
    need_quat = math.isfinite(comp.config.latitude_deg)
    writer = None
    if out_path is not None:
        from fog_drift_compensator.io.writer import McapWriter

        writer = _BackgroundWriter(McapWriter(out_path))
    out_topic = pf.node_value('output_topic')
    drift_topic = pf.node_value('drift_topic')
    keep: dict[str, list] = {k: [] for k in ('stamp_ns', 'gyro_radps', 'drift_radps',
                                             'corrected_radps', 'temperature_degC',
                                             'training')}
    n_in = n_valid = 0
    q_first = None
    t0 = time.perf_counter()
    try:
        for ch in stamp_ordered(iter_imu_chunks(in_path, imu_topic, chunk_size),
                                reorder_window, chunk_size):
            n = len(ch)
            if n_in == 0:
                q = _orientation_of(_take(ch, slice(0, 1)), mounting)[0]
                q_first = q if np.all(np.isfinite(q)) else None
            n_in += n
            st = ch.stamp_ns
            t_s = st * 1e-9
            temp = hold_last(st, temp_st, temp_val, temp_timeout) if temperature_topic else None
            ref = None if ref_st is None else hold_last(st, ref_st, ref_val, ref_timeout)
            res = comp.process(t_s, ch.angular_velocity, accel_mps2=ch.linear_acceleration,
                               temperature_degC=temp,
                               orientation_xyzw=(_orientation_of(ch, mounting) if need_quat
                                                 else None),
                               reference_radps=ref)
            v = res.valid
            allv = bool(v.all())
            sub = ch if allv else _take(ch, v)
            corr = res.corrected_radps if allv else res.corrected_radps[v]
            drift = res.drift_radps if allv else res.drift_radps[v]
            n_valid += len(sub)
            if writer is not None and len(sub):
                cov = sub.angular_velocity_covariance
                if cov is not None:
                    var = res.drift_std_radps ** 2
                    cov = cov.copy()
                    has = cov[:, 0] != -1.0
                    cov[has, 0] += var[0]
                    cov[has, 4] += var[1]
                    cov[has, 8] += var[2]
                w = writer.writer
                writer.submit([
                    (w.write_imu, (out_topic, ImuArrays(
                        sub.stamp_ns, sub.orientation, corr, sub.linear_acceleration,
                        sub.orientation_covariance, cov, sub.linear_acceleration_covariance,
                        sub.frame_id))),
                    (w.write_vector3, (drift_topic, Vector3Arrays(sub.stamp_ns, drift,
                                                                  frame_id=sub.frame_id)))])
            if collect:
                keep['stamp_ns'].append(sub.stamp_ns)
                keep['gyro_radps'].append(sub.angular_velocity)
                keep['drift_radps'].append(drift)
                keep['corrected_radps'].append(corr)
                keep['temperature_degC'].append(
                    (temp if allv else temp[v]) if temp is not None else np.full(len(sub),
                                                                                 np.nan))
                keep['training'].append(res.training if allv else res.training[v])
            if progress is not None:
                progress.update(n)
        if writer is not None:
            writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    elapsed = time.perf_counter() - t0
    if progress is not None:
        progress.close()
    if n_in == 0:
        raise BagReadError(f'{in_path}: topic {imu_topic!r} has no messages')
    series = None
    if collect:
        series = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in keep.items()}
    return ReplayResult(n_in, n_valid, comp.stats, cfg, elapsed,
                        comp.training_residual_radps.copy(), series, dict(topics), imu_topic,
                        temperature_topic or '', notes, q_first)


# ------------------------------------------------------------------------------ analysis
def allan_deviation(x, rate_hz: float, taus='octave'):
    """Overlapping Allan deviation of a rate series per column (IEEE Std 952-1997, Annex C,
    eq. C.5), from :func:`fog_drift_compensator.analysis.allan.allan_deviation`.

    Parameters
    ----------
    x : (N,) or (N, k) rate samples, any unit.
    rate_hz : sample rate, Hz.

    Returns
    -------
    (tau_s, adev, ci_low, ci_high) : (K,) s and (K, k) in the units of ``x`` (1-sigma
    chi-square intervals).
    """
    from fog_drift_compensator.analysis.allan import allan_deviation as _adev

    x = np.asarray(x, dtype=np.float64)
    cols = x.reshape(x.shape[0], -1)
    res = [_adev(cols[:, i], rate_hz, taus) for i in range(cols.shape[1])]
    tau = res[0].tau_s
    stack = [np.column_stack([getattr(r, f) for r in res]) for f in ('adev', 'ci_low',
                                                                   'ci_high')]
    if x.ndim == 1:
        stack = [v[:, 0] for v in stack]
    return (tau, *stack)


@njit(cache=True)
def _strapdown(q0, w, dt):
    n = w.shape[0]
    q = np.empty((n, 4))
    x, y, z, s = q0[0], q0[1], q0[2], q0[3]
    for k in range(n):
        ax, ay, az = w[k, 0] * dt[k], w[k, 1] * dt[k], w[k, 2] * dt[k]
        th = np.sqrt(ax * ax + ay * ay + az * az)
        if th > 1e-12:
            f = np.sin(0.5 * th) / th
            c = np.cos(0.5 * th)
        else:
            f, c = 0.5, 1.0
        bx, by, bz = ax * f, ay * f, az * f
        # q <- q (x) dq, Hamilton product, [x, y, z, w]
        nx = s * bx + x * c + y * bz - z * by
        ny = s * by - x * bz + y * c + z * bx
        nz = s * bz + x * by - y * bx + z * c
        ns = s * c - x * bx - y * by - z * bz
        nn = np.sqrt(nx * nx + ny * ny + nz * nz + ns * ns)
        x, y, z, s = nx / nn, ny / nn, nz / nn, ns / nn
        q[k, 0], q[k, 1], q[k, 2], q[k, 3] = x, y, z, s
    return q


def strapdown(q0_xyzw, rate_radps, dt_s) -> np.ndarray:
    """Gyro-only attitude integration q(k) = q(k-1) (x) exp(omega(k) dt(k) / 2).

    q0_xyzw : (4,) sensor->navigation start orientation; rate_radps : (N, 3) body rates;
    dt_s : (N,) step to each sample (0 for the first). Returns (N, 4) [x, y, z, w].
    """
    return _strapdown(np.asarray(q0_xyzw, dtype=np.float64),
                      np.ascontiguousarray(rate_radps, dtype=np.float64),
                      np.ascontiguousarray(dt_s, dtype=np.float64))


def heading_error_deg(q_est_xyzw, q_true_xyzw) -> np.ndarray:
    """Heading error: the twist about the vertical (navigation z) of the error rotation
    q_est (x) q_true^-1, 2 atan2(q_z, q_w), wrapped to [-180, 180) deg."""
    a, b = np.asarray(q_est_xyzw), np.asarray(q_true_xyzw)
    x1, y1, z1, w1 = a.T
    x2, y2, z2, w2 = -b[:, 0], -b[:, 1], -b[:, 2], b[:, 3]
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    h = np.rad2deg(2.0 * np.arctan2(z, w))
    return (h + 180.0) % 360.0 - 180.0


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def _block_mean(x, m):
    n = (x.shape[0] // m) * m
    return x[:n].reshape((n // m, m) + x.shape[1:]).mean(axis=1)


def build_report(result: ReplayResult, in_path, truth: dict | None = None) -> dict:
    """Report dict (units in every key) from a ``collect=True`` replay.

    Identification error (seed paper section 5): d = the compensator's own training target
    (sliding-window wavelet denoising, eq. 1, of the measured rate minus the truth rate
    when ``/truth/angular_velocity`` is present) and y = the WNN drift estimate (eq. 4), over
    the samples that have a target after warm-up: ``ratio_rms_pct`` = RMS(y - d) / RMS(d)
    (the paper's figure) and ``offset_free_pct`` = RMS(y - d) / std(d).
    """
    s = result.series
    if s is None:
        raise FogDriftError('build_report needs a replay run with collect=True')
    from fog_drift_compensator.denoise.streaming import StreamingDenoiser

    cfg = result.config
    st = s['stamp_ns']
    t = (st - st[0]) * 1e-9 if st.size else st * 1e-9
    n = st.shape[0]
    dt = np.diff(t)
    rate_hz = float(1.0 / np.median(dt)) if n > 1 else float('nan')
    gyro, drift, corr = s['gyro_radps'], s['drift_radps'], s['corrected_radps']
    truth = truth or {}
    truth_rate = truth.get('rate')
    truth_drift = truth.get('drift')
    src = gyro - truth_rate if truth_rate is not None else gyro
    den = StreamingDenoiser(cfg.window_size, cfg.window_hop, cfg.window_lag, 3, cfg.wavelet,
                            cfg.decomposition_level, cfg.threshold_mode)
    _, idx, val = den.push(src)
    target = np.full((n, 3), np.nan)
    if idx.size:
        target[idx.reshape(-1)] = val.reshape(-1, 3)
    warm = cfg.window_size + cfg.window_hop + cfg.window_lag
    sel = np.isfinite(target[:, 0]) & (np.arange(n) >= warm)
    rep: dict = {
        'input_bag': str(in_path),
        'imu_topic': result.imu_topic,
        'temperature_topic': result.temperature_topic,
        'messages_in': int(result.n_input),
        'messages_out': int(result.n_valid),
        'duration_s': float(t[-1]) if n else 0.0,
        'rate_hz': rate_hz,
        'replay_elapsed_s': float(result.elapsed_s),
        'compensator_stats': result.stats,
        'config': cfg.to_params(),
        'notes': list(result.warnings),
    }
    rep['training_residual_dph'] = (result.training_residual_radps * DPH_PER_RADPS).tolist()
    rep['training_fraction'] = float(np.mean(s['training'])) if n else 0.0
    if np.any(sel):
        d, y = target[sel], drift[sel]
        e = y - d
        rep['identification_error'] = {
            'axes': ['x', 'y', 'z'],
            'ratio_rms_pct': (100 * _rms(e) / _rms(d)).tolist(),
            'offset_free_pct': (100 * _rms(e) / np.std(d, axis=0)).tolist(),
            'rms_error_dph': (_rms(e) * DPH_PER_RADPS).tolist(),
            'target_rms_dph': (_rms(d) * DPH_PER_RADPS).tolist(),
            'target_std_dph': (np.std(d, axis=0) * DPH_PER_RADPS).tolist(),
            'samples': int(np.count_nonzero(sel)),
            'evaluated_from_s': float(t[np.flatnonzero(sel)[0]]),
        }
    # Allan deviation, raw vs corrected (of the error vs truth when the truth rate is known)
    if n > 16 and np.isfinite(rate_hz):
        raw_e = gyro - truth_rate if truth_rate is not None else gyro
        cor_e = corr - truth_rate if truth_rate is not None else corr
        tau, a_raw, lo_raw, hi_raw = allan_deviation(raw_e, rate_hz)
        _, a_cor, lo_cor, hi_cor = allan_deviation(cor_e, rate_hz)
        rep['allan'] = {
            'of': 'measured - truth' if truth_rate is not None else 'measured',
            'tau_s': np.asarray(tau).tolist(),
            'raw_adev_dph': (np.asarray(a_raw) * DPH_PER_RADPS).tolist(),
            'corrected_adev_dph': (np.asarray(a_cor) * DPH_PER_RADPS).tolist(),
            'raw_ci_low_dph': (lo_raw * DPH_PER_RADPS).tolist(),
            'raw_ci_high_dph': (hi_raw * DPH_PER_RADPS).tolist(),
            'corrected_ci_low_dph': (lo_cor * DPH_PER_RADPS).tolist(),
            'corrected_ci_high_dph': (hi_cor * DPH_PER_RADPS).tolist(),
            'raw_bias_instability_dph': (np.min(a_raw, axis=0) * DPH_PER_RADPS).tolist(),
            'corrected_bias_instability_dph': (np.min(a_cor, axis=0) * DPH_PER_RADPS).tolist(),
        }
    if truth_drift is not None or truth_rate is not None:
        m = max(1, int(round(rate_hz))) if np.isfinite(rate_hz) else 1  # 1 s blocks
        if truth_drift is not None:
            raw_err = truth_drift
            cor_err = drift - truth_drift
            how = 'drift estimate vs /truth/drift (raw: the true drift itself)'
        else:
            raw_err = _block_mean(gyro - truth_rate, m)
            cor_err = _block_mean(corr - truth_rate, m)
            how = '1 s means of (rate - /truth/angular_velocity)'
        sel2 = slice(warm, None) if truth_drift is not None else slice(warm // m + 1, None)
        rep['drift_rms_error_dph'] = {
            'how': how,
            'raw': (_rms(raw_err[sel2]) * DPH_PER_RADPS).tolist(),
            'corrected': (_rms(cor_err[sel2]) * DPH_PER_RADPS).tolist(),
        }
    if truth_rate is not None or truth_drift is not None:
        dts = np.concatenate([[0.0], dt])
        if truth_rate is not None:
            # gyro-only strapdown of the measured / corrected rates and of the true rate from
            # the same start; error rotation in the navigation frame, twist about the vertical
            q0 = result.first_orientation_xyzw
            how = ('strapdown of the rates vs of /truth/angular_velocity from '
                   + ('the first Imu orientation' if q0 is not None
                      else 'identity (initial z axis taken as vertical)')
                   + '; heading error = twist of the error rotation about the vertical')
            q0 = np.array([0.0, 0.0, 0.0, 1.0]) if q0 is None else q0
            q_true = strapdown(q0, truth_rate, dts)
            h_raw = heading_error_deg(strapdown(q0, gyro, dts), q_true)
            h_cor = heading_error_deg(strapdown(q0, corr, dts), q_true)
        else:
            how = 'integral of the z-axis drift error (z vertical, small angles)'
            h_raw = np.rad2deg(np.cumsum(truth_drift[:, 2] * dts))
            h_cor = np.rad2deg(np.cumsum((truth_drift[:, 2] - drift[:, 2]) * dts))
        k = max(1, n // 2000)
        rep['heading_error'] = {
            'how': how,
            'end_raw_deg': float(h_raw[-1]),
            'end_corrected_deg': float(h_cor[-1]),
            't_s': t[::k].tolist(),
            'raw_deg': h_raw[::k].tolist(),
            'corrected_deg': h_cor[::k].tolist(),
        }
    rep['_plot'] = {'t_s': t, 'gyro': gyro, 'target': target, 'drift': drift,
                    'truth_drift': truth_drift}
    return rep


def read_truth(in_path, stamp_ns, topics: dict) -> dict:
    """Truth rate / drift topics interpolated onto the Imu stamps (linear), when present."""
    from fog_drift_compensator.io.reader import read_bag

    want = [t for t in (TRUTH_RATE_TOPIC, TRUTH_DRIFT_TOPIC) if t in topics]
    if not want:
        return {}
    b = read_bag(in_path, want)
    out = {}
    for topic, key in ((TRUTH_RATE_TOPIC, 'rate'), (TRUTH_DRIFT_TOPIC, 'drift')):
        v = b.vector3.get(topic)
        if v is None or len(v) == 0:
            continue
        o = np.argsort(v.stamp_ns, kind='stable')
        ts = v.stamp_ns[o].astype(np.float64)
        q = np.asarray(stamp_ns, dtype=np.float64)
        out[key] = np.column_stack([np.interp(q, ts, v.xyz[o, i]) for i in range(3)])
    return out


def write_report(rep: dict, out_dir) -> list[Path]:
    """Write ``report.json`` and the PNG plots into ``out_dir``; return the files written."""
    import json

    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise FogDriftError(f'cannot create report directory {str(out_dir)!r}: '
                            f'{err.strerror}') from err
    plot = rep.get('_plot', {})
    body = {k: v for k, v in rep.items() if not k.startswith('_')}
    files = []

    def clean(o):  # strict JSON: non-finite numbers become null
        if isinstance(o, float):
            return o if math.isfinite(o) else None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.generic):
            return clean(o.item())
        return o

    def save_json(path, obj):
        tmp = path.with_name('.' + path.name + '.tmp')
        tmp.write_text(json.dumps(clean(obj), indent=2, allow_nan=False) + '\n',
                       encoding='utf-8')
        os.replace(tmp, path)
        files.append(path)

    def save_fig(fig, name):
        path = out_dir / name
        tmp = out_dir / ('.' + name + '.tmp.png')
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        os.replace(tmp, path)
        files.append(path)

    save_json(out_dir / 'report.json', body)
    if plot and len(plot['t_s']):
        t = plot['t_s']
        k = max(1, t.shape[0] // 20000)
        fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        for ax_i, ax in enumerate(axs):
            ax.plot(t[::k], plot['gyro'][::k, ax_i] * DPH_PER_RADPS, lw=0.4, color='0.7',
                    label='measured (raw)')
            ax.plot(t[::k], plot['target'][::k, ax_i] * DPH_PER_RADPS, lw=0.8,
                    label='denoised target d')
            ax.plot(t[::k], plot['drift'][::k, ax_i] * DPH_PER_RADPS, lw=1.0,
                    label='WNN estimate y')
            if plot.get('truth_drift') is not None:
                ax.plot(t[::k], plot['truth_drift'][::k, ax_i] * DPH_PER_RADPS, lw=0.8,
                        ls='--', label='true drift')
            ax.set_ylabel(f'{"xyz"[ax_i]} rate (deg/h)')
            ax.grid(alpha=0.3)
        axs[0].legend(loc='upper right', fontsize=8)
        axs[-1].set_xlabel('time (s)')
        fig.suptitle('Drift identification (cf. seed paper Fig. 5)')
        fig.tight_layout()
        save_fig(fig, 'identification.png')
    if 'allan' in rep:
        a = rep['allan']
        fig, ax = plt.subplots(figsize=(7, 5))
        raw, cor = np.asarray(a['raw_adev_dph']), np.asarray(a['corrected_adev_dph'])
        for i, c in enumerate(('C0', 'C1', 'C2')):
            ax.loglog(a['tau_s'], raw[:, i], color=c, ls='--', label=f'{"xyz"[i]} raw')
            ax.loglog(a['tau_s'], cor[:, i], color=c, label=f'{"xyz"[i]} corrected')
        ax.set_xlabel('tau (s)')
        ax.set_ylabel(f'Allan deviation of {a["of"]} (deg/h)')
        ax.grid(which='both', alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        save_fig(fig, 'allan.png')
    if 'heading_error' in rep:
        h = rep['heading_error']
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(h['t_s'], h['raw_deg'], label='raw')
        ax.plot(h['t_s'], h['corrected_deg'], label='corrected')
        ax.set_xlabel('time (s)')
        ax.set_ylabel('heading error (deg)')
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        save_fig(fig, 'heading_error.png')
    return files


def summary_table(rep: dict) -> str:
    """Plain-text summary of a report (stdout of ``fogdc replay --report``)."""
    rows = [('messages in / out', f'{rep["messages_in"]} / {rep["messages_out"]}'),
            ('duration_s', f'{rep["duration_s"]:.1f}'),
            ('rate_hz', f'{rep["rate_hz"]:.1f}'),
            ('compensator state', rep['compensator_stats']['state']),
            ('training fraction', f'{rep["training_fraction"]:.3f}')]

    def xyz(v, fmt='{:.3g}'):
        return ' / '.join(fmt.format(x) for x in v)
    rows.append(('training residual (deg/h) x/y/z', xyz(rep['training_residual_dph'])))
    ie = rep.get('identification_error')
    if ie:
        rows.append(('ident. error RMS(y-d)/RMS(d) (%)', xyz(ie['ratio_rms_pct'], '{:.2f}')))
        rows.append(('ident. error RMS(y-d)/std(d) (%)', xyz(ie['offset_free_pct'], '{:.1f}')))
    a = rep.get('allan')
    if a:
        rows.append(('ADEV min raw (deg/h)', xyz(a['raw_bias_instability_dph'])))
        rows.append(('ADEV min corrected (deg/h)', xyz(a['corrected_bias_instability_dph'])))
    dr = rep.get('drift_rms_error_dph')
    if dr:
        rows.append(('drift RMS error raw (deg/h)', xyz(dr['raw'])))
        rows.append(('drift RMS error corrected (deg/h)', xyz(dr['corrected'])))
    he = rep.get('heading_error')
    if he:
        rows.append(('heading error at end raw / corr (deg)',
                     f'{he["end_raw_deg"]:.3f} / {he["end_corrected_deg"]:.3f}'))
    w = max(len(r[0]) for r in rows)
    return '\n'.join(f'{k:<{w}}  {v}' for k, v in rows)

