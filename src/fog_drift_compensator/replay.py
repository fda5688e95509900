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
  compensator rejects it as a non-increasing stamp, as the node would. The re-sort never
  crosses a clock jump (a stamp more than ``time_jump_threshold_s`` back in log-time order:
  a bag loop, a clock reset).
- the time the core sees: the node's time base (:class:`~fog_drift_compensator.inputs.
  TimeBase`: a clock jump moves the offset so that time goes on), from the node's
  ``time_jump_threshold_s`` and ``gap_factor``.
- temperature and reference rate (``reference_topic``; TwistStamped / Odometry /
  Vector3Stamped): the node's held inputs (:class:`~fog_drift_compensator.inputs.HeldInput`):
  the last value stamped at or before each Imu stamp, of the same clock epoch, NaN when older
  than ``temperature_timeout_s`` / ``reference_timeout_s`` or before the first one.
- the external stationary flag (``stationary_topic``, std_msgs/Bool, no stamp): stamped as
  the node stamps it, with the last Imu stamp logged before it, held with
  ``stationary_timeout_s`` (False when stale or absent).
- orientation: the node's rule (:func:`~fog_drift_compensator.inputs.orientation_rows`): the
  message's quaternion when it carries one, else the ``mounting`` parameter, else NaN (only
  used for Earth-rate removal when ``latitude_deg`` is set).

- the axes that carry a gyro (node parameter ``gyro_axes``): the node's rule, the same
  object (:class:`~fog_drift_compensator.gyro_axes.AxisGate`): the other axes, and a gyro
  axis while it is dead, go to the Compensator as 0 and are passed through unchanged.

Outputs per valid input sample (``CompensationResult.valid``): ``/imu/data_corrected``
(input header and stamp, corrected angular_velocity, orientation / acceleration and their
covariances copied, angular_velocity_covariance = input + drift variance as the node does,
the drift variance being the one at the end of each processed chunk; ``UNKNOWN_VARIANCE``
= 1e6 (rad/s)^2 for a drift not estimated yet and on a passed-through axis) and
``/imu/drift`` (Vector3Stamped, rad/s). With ``copy_inputs`` (the default) the input Imu
topic (every message, stamp order) and the temperature topic are copied into the output
too, and a ``/diagnostics`` status (diagnostic_msgs/DiagnosticArray, the node's status
name, level and main keys) at the last sample of every processed chunk (the last one at the
end of the bag), so
that the output alone holds raw vs corrected and the state (the Foxglove layout
``config/foxglove/fog_drift_compensator.json`` opens it by itself).

Units: rates rad/s on the wire, deg/h in reports (FOG convention), stamps int64 ns.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from fog_drift_compensator.analysis.allan import allan_deviation_columns as allan_deviation
from fog_drift_compensator.analysis.attitude import heading_error_deg, strapdown
from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.errors import BagReadError, ConfigError
from fog_drift_compensator.fileio import read_yaml
from fog_drift_compensator.gyro_axes import AxisGate, parse_gyro_axes
from fog_drift_compensator.inputs import (
    EVENT_GAP,
    EVENT_JUMP_BACKWARDS,
    EVENTS,
    HeldInput,
    ImuClock,
    TimeBase,
    accel_rows,
    header_stamps_unusable,
    hold_last,
    orientation_rows,
    stamps_s,
)
from fog_drift_compensator.io.background import BackgroundWriter as _BackgroundWriter
from fog_drift_compensator.io.background import prefetch
from fog_drift_compensator.io.cdr import diagnostic_array_cdr
from fog_drift_compensator.io.index import message_count
from fog_drift_compensator.io.reorder import stamp_ordered
from fog_drift_compensator.io.reorder import take_imu as _take
from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays
from fog_drift_compensator.node_params import (
    NODE_NAME,
    NODE_PARAMETER_SPECS,
    bag_topic,
    node_defaults,
    ros_type_problem,
    validate_node_value,
)
from fog_drift_compensator.report.progress import Progress
from fog_drift_compensator.report.replay import (
    TRUTH_DRIFT_TOPIC,
    TRUTH_RATE_TOPIC,
    build_report,
    read_truth,
    summary_table,
    write_report,
)
from fog_drift_compensator.ros.conversions import UNKNOWN_VARIANCE

__all__ = [
    'NODE_NAME',
    'NODE_PARAMETERS',
    'ParamFile',
    'Progress',
    'ReplayResult',
    'TRUTH_DRIFT_TOPIC',
    'TRUTH_RATE_TOPIC',
    'allan_deviation',
    'build_report',
    'heading_error_deg',
    'hold_last',
    'load_params',
    'message_count',
    'read_truth',
    'replay_bag',
    'stamp_ordered',
    'strapdown',
    'summary_table',
    'write_report',
]

#: Parameters owned by the ROS layer (``node_params.NODE_PARAMETER_SPECS``): expected in a
#: node parameter file and not warned about. ``NODE_NAME``: the node whose
#: ``ros__parameters`` section ``--params`` reads (``/**`` is accepted too).
NODE_PARAMETERS = frozenset(NODE_PARAMETER_SPECS)

#: Node-parameter defaults replay uses: the node's own table.
NODE_DEFAULTS = node_defaults()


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
        """A node parameter from the file, else the node's default; a topic as a bag
        names it (``node_params.bag_topic``: ``imu/data_raw`` is ``/imu/data_raw``)."""
        value = self.node.get(name, NODE_DEFAULTS.get(name))
        return bag_topic(value) if name.endswith('_topic') else value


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
    p = Path(path)
    data = read_yaml(p, 'parameter file')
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
    for k, v in merged.items():  # what the node refuses from this file, replay does too
        reason = ros_type_problem(k, v)
        if reason:
            raise ConfigError(f'parameter file {str(p)!r}: {reason}')
    node = {k: v for k, v in merged.items() if k in NODE_PARAMETERS}
    algo = {k: v for k, v in merged.items() if k not in NODE_PARAMETERS}
    for k, v in node.items():  # the node's own checks (choices, gyro_axes, mounting...)
        reason = validate_node_value(k, v)
        if reason:
            raise ConfigError(f'parameter file {str(p)!r}: {reason}')
    try:
        cfg = CompensatorConfig.from_params(algo, ignore_unknown=True)
    except ConfigError as err:
        raise ConfigError(f'parameter file {str(p)!r}: {err}') from err
    return ParamFile(cfg, node, tuple(cfg.unknown), str(p))


# ------------------------------------------------------------------------------ helpers
def _orientation_of(chunk: ImuArrays, mounting) -> np.ndarray | None:
    """Orientation per message as the node takes it (:func:`inputs.orientation_rows`)."""
    cov = chunk.orientation_covariance
    if cov is not None and len(chunk) and bool(np.all(cov[:, 0] == -1.0)):
        # no message carries an orientation (the usual raw IMU): orientation_rows' answer
        # without its per-row quaternion checks
        if mounting is None:
            return None
        return np.tile(np.asarray(mounting, dtype=np.float64).reshape(1, 4), (len(chunk), 1))
    return orientation_rows(chunk.orientation, None if cov is None else cov[:, 0], mounting)


def _epoch_pieces(chunks, jump_threshold_s: float):
    """Split a log-time-ordered Imu stream at its clock jumps (as the node's TimeBase sees
    them in arrival order): yields (epoch, piece) so that no re-sort crosses a jump."""
    tb = TimeBase(jump_threshold_s)
    for ch in chunks:
        if len(ch) == 0:
            continue
        _, _, ep = tb.map(stamps_s(ch.stamp_ns))
        if ep[0] == ep[-1]:
            yield int(ep[0]), ch
            continue
        cuts = [0, *(np.flatnonzero(np.diff(ep)) + 1).tolist(), len(ch)]
        for a, b in zip(cuts[:-1], cuts[1:], strict=False):
            yield int(ep[a]), _take(ch, slice(a, b))


def _epoch_ordered(chunks, jump_threshold_s: float, reorder_window: int, batch: int):
    """:func:`stamp_ordered` within each clock epoch of the stream."""
    import itertools

    for _, group in itertools.groupby(_epoch_pieces(chunks, jump_threshold_s),
                                      key=lambda p: p[0]):
        yield from stamp_ordered((piece for _, piece in group), reorder_window, batch)


def _stationary_flags(held: HeldInput, in_path, topic: str, msgtype: str, imu_topic: str,
                      chunk_size: int, jump_s: float, use_log: bool = False) -> None:
    """Fill ``held`` with the std_msgs/Bool flags of ``topic``, stamped the node's way: with
    the stamp and clock epoch of the last Imu message logged at or before each flag
    (:class:`~fog_drift_compensator.inputs.ImuClock`); flags before the first Imu dropped."""
    from fog_drift_compensator.io.msgtypes import normalize_msgtype
    from fog_drift_compensator.io.rawbag import RawBag
    from fog_drift_compensator.io.reader import iter_imu_chunks

    if normalize_msgtype(msgtype) != 'std_msgs/msg/Bool':
        raise BagReadError(f'{in_path}: stationary_topic {topic!r} is {msgtype}, not '
                           'std_msgs/msg/Bool')
    log_l, val_l = [], []
    for t, _, payload in RawBag(in_path, [topic]):  # CDR: 4-byte header, then the bool
        log_l.append(t)
        val_l.append(1.0 if len(payload) > 4 and payload[4] else 0.0)
    log = np.asarray(log_l, dtype=np.int64)
    val = np.asarray(val_l, dtype=np.float64)
    clock, tb = ImuClock(), TimeBase(jump_s)

    def stamp(a: int, b: int) -> None:
        has, st, ep = clock.stamp(log[a:b])
        for e in np.unique(ep[has]).tolist():
            sel = has & (ep == e)
            held.extend(st[sel], val[a:b][sel], epoch=int(e))

    j = 0
    for ch in iter_imu_chunks(in_path, imu_topic, chunk_size):
        if len(ch) == 0 or ch.log_time_ns is None:
            continue
        ch = _restamped(ch, use_log)
        b = int(np.searchsorted(log, ch.log_time_ns[0], side='left'))
        if b > j:  # logged before this piece: after the Imu messages fed so far
            stamp(j, b)
            j = b
        _, _, ep = tb.map(stamps_s(ch.stamp_ns))
        clock.advance(ch.log_time_ns, ch.stamp_ns, ep)
    if j < log.shape[0]:
        stamp(j, log.shape[0])


#: MCAP chunk compression of replay outputs (``benchmarks/write_compression.py``, 10^6
#: samples, three topics, load 4-6: lz4 1.5 s and 268 MB, zstd level 1 4.5 s and 222 MB,
#: none 1.7 s and 817 MB; every one read by rosbags, the mcap package and Foxglove).
OUTPUT_COMPRESSION = 'lz4'

#: Topic of the diagnostics status replay writes with ``copy_inputs`` (the node's).
DIAGNOSTICS_TOPIC = '/diagnostics'
_DIAG_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'


def _diagnostics_cdr(stamp_ns: int, comp: Compensator, gate: AxisGate, hardware_id: str,
                     n_in: int, n_valid: int) -> bytes:
    """One DiagnosticArray (CDR) with the node's status for the samples replayed so far:
    level WARN for a dead gyro axis or a training warning, else OK; the message as the
    node's."""
    st = comp.stats
    state = str(st.get('state', 'unknown'))
    warns = comp.warnings()
    training = [w for w in warns if w.startswith(('input rejected', 'no training',
                                                  'training stopped', 'Earth rate:',
                                                  'temperature input'))]
    level, message = 0, state.replace('_', ' ')
    if state == 'degraded':
        level, message = 1, state
    elif gate.dead:
        level = 1
        message = (f'gyro axis {", ".join(gate.dead)} dead (stuck or NaN): passed through '
                   'uncorrected')
    elif training:
        level, message = 1, training[0]
    resid = np.asarray(st.get('training_residual_radps', [np.nan] * 3), dtype=float).ravel()
    values = [('state', state), ('samples_seen', st.get('samples_seen', 0)),
              ('samples_trained', st.get('samples_trained', 0)),
              ('samples_received', n_in), ('samples_published', n_valid),
              *((f'training_residual_{a}_radps', f'{float(r):.6g}')
                for a, r in zip('xyz', resid, strict=False)),
              ('gyro_axes', ','.join(gate.axes) if gate.decided else
               f'undecided (auto: first {gate.window_s:g} s)'),
              ('gyro_axes_status', ', '.join(f'{a}: {v}' for a, v in gate.status().items())),
              ('warnings', ' | '.join(warns) or 'none')]
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return diagnostic_array_cdr(sec, nsec, '', [(
        level, f'{NODE_NAME}: drift compensation', message, hardware_id,
        [(k, str(v)) for k, v in values])])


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
    stamp_source : ``'header'`` or ``'log'``: the stamps every topic was read with
        (:data:`STAMP_SOURCES`).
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
    gyro_axes: str = 'auto'
    axis_status: dict = field(default_factory=dict)
    report_axes: tuple = ('x', 'y', 'z')
    stamp_source: str = 'header'


#: ``stamps`` of :func:`replay_bag`: the header stamps, the bag's log times (the recorder's
#: receive times), or auto: the header stamps unless they do not increase (see
#: :func:`stamp_source`).
STAMP_SOURCES = ('auto', 'header', 'log')
#: Imu messages the auto rule of :func:`stamp_source` looks at.
STAMPS_PEEK = 2000


def stamp_source(in_path, imu_topic: str, stamps: str = 'auto') -> tuple[str, str | None]:
    """``('header' | 'log', note)``: the stamps replay reads every topic with.

    ``'auto'``: the header stamps, unless those of the first :data:`STAMPS_PEEK` Imu
    messages are unusable against their log times (:func:`inputs.header_stamps_unusable`,
    the node's rule for ``stamp_source: auto`` too); the note then says so with the
    figures.
    """
    from fog_drift_compensator.io.reader import iter_imu_chunks

    if stamps not in STAMP_SOURCES:
        raise ConfigError(f'stamps must be one of {", ".join(STAMP_SOURCES)}, got {stamps!r}')
    if stamps != 'auto':
        return stamps, None
    first = next(iter(iter_imu_chunks(in_path, imu_topic, STAMPS_PEEK)), None)
    if first is None or first.log_time_ns is None:
        return 'header', None
    bad = header_stamps_unusable(first.stamp_ns, first.log_time_ns)
    if bad is None:
        return 'header', None
    zero = ' (all zero)' if not np.any(first.stamp_ns) else ''
    return 'log', (f'header stamps of {imu_topic} do not increase on {bad} of the first '
                   f'{len(first)} messages{zero}: every topic is read with the bag\'s log times '
                   '(the recorder\'s receive times) instead, and the outputs carry them in '
                   'their headers (--stamps header keeps the header stamps)')


def _restamped(arrays, log: bool):
    """``arrays`` with ``stamp_ns`` = its log times when ``log`` (else as it is)."""
    if not log or arrays is None or arrays.log_time_ns is None:
        return arrays
    return replace(arrays, stamp_ns=arrays.log_time_ns)


def replay_bag(in_path, out_path=None, *, params: ParamFile | None = None,
               imu_topic: str | None = None, temperature_topic: str | None = None,
               collect: bool = False, chunk_size: int = 1 << 16, reorder_window: int = 4096,
               progress: Progress | None = None,
               compensator: Compensator | None = None, gyro_axes: str | None = None,
               copy_inputs: bool = True, compression: str = OUTPUT_COMPRESSION,
               stamps: str | None = None) -> ReplayResult:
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
    gyro_axes : override the file's ``gyro_axes`` (``'auto'``, ``'z'``, ``'[x, y]'``...).
    copy_inputs : also write the input Imu and temperature topics and a ``/diagnostics``
        status per chunk into ``out_path``.
    stamps : ``'auto'``, ``'header'`` or ``'log'``: the stamps every topic is read with
        (:func:`stamp_source`); ``None`` (default): the parameter file's ``stamp_source``
        (the node's ``receive`` is ``'log'``), else ``'auto'``.
    compression : MCAP chunk compression of ``out_path``: ``'lz4'`` (default), ``'zstd'``
        or ``'none'`` (``benchmarks/write_compression.py``: lz4 writes 3x faster than zstd
        for 1.2x the size; rosbags, the mcap package and Foxglove read all three).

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
    axes_setting = gyro_axes if gyro_axes is not None else pf.node_value('gyro_axes')
    try:
        parse_gyro_axes(axes_setting)
    except ConfigError as err:
        raise ConfigError(f'gyro_axes: {err}') from err
    gate = AxisGate(axes_setting)
    topics = list_topics(in_path)
    if imu_topic not in topics:
        raise BagReadError(f'{in_path}: no topic {imu_topic!r}; topics: '
                           + ', '.join(f'{t} ({m})' for t, m in sorted(topics.items())))
    notes: list[str] = []
    if stamps is None:  # the parameter file's stamp_source (the node's receive = log times)
        stamps = pf.node_value('stamp_source')
        stamps = 'log' if stamps == 'receive' else stamps
    source, note = stamp_source(in_path, imu_topic, stamps)
    use_log = source == 'log'
    if note:
        notes.append(note)
    uses_temp = any(i in cfg.inputs for i in ('temperature', 'temperature_rate'))
    jump_s = float(pf.node_value('time_jump_threshold_s'))
    # side inputs held as the node holds them (read whole, in log-time = arrival order)
    held_temp = HeldInput(1, float(pf.node_value('temperature_timeout_s')), jump_s)
    temp_msgs = None
    if temperature_topic:
        if temperature_topic in topics:
            tb = _restamped(read_bag(in_path, [temperature_topic]).temperature.get(
                temperature_topic), use_log)
            if tb is None:
                raise BagReadError(f'{in_path}: topic {temperature_topic!r} is '
                                   f'{topics[temperature_topic]}, not sensor_msgs/Temperature')
            held_temp.extend(tb.stamp_ns, tb.value)
            temp_msgs = tb
        elif uses_temp:
            others = sorted(t for t, m in topics.items() if m.endswith('Temperature'))
            hint = (f'; the bag has {", ".join(others)}: pass it as --temperature-topic (or '
                    'temperature_topic in the parameter file)' if others else '')
            notes.append(f'no temperature topic {temperature_topic!r} in the bag: the '
                         f'temperature inputs see NaN (held at mid-range){hint}')
    ref_topic = pf.node_value('reference_topic') or ''
    held_ref = None
    if ref_topic:
        if ref_topic not in topics:
            raise BagReadError(f'{in_path}: reference_topic {ref_topic!r} not in the bag')
        rv = _restamped(read_bag(in_path, [ref_topic]).vector3.get(ref_topic), use_log)
        if rv is None:
            raise BagReadError(f'{in_path}: reference_topic {ref_topic!r} is '
                               f'{topics[ref_topic]}, not a rate type')
        held_ref = HeldInput(3, float(pf.node_value('reference_timeout_s')), jump_s)
        held_ref.extend(rv.stamp_ns, rv.xyz)
    stat_topic = pf.node_value('stationary_topic') or ''
    held_stat = None
    if stat_topic:
        held_stat = HeldInput(1, float(pf.node_value('stationary_timeout_s')), jump_s,
                              own_clock=False)
        if stat_topic in topics:
            _stationary_flags(held_stat, in_path, stat_topic, topics[stat_topic], imu_topic,
                              chunk_size, jump_s, use_log)
        else:
            notes.append(f'no stationary topic {stat_topic!r} in the bag: the external '
                         'stationary flag is False throughout, as live without messages')
    mounting = pf.node_value('mounting')
    timebase = TimeBase(jump_s, float(pf.node_value('gap_factor')))
    events = dict.fromkeys(EVENTS, 0)

    comp = compensator if compensator is not None else Compensator(cfg)
    writer = None
    if out_path is not None:
        from fog_drift_compensator.io.writer import McapWriter

        writer = _BackgroundWriter(McapWriter(out_path, compression=compression))
    out_topic = pf.node_value('output_topic')
    drift_topic = pf.node_value('drift_topic')
    copy_imu = writer is not None and copy_inputs and imu_topic not in (out_topic, drift_topic)
    topics_out = {imu_topic, out_topic, drift_topic, temperature_topic}
    copy_temp = (writer is not None and copy_inputs and temp_msgs is not None
                 and len(temp_msgs) > 0 and temperature_topic not in (out_topic, drift_topic))
    plan = None
    if copy_imu:  # the input chunks as stored when they hold only the copied topics
        from fog_drift_compensator.io.chunkcopy import chunk_copy_plan

        plan = chunk_copy_plan(in_path, [imu_topic] + ([temperature_topic] if copy_temp
                                                      else []), compression)
        if plan is not None and writer is not None:
            writer.submit([(writer.writer.copy_chunks, (plan,))])
    if copy_temp and plan is None and writer is not None and temp_msgs is not None:
        writer.submit([(writer.writer.write_temperature, (temperature_topic, temp_msgs,
                                                          temp_msgs.log_time_ns))])
    encode_imu = copy_imu and plan is None
    keep: dict[str, list] = {k: [] for k in ('stamp_ns', 'gyro_radps', 'drift_radps',
                                             'corrected_radps', 'temperature_degC',
                                             'training')}
    n_in = n_valid = 0
    q_first = None
    t0 = time.perf_counter()
    try:
        chunks = iter_imu_chunks(in_path, imu_topic, chunk_size)
        if use_log:
            chunks = (_restamped(c, True) for c in chunks)
        for ch in prefetch(_epoch_ordered(chunks, jump_s, reorder_window, chunk_size)):
            n = len(ch)
            quat = _orientation_of(ch, mounting)
            if n_in == 0 and quat is not None:
                q_first = quat[0] if np.all(np.isfinite(quat[0])) else None
            n_in += n
            st = ch.stamp_ns
            t_s, codes, epochs = timebase.map(stamps_s(st))
            for c, k in zip(*np.unique(codes[codes > 0], return_counts=True), strict=True):
                events[EVENTS[int(c) - 1]] += int(k)
            temp = held_temp.lookup(st, epochs)[:, 0] if temperature_topic else None
            if temp is not None and temperature_topic not in topics:
                temp = None  # said once above (no temperature topic), as the core's absence
            ref = None if held_ref is None else held_ref.lookup(st, epochs)
            stat = None if held_stat is None else held_stat.lookup(st, epochs)[:, 0] == 1.0
            step = gate.step(t_s, ch.angular_velocity)  # gyro_axes: the node's rule
            acov = ch.linear_acceleration_covariance
            accel = accel_rows(ch.linear_acceleration, None if acov is None else acov[:, 0])
            res = comp.process(t_s, step.core_gyro, accel_mps2=accel,
                               temperature_degC=temp, orientation_xyzw=quat,
                               reference_radps=ref, stationary=stat)
            gate.apply(step, ch.angular_velocity, res.corrected_radps, res.drift_radps)
            v = res.valid
            allv = bool(v.all())
            sub = ch if allv else _take(ch, v)
            corr = res.corrected_radps if allv else res.corrected_radps[v]
            drift = res.drift_radps if allv else res.drift_radps[v]
            n_valid += len(sub)
            if writer is not None:
                w = writer.writer
                if encode_imu:  # the input's record times kept (the header stamps if none)
                    writer.submit([(w.write_imu, (imu_topic, ch, ch.log_time_ns))])
                if len(sub):
                    cov = sub.angular_velocity_covariance
                    if cov is not None:
                        std = res.drift_std_radps
                        var = np.where(np.isfinite(std), std * std,
                                       UNKNOWN_VARIANCE)  # as the node
                        rows = len(cov)
                        const = (rows > 1 and cov.strides[0] == 0
                                 and not step.any_through)
                        # a constant input covariance (io.types.constant_rows) stays one row
                        cov = np.array(cov[:1] if const else cov)
                        has = cov[:, 0] != -1.0
                        bad = ~np.isfinite(cov) & has[:, None]
                        if bad.any():  # a driver's NaN: unknown, as the node publishes it
                            cov[bad] = 0.0
                            cov[:, [0, 4, 8]] = np.where(bad[:, [0, 4, 8]], UNKNOWN_VARIANCE,
                                                         cov[:, [0, 4, 8]])
                        if step.any_through:  # a passed-through axis: its rate is not known
                            th = step.through if allv else step.through[v]
                            var = np.where(th, UNKNOWN_VARIANCE, var)[has]
                            cov[has, 0] += var[:, 0]
                            cov[has, 4] += var[:, 1]
                            cov[has, 8] += var[:, 2]
                        else:
                            cov[has, 0] += var[0]
                            cov[has, 4] += var[1]
                            cov[has, 8] += var[2]
                        if const:
                            cov = np.broadcast_to(cov, (rows, 9))
                    # recorded at the input's record times: beside the input in a viewer's
                    # timeline, also across a clock reset of the header stamps
                    writer.submit([
                        (w.write_imu, (out_topic, ImuArrays(
                            sub.stamp_ns, sub.orientation, corr, sub.linear_acceleration,
                            sub.orientation_covariance, cov,
                            sub.linear_acceleration_covariance, sub.frame_id),
                            sub.log_time_ns)),
                        (w.write_vector3, (drift_topic, Vector3Arrays(
                            sub.stamp_ns, drift, frame_id=sub.frame_id), sub.log_time_ns))])
                if copy_imu and DIAGNOSTICS_TOPIC not in topics_out:
                    last_ns = int(st[-1])
                    log_ns = last_ns if ch.log_time_ns is None else int(ch.log_time_ns[-1])
                    writer.submit([(w.write_raw, (DIAGNOSTICS_TOPIC, _DIAG_TYPE, [log_ns], [
                        _diagnostics_cdr(last_ns, comp, gate, ch.frame_id or imu_topic, n_in,
                                         n_valid)]))])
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
    if events[EVENT_JUMP_BACKWARDS]:
        notes.append(f'{events[EVENT_JUMP_BACKWARDS]} clock jump(s) back (bag loop or clock '
                     'reset): the time base went on, the model was kept')
    if events[EVENT_GAP]:
        notes.append(f'{events[EVENT_GAP]} gap(s) in the Imu stamps')
    notes.extend(gate.notes)  # the axes passed through (gyro_axes), and why
    notes.extend(comp.warnings())  # no training / training stopped / FOG without latitude
    series = None
    if collect:
        series = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in keep.items()}
    return ReplayResult(n_in, n_valid, comp.stats, cfg, elapsed,
                        comp.training_residual_radps.copy(), series, dict(topics), imu_topic,
                        temperature_topic or '', notes, q_first, str(axes_setting),
                        gate.status(), gate.report_axes(), source)
