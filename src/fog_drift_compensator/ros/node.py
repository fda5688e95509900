"""ROS 2 (Jazzy) node ``fog_drift_compensator``: online FOG drift compensation on a live graph.

The node converts messages, owns the parameters and calls the core
:class:`~fog_drift_compensator.compensator.Compensator` one sample at a time; the drift
model, the training gate (``training_mode``), the stationary detector and the Earth-rate
removal all live in the core, and so do the Compensator's inputs (``inputs``: the time base
over clock jumps and gaps, the side inputs held by stamp with a look-back-only timeout, the
orientation rule) and the parameter table (``node_params``), so ``fogdc replay`` on a
recorded bag gives the numbers this node gives live (DESIGN.md: one pipeline, two drivers;
``tests/test_node_replay_equivalence.py``).

Topics (names are parameters): ``imu_topic`` (sensor_msgs/Imu, sensor-data QoS) ->
``output_topic`` (sensor_msgs/Imu, input header, corrected angular_velocity, covariance =
input covariance + drift variance) and ``drift_topic`` (geometry_msgs/Vector3Stamped);
optional ``temperature_topic``, ``reference_topic`` (TwistStamped or Odometry) and
``stationary_topic`` (Bool); ``/diagnostics`` at 1 Hz. Services ``~/reset`` and
``~/save_state`` (std_srvs/Trigger).

Run: ``fog-drift-node --ros-args --params-file config/fog_drift_compensator.yaml``;
``fog-drift-node --list-parameters`` prints the parameter table and exits;
``fog-drift-node --lifecycle`` starts the managed twin (``ros/lifecycle_node.py``) instead.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import struct
import sys
import time

import numpy as np
import rclpy
import rclpy.exceptions
import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from fog_drift_compensator.compensator import (
    RUNTIME_PARAMETERS,
    Compensator,
    CompensatorConfig,
    rejection_warnings,
)
from fog_drift_compensator.errors import ConfigError, FogDriftError, StateFileError
from fog_drift_compensator.frames import AXES
from fog_drift_compensator.gyro_axes import AxisGate
from fog_drift_compensator.inputs import (
    EVENTS,
    HeldInput,
    TimeBase,
    header_stamps_unusable,
    increasing_arrivals,
)
from fog_drift_compensator.node_params import unknown_names_text, unmatched_params_sections
from fog_drift_compensator.ros import conversions as conv
from fog_drift_compensator.ros import params as P

NODE_NAME = 'fog_drift_compensator'
DIAGNOSTICS_PERIOD_S = 1.0
STALE_AFTER_S = 2.0
#: Core warnings (``Compensator.warnings``) that name a configuration fault: each kind is
#: logged once (a FOG without latitude_deg, a latitude without orientation, a diverged
#: network, temperature that arrives but never fits the Imu stamps); /diagnostics has them
#: all the time.
LOGGED_ONCE = ('FOG-grade', 'Earth rate:', 'degraded:', 'temperature input')
#: The node's topic parameters: each must name its own topic.
TOPIC_PARAMETERS = ('imu_topic', 'temperature_topic', 'reference_topic', 'stationary_topic',
                    'output_topic', 'drift_topic')
#: A state file that could not be loaded is moved to this name (its path + suffix) when
#: the node first saves its own state, instead of being overwritten.
REJECTED_SUFFIX = '.rejected'
#: ``stamp_source: auto`` decides on this many Imu messages (``inputs.header_stamps_unusable``,
#: replay's rule, which looks at the first 2000 of a bag): until then the header stamps.
STAMPS_PEEK = 100
_NS = 1_000_000_000
_STAMP = struct.Struct('<iI')  # header.stamp of a little-endian CDR message
WARN_THROTTLE_S = 5.0


def _plain(value):
    """rclpy parameter value -> plain Python (arrays as lists)."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return list(value)
    return value


def warm_up_stream(cfg: CompensatorConfig, *, temperature: bool, reference: bool,
                   stationary: bool, max_batch: int) -> None:
    """Every compiled kernel a node's live stream uses, built or loaded from numba's cache:
    :meth:`Compensator.warm_up` with the given side inputs, and the time-base and gyro-axes
    kernels. The node calls it before it subscribes; the test suite calls it once before
    the first node starts, so that node processes load the kernels instead of compiling them
    inside their start-up (``tests/conftest.py``)."""
    Compensator.warm_up(cfg, temperature=temperature, reference=reference,
                        stationary=stationary, max_batch=max_batch)
    t = np.arange(4) * 1e-3
    TimeBase().map(t)  # the compiled time-base kernel too
    AxisGate('auto').step(t, np.zeros((4, 3)))  # and the gyro-axes kernel


class FogDriftCompensatorNode(Node):
    """The ROS layer around one :class:`Compensator`.

    Raises
    ------
    ConfigError
        When the declared parameters (defaults + overrides) do not form a valid
        ``CompensatorConfig``; ``main`` reports it and exits non-zero.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._ready = False
        self._alg: dict = {}
        self._warn_next: dict[str, float] = {}
        self._warn_suppressed: dict[str, int] = {}
        self._declare_all()
        self._warn_unknown_overrides()

        alg, _ = P.split(self._values())
        self._alg = alg
        try:
            self._cfg = CompensatorConfig.from_params(alg)
        except ConfigError as err:
            raise ConfigError(f'invalid parameters: {err}') from err
        self._comp = Compensator(self._cfg)
        self._read_node_params()
        self._warm_up()

        self._timebase = TimeBase(self._jump_threshold_s, self._gap_factor)
        self._gate = AxisGate(self._gyro_axes)  # gyro_axes: the rule replay applies too
        self._unknown_var = [0.0, 0.0, 0.0]
        self._events = dict.fromkeys(EVENTS, 0)
        self._events.update(non_finite_output=0, state_file_errors=0, core_errors=0,
                            zero_stamp=0)
        self._core_errors_at_last_diag = 0
        self._given_at_last_diag = (0, {})  # (samples seen, rejected per reason) then
        self._published = 0
        self._received = 0
        self._received_at_last_diag = 0
        self._last_diag_wall = time.monotonic()
        self._last_input_wall: float | None = None
        self._load_status = 'disabled'
        self._save_status = 'disabled' if not self._state_file else 'not saved yet'
        self._keep_aside: str | None = None  # a state file that could not be loaded
        self._last_save_wall: float | None = None

        # Batch buffers (no allocation on the hot path beyond what the core does).
        m = self._max_batch
        self._batch: list = []
        self._recv: list[int] = []  # the middleware's receive times of the batch, ns
        self._recv_last = -1  # the last one used as a stamp (inputs.increasing_arrivals)
        self._largest_batch = 0
        self._t_raw = np.zeros(m)
        self._t_ns = np.zeros(m, dtype=np.int64)
        self._gyro = np.zeros((m, 3))
        self._accel = np.zeros((m, 3))
        self._quat = np.zeros((m, 4))
        self._temp = np.full(m, np.nan)
        self._ref = np.full((m, 3), np.nan)
        self._stat = np.zeros(m, dtype=bool)
        self._stat_f = np.zeros((m, 1))
        # Side inputs, held per Imu sample by stamp (the core's rule, shared with replay).
        self._held_temp = HeldInput(1, self._temperature_timeout_s, self._jump_threshold_s)
        self._temp_received = 0  # Temperature messages received
        self._logged_once: set[str] = set()  # kinds of LOGGED_ONCE already logged
        self._held_ref = HeldInput(3, self._reference_timeout_s, self._jump_threshold_s)
        # std_msgs/Bool has no stamp: a flag is stamped with the last Imu stamp at arrival
        self._held_stat = HeldInput(
            1, self._stationary_timeout_s, self._jump_threshold_s, own_clock=False
        )
        self._last_imu_ns: int | None = None
        self._last_imu_epoch = 0
        self._offs: list[int] = []
        self._fields: list[tuple] = []
        self._cov = [0.0] * 9
        self._var = [0.0, 0.0, 0.0]
        self._frame_id: str | None = None
        # stamp_source: receive stamps every input with its receive time; auto decides on
        # the first STAMPS_PEEK Imu messages (header and receive times kept until then)
        self._use_receive = self._stamp_source == 'receive'
        self._stamps_peek: tuple[list, list] | None = (
            ([], []) if self._stamp_source == 'auto' else None)
        self._stamps_note: str | None = None  # why auto took the receive times

        self._load_state()
        self._make_io()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(
            DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady
        )
        self._save_timer = None
        self._arm_save_timer()
        self._ready = True
        self.get_logger().info(
            f'compensating {self._resolved["imu_topic"]} -> {self._resolved["output_topic"]} '
            f'(training_mode={alg.get("training_mode", "?")}, gyro_axes={self._gyro_axes}, '
            f'state_file={self._state_file or "none"})'
        )
        for note in self._gate.notes:  # an explicit gyro_axes list: the axes passed through
            self.get_logger().warning(note)

    def _warm_up(self) -> None:
        """Load every compiled kernel the live stream uses before subscribing
        (:func:`warm_up_stream` with the side inputs the configured topics give): no kernel
        is built or loaded from numba's cache inside the stream
        (``tests/test_node_warnings.py``)."""
        t_start = time.monotonic()
        warm_up_stream(self._cfg, temperature=bool(self._temperature_topic),
                       reference=bool(self._reference_topic),
                       stationary=bool(self._stationary_topic), max_batch=self._max_batch)
        self.get_logger().debug(f'core warmed up in {time.monotonic() - t_start:.2f} s')

    # ------------------------------------------------------------------ parameters
    def _declare_all(self) -> None:
        self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _declare_parameters(self, skip_refused: bool = False) -> None:
        """Every parameter of the table, with its descriptor and default (the values of a
        parameter file or ``-p`` override them). ``skip_refused``: an override rclpy refuses
        (out of range, wrong type) leaves that parameter undeclared instead of raising (the
        managed node then fails its configure on it, with the reason)."""
        for name, spec in P.all_specs().items():
            d = P.descriptor(spec)
            value = P.default_value(spec)
            kind = P.ros_type(spec)
            try:
                if value is None or (isinstance(value, list) and not value):
                    # Unset, or an empty list (rclpy would infer BYTE_ARRAY from []):
                    # declare statically typed without a value; _values() maps it back.
                    self.declare_parameter(name, Parameter.Type(kind), d)
                else:
                    self.declare_parameter(name, value, d)
            except USER_ERRORS:
                if not skip_refused:
                    raise

    def _warn_unknown_overrides(self) -> None:
        """rclpy silently drops overrides (params file, -p) of undeclared names: a typo in a
        params file would go unnoticed. List them once, as fogdc replay does."""
        known = set(P.all_specs()) | {'use_sim_time', 'start_type_description_service'}
        unknown = sorted(n for n in self._parameter_overrides
                         if n not in known and not n.startswith('qos_overrides.'))
        if unknown:
            self.get_logger().warning(
                f'ignoring unknown parameter(s) (not declared by {NODE_NAME}): '
                + unknown_names_text(unknown))

    def _values(self) -> dict:
        out = {}
        for name in P.all_specs():
            p = self._parameters[name]
            if p.type_ == Parameter.Type.NOT_SET:
                default = P.all_specs()[name].default  # None, NaN (unset) or []
                out[name] = [] if isinstance(default, (list, tuple)) else default
            else:
                out[name] = _plain(p.value)
        return out

    def _read_node_params(self) -> None:
        v = self._values()
        self._imu_topic = v['imu_topic']
        self._temperature_topic = v['temperature_topic']
        self._reference_topic = v['reference_topic']
        self._reference_type = v['reference_type']
        self._stationary_topic = v['stationary_topic']
        self._output_topic = v['output_topic']
        self._drift_topic = v['drift_topic']
        self._output_reliability = v['output_reliability']
        self._state_file = v['state_file']
        self._gyro_axes = v['gyro_axes']
        self._imu_queue_depth = int(v['imu_queue_depth'])
        self._max_batch = int(v['max_batch'])
        self._stamp_source = v['stamp_source']
        self._apply_runtime_node_params(v)
        for name in ('reference_type', 'output_reliability', 'mounting', 'gyro_axes',
                     'stamp_source'):
            reason = P.validate_node_value(name, v[name])
            if reason:
                raise ConfigError(f'invalid parameters: {reason}')
        if not self._imu_topic or not self._output_topic:
            raise ConfigError('invalid parameters: imu_topic and output_topic must be set')
        # each topic its own, as resolved (namespace, remaps): no output onto an input
        self._resolved: dict[str, str] = {}
        seen: dict[str, str] = {}
        for name in TOPIC_PARAMETERS:
            if not v[name]:
                continue
            try:
                key = self.resolve_topic_name(v[name])
            except RCLError as err:
                raise ConfigError(f'invalid parameters: {name}={v[name]!r}: '
                                  f'{" ".join(str(err).split())}') from err
            if key in seen:
                raise ConfigError(
                    f'invalid parameters: {seen[key]} and {name} both resolve to {key} '
                    f'({v[seen[key]]!r}, {v[name]!r}, after namespace and remaps): each topic '
                    'of the node must be its own (an output on an input topic feeds the node '
                    'its own output)')
            seen[key] = name
            self._resolved[name] = key

    def _apply_runtime_node_params(self, v: dict) -> None:
        if 'save_period_s' in v:
            self._save_period_s = float(v['save_period_s'])
        if 'mounting' in v:
            m = v['mounting']
            self._mounting = None if m is None else np.asarray(m, dtype=float).reshape(4)
        if 'reference_timeout_s' in v:
            self._reference_timeout_s = float(v['reference_timeout_s'])
            if hasattr(self, '_held_ref'):
                self._held_ref.timeout_s = self._reference_timeout_s
        if 'stationary_timeout_s' in v:
            self._stationary_timeout_s = float(v['stationary_timeout_s'])
            if hasattr(self, '_held_stat'):
                self._held_stat.timeout_s = self._stationary_timeout_s
        if 'temperature_timeout_s' in v:
            self._temperature_timeout_s = float(v['temperature_timeout_s'])
            if hasattr(self, '_held_temp'):
                self._held_temp.timeout_s = self._temperature_timeout_s
        if 'time_jump_threshold_s' in v:
            self._jump_threshold_s = float(v['time_jump_threshold_s'])
            if hasattr(self, '_timebase'):
                self._timebase.jump_threshold_s = self._jump_threshold_s
                for held in (self._held_temp, self._held_ref, self._held_stat):
                    held.jump_threshold_s = self._jump_threshold_s
        if 'gap_factor' in v:
            self._gap_factor = float(v['gap_factor'])
            if hasattr(self, '_timebase'):
                self._timebase.gap_factor = self._gap_factor

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Cross-field validation (rclpy already checked type, range and read_only).

        Algorithm parameters are validated as a whole ``CompensatorConfig``; runtime ones
        then go to ``Compensator.set_runtime`` (effective from the next sample). Any
        refusal leaves every value as it was.
        """
        if not self._ready:
            return SetParametersResult(successful=True)  # declaration: checked as a whole
        changes = {
            p.name: (None if p.type_ == Parameter.Type.NOT_SET else _plain(p.value))
            for p in parameters
        }
        for name, value in changes.items():
            reason = P.validate_node_value(name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        alg, node = P.split(changes)
        if alg:
            not_runtime = sorted(set(alg) - RUNTIME_PARAMETERS)
            if not_runtime:
                return SetParametersResult(
                    successful=False,
                    reason=f'{", ".join(not_runtime)}: structural, set at start only',
                )
            merged = {**self._alg, **alg}
            try:
                CompensatorConfig.from_params(merged)
                self._comp.set_runtime(**alg)
            except ConfigError as err:
                return SetParametersResult(successful=False, reason=str(err))
            self._alg = merged
            self.get_logger().info(
                'runtime parameters applied: ' + ', '.join(f'{k}={v!r}' for k, v in alg.items())
            )
        if node:
            self._apply_runtime_node_params(node)
            if 'save_period_s' in node:
                self._arm_save_timer()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ graph wiring
    def _make_io(self) -> None:
        try:
            self._create_io()
        except RCLError as err:  # e.g. a topic of another node's type under that name
            raise ConfigError(f'cannot create the topics: {" ".join(str(err).split())}'
                              ) from err

    def _create_io(self) -> None:
        rel = (
            ReliabilityPolicy.RELIABLE
            if self._output_reliability == 'reliable'
            else ReliabilityPolicy.BEST_EFFORT
        )
        out_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=rel)
        self._pub = self.create_publisher(Imu, self._output_topic, out_qos)
        self._drift_pub = (
            self.create_publisher(Vector3Stamped, self._drift_topic, out_qos)
            if self._drift_topic
            else None
        )
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        imu_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self._imu_queue_depth,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
        self._imu_sub = self.create_subscription(
            Imu, self._imu_topic, self._on_imu, imu_qos, raw=True
        )
        if self._temperature_topic:
            self.create_subscription(
                Temperature, self._temperature_topic, self._on_temperature, qos_profile_sensor_data
            )
        if self._reference_topic:
            if self._reference_type == 'odometry':
                self.create_subscription(
                    Odometry, self._reference_topic, self._on_odometry, qos_profile_sensor_data
                )
            else:
                self.create_subscription(
                    TwistStamped, self._reference_topic, self._on_twist, qos_profile_sensor_data
                )
        if self._stationary_topic:
            self.create_subscription(
                Bool, self._stationary_topic, self._on_stationary, qos_profile_sensor_data
            )
        self.create_service(Trigger, '~/reset', self._srv_reset)
        self.create_service(Trigger, '~/save_state', self._srv_save_state)

    # ------------------------------------------------------------------ inputs
    # Side inputs are held by header stamp (``inputs.HeldInput``): each Imu sample gets the
    # last value stamped at or before it, within the timeout, from the same clock epoch.
    # With stamp_source receive (or auto once it took them), by the time of arrival instead
    # (the system clock at the callback; rclpy's EventsExecutor passes no message info).
    def _stamp_ns(self, msg) -> int:
        if self._use_receive:
            return time.time_ns()
        return conv.stamp_to_ns(msg.header.stamp)

    def _on_temperature(self, msg: Temperature) -> None:
        self._temp_received += 1
        self._held_temp.add(self._stamp_ns(msg), msg.temperature, self._last_imu_epoch)

    def _on_twist(self, msg: TwistStamped) -> None:
        a = msg.twist.angular
        self._held_ref.add(self._stamp_ns(msg), (a.x, a.y, a.z), self._last_imu_epoch)

    def _on_odometry(self, msg: Odometry) -> None:
        a = msg.twist.twist.angular
        self._held_ref.add(self._stamp_ns(msg), (a.x, a.y, a.z), self._last_imu_epoch)

    def _on_stationary(self, msg: Bool) -> None:
        # Bool has no stamp: stamped just after the last Imu sample processed (it serves the
        # next ones), so it ages in Imu time (inputs.ImuClock, replay's twin)
        if self._last_imu_ns is not None:
            self._held_stat.add(
                self._last_imu_ns + 1, 1.0 if msg.data else 0.0, self._last_imu_epoch
            )

    def _on_imu(self, raw: bytes) -> None:
        """Hot path: this Imu plus any already queued behind it, one core call, outputs.

        The subscription is raw (serialised CDR): the fields are read from the bytes and the
        outputs are the input bytes with the rate and covariance replaced (see
        ``conversions``), so no message object is built per sample. Adaptive batching: when
        the node keeps up, a batch is the one message (lowest latency); when messages queued
        up (a slow hop of the core, a scheduling hiccup), up to ``max_batch`` of them are
        taken from the subscription and passed to the core in one ``process`` call, whose
        fixed per-call cost is then shared.

        Arrival times (``stamp_source`` receive, or auto until it decided): the middleware's
        receive time of each message taken from the queue (rclpy's message info), and the
        system clock at the callback for the message the callback brings (the executors'
        callbacks get no message info under ``EventsExecutor``), kept before the next one.
        """
        batch = self._batch
        batch.clear()
        batch.append(raw)
        recv = self._recv if self._use_receive or self._stamps_peek is not None else None
        if recv is not None:
            recv.clear()
            recv.append(time.time_ns())
        if self._max_batch > 1:
            handle = self._imu_sub.handle
            with handle:
                while len(batch) < self._max_batch:
                    taken = handle.take_message(Imu, True)
                    if taken is None:
                        break
                    batch.append(taken[0])
                    if recv is not None:
                        recv.append(taken[1]['received_timestamp'])
        if recv is not None and len(recv) > 1 and recv[0] >= recv[1]:
            recv[0] = recv[1] - 1  # it arrived before the ones queued behind it
        self._process(batch, recv)

    def _peek_batch(self, batch: list, recv: list) -> None:
        """``stamp_source: auto`` before its decision: each message's header and receive
        time to :meth:`_peek_stamps`; a header stamp of zero (unset: no time) is held back
        (counted, not published) while the header stamps are still in use, so that no
        output goes out stamped 1970 before the receive times take over."""
        keep = 0
        for k in range(len(batch)):
            raw = batch[k]
            if raw[:4] == conv.CDR_LE and len(raw) >= 12:
                sec, nsec = _STAMP.unpack_from(raw, 4)
            else:  # another encoding: the header stamps are read as the loop reads them
                m = deserialize_message(raw, Imu)
                sec, nsec = m.header.stamp.sec, m.header.stamp.nanosec
            if self._stamps_peek is not None:
                self._peek_stamps(sec * _NS + nsec, recv[k])
            if sec == 0 and nsec == 0 and not self._use_receive:
                self._events['zero_stamp'] += 1
                continue
            batch[keep] = raw
            recv[keep] = recv[k]
            keep += 1
        del batch[keep:]
        del recv[keep:]

    def _peek_stamps(self, header_ns: int, recv_ns: int) -> None:
        """``stamp_source: auto``: collect the first :data:`STAMPS_PEEK` Imu messages' header
        and receive times, then decide by replay's rule (``inputs.header_stamps_unusable``);
        the receive times from the next sample on when the header stamps do not increase."""
        heads, recvs = self._stamps_peek
        heads.append(header_ns)
        recvs.append(recv_ns)
        if len(heads) < STAMPS_PEEK:
            return
        self._stamps_peek = None
        bad = header_stamps_unusable(heads, recvs)
        if bad is None:
            return
        self._use_receive = True
        zero = ' (all zero)' if not any(heads) else ''
        self._stamps_note = (
            f'header stamps of {self._resolved["imu_topic"]} do not increase on {bad} of the '
            f'first {len(heads)} messages{zero}: every input is stamped with its receive time '
            'instead, and the outputs carry it in their headers (stamp_source: header keeps '
            'the header stamps; a driver that stamps its samples is better: receive times '
            'carry the transport delay and its jitter)')
        self.get_logger().warning(self._stamps_note)

    def _process(self, batch: list, recv: list | None = None) -> None:
        self._received += len(batch)
        self._last_input_wall = time.monotonic()
        if self._stamps_peek is not None and recv is not None:
            self._peek_batch(batch, recv)
        n = len(batch)
        if n == 0:
            return
        if n > self._largest_batch:
            self._largest_batch = n
        t_raw, t_ns = self._t_raw, self._t_ns
        g, a, q = self._gyro, self._accel, self._quat
        temp = self._temp if self._temperature_topic else None
        ref = self._ref if self._reference_topic else None
        stat = self._stat if self._stationary_topic else None
        mounting = self._mounting
        offs = self._offs
        fields = self._fields
        offs.clear()
        fields.clear()
        any_quat = False
        accel_marked_absent = 0  # REP-145: linear_acceleration_covariance[0] == -1
        isfinite = math.isfinite
        orientation_valid = conv.orientation_valid
        use_receive = self._use_receive and recv is not None
        if use_receive:  # as stamps: strictly increasing (inputs.increasing_arrivals)
            self._recv_last = increasing_arrivals(recv, self._recv_last)
        for k in range(n):
            raw = batch[k]
            off = conv.imu_cdr_offset(raw)
            if off < 0:  # not little-endian XCDR1: let rclpy decode, re-encode natively
                raw = serialize_message(deserialize_message(raw, Imu))
                batch[k] = raw
                off = conv.imu_cdr_offset(raw)
            sec, nsec, d = conv.imu_cdr_unpack(raw, off)
            if use_receive:  # the receive time, also in the outputs' headers
                sec, nsec = divmod(int(recv[k]), _NS)
                raw = conv.cdr_with_stamp(raw, recv[k])
                batch[k] = raw
            offs.append(off)
            fields.append(d)
            t_raw[k] = sec + nsec * 1e-9  # inputs.stamp_s
            t_ns[k] = sec * 1_000_000_000 + nsec
            g[k, 0] = d[13]
            g[k, 1] = d[14]
            g[k, 2] = d[15]
            a[k, 0] = d[25]
            a[k, 1] = d[26]
            a[k, 2] = d[27]
            if d[conv.IMU_ACOV] == -1.0:
                accel_marked_absent += 1
            if orientation_valid(d):
                q[k, 0] = d[0]
                q[k, 1] = d[1]
                q[k, 2] = d[2]
                q[k, 3] = d[3]
                any_quat = True
            elif mounting is not None:
                q[k] = mounting
                any_quat = True
            else:
                q[k] = math.nan
        # time base (clock jumps, gaps, rate changes) and the held side inputs
        t, codes, epochs = self._timebase.map(t_raw[:n])
        if codes.any():
            for k in np.flatnonzero(codes):
                self._on_stamp_event(EVENTS[codes[k] - 1], float(t_raw[k]))
        ns = t_ns[:n]
        epoch = int(epochs[-1])
        t_top = int(ns[epochs == epoch].max())
        if temp is not None:
            self._held_temp.lookup(ns, epochs, out=temp[:n])
            self._held_temp.prune(t_top, epoch)
        if ref is not None:
            self._held_ref.lookup(ns, epochs, out=ref[:n])
            self._held_ref.prune(t_top, epoch)
        if stat is not None:
            stat[:n] = self._held_stat.lookup(ns, epochs, out=self._stat_f[:n])[:, 0] == 1.0
            self._held_stat.prune(t_top, epoch)
        self._last_imu_ns = int(ns[-1])
        self._last_imu_epoch = epoch
        if self._frame_id is None:
            self._frame_id = conv.imu_cdr_frame_id(batch[0])
        # axes without a gyro (gyro_axes) go to the core as 0 and are published unchanged
        gate = self._gate.step(t, g[:n])
        if gate.notes or gate.decided_now:
            self._log_gate(gate)

        try:
            res = self._comp.process(
                t,
                gate.core_gyro,
                # a gyro-only driver marks the acceleration absent: no acceleration input
                # (its NaN or zeros are no specific force): inputs.accel_rows, replay's rule
                accel_mps2=None if accel_marked_absent == n else a[:n],
                temperature_degC=None if temp is None else temp[:n],
                orientation_xyzw=q[:n] if any_quat else None,
                reference_radps=None if ref is None else ref[:n],
                stationary=None if stat is None else stat[:n],
            )
        except Exception as err:  # noqa: BLE001 - a vehicle node must outlive a core bug
            # Nothing is published for these samples (never a guess); counted, reported as
            # ERROR in /diagnostics, logged with its type (throttled).
            self._events['core_errors'] += n
            if self._throttled('core_error'):
                self._warn(
                    'core_error',
                    f'compensator failed on {n} sample(s), not '
                    f'published: {type(err).__name__}: {err}',
                    error=True,
                )
            return
        valid = res.valid
        corrected = res.corrected_radps
        drift = res.drift_radps
        through = None
        if gate.any_through:
            self._gate.apply(gate, g[:n], corrected, drift)
            through = gate.through
        var = self._var
        conv.drift_variance_into(res.drift_std_radps, var)
        var_th = self._unknown_var
        cov = self._cov
        add_variance = conv.add_drift_variance
        publish = self._pub.publish
        drift_pub = self._drift_pub
        try:
            for k in range(n):
                if not valid[k]:
                    if self._throttled('rejected'):
                        self._warn(
                            'rejected',
                            f'input rejected by the compensator (stamp '
                            f'{t[k]:.9f} s); see /diagnostics',
                        )
                    continue
                c = corrected[k]
                dr = drift[k]
                cx, cy, cz = float(c[0]), float(c[1]), float(c[2])
                dx, dy, dz = float(dr[0]), float(dr[1]), float(dr[2])
                if not (isfinite(cx + cy + cz) and isfinite(dx + dy + dz)):
                    self._events['non_finite_output'] += 1
                    if self._throttled('non_finite_output'):
                        self._warn(
                            'non_finite_output',
                            'compensator returned a non-finite rate: sample not published',
                            error=True,
                        )
                    continue
                d = fields[k]
                cov[:] = d[conv.IMU_WCOV : conv.IMU_WCOV + 9]
                if through is not None and through[k].any():
                    # a passed-through axis: its rate is not known (REP-145's -1 is taken by
                    # covariance[0] for "no angular velocity at all"), see docs/ros.md
                    th = through[k]
                    for j in range(3):
                        var_th[j] = conv.UNKNOWN_VARIANCE if th[j] else var[j]
                    add_variance(cov, var_th)
                else:
                    add_variance(cov, var)
                raw = batch[k]
                off = offs[k]
                publish(conv.imu_cdr_with_rate(raw, off, (cx, cy, cz), cov))
                if drift_pub is not None:
                    drift_pub.publish(conv.vector3_stamped_cdr(raw, off, dx, dy, dz))
                self._published += 1
        except RCLError:
            # a signal (SIGINT, SIGTERM: rclpy's handlers) shut the context down while this
            # batch was published: the node is stopping, not failing
            if self.context.ok():
                raise

    def _log_gate(self, gate) -> None:
        """The gyro-axes decisions: the auto choice (info), an axis left out or back (warning,
        throttled per axis and kind: a flapping axis cannot flood the log)."""
        if gate.decided_now:
            self.get_logger().info(
                f'gyro axes (auto, first {self._gate.window_s:g} s): '
                + (', '.join(self._gate.axes) or 'none'))
        for note in gate.notes:
            key = 'gyro_axes: ' + ' '.join(note.split()[:4])  # 'axis y: rate NaN'
            if self._throttled(key):
                self._warn(key, note)

    def _on_stamp_event(self, event: str, t_raw: float) -> None:
        self._events[event] += 1
        if not self._throttled(event):
            return
        if event == conv.EVENT_JUMP_BACKWARDS:
            text = (
                f'time jumped backwards to {t_raw:.3f} s (bag loop or clock reset): '
                'time base reset, model kept'
            )
        elif event == conv.EVENT_GAP:
            text = f'gap in the input before {t_raw:.3f} s'
        elif event == conv.EVENT_RATE_CHANGE:
            text = f'input rate changed to {self._timebase.nominal_rate_hz:.1f} Hz'
        else:
            text = f'{event.replace("_", " ")} at {t_raw:.9f} s: sample rejected'
        self._warn(event, text)

    def _throttled(self, key: str) -> bool:
        """True at most once per WARN_THROTTLE_S per key; counts the suppressed calls.

        Checked before building the message: rclpy's own ``throttle_duration_sec`` inspects
        the caller's frame on every call (~0.5 ms), too slow for a 2 kHz path.
        """
        now = time.monotonic()
        if now < self._warn_next.get(key, 0.0):
            self._warn_suppressed[key] = self._warn_suppressed.get(key, 0) + 1
            return False
        self._warn_next[key] = now + WARN_THROTTLE_S
        return True

    def _warn(self, key: str, text: str, error: bool = False) -> None:
        n = self._warn_suppressed.pop(key, 0)
        if n:
            text += f' ({n} more since the last such message)'
        log = self.get_logger()
        (log.error if error else log.warning)(text)

    # ------------------------------------------------------------------ services, state
    def _srv_reset(self, request, response):
        self._comp.reset()
        self._timebase.reset()
        response.success = True
        response.message = 'model and time base reset'
        self.get_logger().info(response.message)
        return response

    def _srv_save_state(self, request, response):
        if not self._state_file:
            response.success = False
            response.message = 'state_file is not set'
            return response
        ok, message = self.save_state()
        response.success = ok
        response.message = message
        return response

    def save_state(self, log_failure: bool = True) -> tuple[bool, str]:
        """Save the model to ``state_file`` (atomic in the core); (ok, message). A failure
        is logged (throttled) unless ``log_failure`` is False (the caller says it)."""
        if not self._state_file:
            return False, 'state_file is not set'
        if self._keep_aside == self._state_file and os.path.isfile(self._state_file):
            # the file that could not be loaded (another model structure, corrupt) holds a
            # model the user may want: kept beside, never replaced by this node's
            try:
                os.replace(self._state_file, self._state_file + REJECTED_SUFFIX)
            except OSError as err:
                self._save_status = f'save refused: cannot move the unloaded file aside: {err}'
                return False, self._save_status
            self._keep_aside = None
        try:
            self._comp.save_state(self._state_file)
        except (FogDriftError, OSError) as err:
            self._events['state_file_errors'] += 1
            self._save_status = f'save failed: {err}'
            if log_failure and self._throttled('save'):
                self._warn('save', f'cannot save state to {self._state_file}: {err}', error=True)
            return False, f'cannot save state to {self._state_file}: {err}'
        self._last_save_wall = time.monotonic()
        self._save_status = 'saved'
        return True, f'state saved to {self._state_file}'

    def _load_state(self) -> None:
        path = self._state_file
        if not path:
            return
        if not os.path.exists(path):
            self._load_status = 'no saved state yet'
            self.get_logger().info(f'no state in {path} yet: starting from scratch')
            parent = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(parent):  # said now, not at the first save minutes later
                self._save_status = f'will fail: directory {parent} does not exist'
                self.get_logger().warning(
                    f'state_file {path}: directory {parent} does not exist: the state '
                    'will not be saved until it does')
            return
        try:
            self._comp.load_state(path)
        except (StateFileError, OSError, ValueError) as err:
            self._events['state_file_errors'] += 1
            self._load_status = f'ignored: {err}'
            self._keep_aside = path  # moved aside, not overwritten, by the first save
            self.get_logger().error(
                f'state file {path} ignored: {err}; it is kept as {path}{REJECTED_SUFFIX} '
                'when the new state is first saved')
            return
        self._load_status = 'loaded'
        self.get_logger().info(f'state loaded from {path}')

    def _arm_save_timer(self) -> None:
        if self._save_timer is not None:
            self.destroy_timer(self._save_timer)
            self._save_timer = None
        if self._state_file and self._save_period_s > 0.0:
            self._save_timer = self.create_timer(
                self._save_period_s, self.save_state, clock=self._steady
            )

    def close(self) -> tuple[str, bool] | None:
        """Final save at shutdown (the state is the one of the last processed sample).

        Returns (message, failed) to log when the context is already shut down (a signal:
        rosout can no longer take it, and rcl would print an error for it), for the caller
        to log once the node is destroyed (:func:`log_after_shutdown`); else logs it and
        returns None.
        """
        if not self._state_file:
            return None
        live = self.context.ok()
        ok, message = self.save_state(log_failure=live)
        if live:
            if ok:
                self.get_logger().info(message)
            return None
        return message, not ok

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        period = max(now - self._last_diag_wall, 1e-9)
        rate = (self._received - self._received_at_last_diag) / period
        self._received_at_last_diag = self._received
        self._last_diag_wall = now
        st = self._comp.stats
        state = str(st.get('state', 'unknown'))
        core_warnings = self._comp.warnings()  # the lines fogdc replay prints
        training_warnings = [w for w in core_warnings
                             if w.startswith(('no training', 'training stopped'))]
        # WARN when temperature arrives but never fits the Imu stamps (another clock); a
        # sensor without a temperature topic is not a fault (the inputs hold mid-range)
        earth_warnings = [w for w in core_warnings if w.startswith('Earth rate:')]
        temperature_warnings = [w for w in core_warnings if self._temp_received
                                and w.startswith('temperature input')]
        # rejections over this diagnostics period (the core's lines count since the start)
        rejected = {k: int(v) for k, v in dict(st.get('rejected', {})).items()}
        seen0, rejected0 = self._given_at_last_diag
        seen = int(st.get('samples_seen', 0))
        recent = {k: v - rejected0.get(k, 0) for k, v in rejected.items()}
        rejection_warns = rejection_warnings(
            recent, seen - seen0 + sum(recent.values()), self._comp.config,
            f' in the last {period:.1f} s')
        self._given_at_last_diag = (seen, rejected)
        for w in core_warnings:  # configuration faults: logged once each, as replay prints
            kind = next((k for k in LOGGED_ONCE if w.startswith(k)), None)
            if (kind is not None and kind not in self._logged_once
                    and (kind != 'temperature input' or self._temp_received)):
                self._logged_once.add(kind)
                self.get_logger().warning(w)
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: drift compensation'
        status.hardware_id = self._frame_id or self._resolved["imu_topic"]
        stale = self._last_input_wall is None or now - self._last_input_wall > STALE_AFTER_S
        core_errors = self._events['core_errors']
        if core_errors > self._core_errors_at_last_diag:
            status.level = DiagnosticStatus.ERROR
            status.message = 'compensator failing: samples not published'
        elif stale:
            status.level = DiagnosticStatus.STALE
            status.message = f'no input on {self._resolved["imu_topic"]}'
        elif state == 'degraded' or self._events['non_finite_output']:
            status.level = DiagnosticStatus.WARN
            status.message = state
        elif self._gate.dead:
            status.level = DiagnosticStatus.WARN
            status.message = (f'gyro axis {", ".join(self._gate.dead)} dead (stuck or NaN): '
                              'passed through uncorrected')
        elif rejection_warns:  # most of the input refused: the reason and its share
            status.level = DiagnosticStatus.WARN
            status.message = rejection_warns[0]
        elif training_warnings:  # no training, or it stopped: the reason and its figure
            status.level = DiagnosticStatus.WARN
            status.message = training_warnings[0]
        elif earth_warnings:  # a latitude without an orientation: Earth rate learned
            status.level = DiagnosticStatus.WARN
            status.message = earth_warnings[0]
        elif temperature_warnings:  # the model's temperature inputs are not fed
            status.level = DiagnosticStatus.WARN
            status.message = temperature_warnings[0]
        elif self._stamps_note:  # auto took the receive times: the driver does not stamp
            status.level = DiagnosticStatus.WARN
            status.message = self._stamps_note
        else:
            status.level = DiagnosticStatus.OK
            status.message = state.replace('_', ' ')
        values = [
            ('state', state),
            ('samples_seen', st.get('samples_seen', 0)),
            ('samples_trained', st.get('samples_trained', 0)),
            ('samples_received', self._received),
            ('samples_published', self._published),
            ('input_rate_hz', f'{rate:.1f}'),
            ('largest_batch', self._largest_batch),
            ('nominal_rate_hz', f'{self._timebase.nominal_rate_hz:.1f}'),
            ('core_input_rate_hz', _num(st.get('input_rate_hz', math.nan))),
        ]
        resid = np.asarray(st.get('training_residual_radps', [math.nan] * 3), dtype=float)
        for axis, r in zip('xyz', resid.ravel(), strict=False):
            values.append((f'training_residual_{axis}_radps', _num(r)))
        for reason, count in sorted(dict(st.get('rejected', {})).items()):
            values.append((f'rejected_{reason}', count))
        shown = {
            'state',
            'samples_seen',
            'samples_trained',
            'training_residual_radps',
            'rejected',
            'input_rate_hz',
        }
        for key, value in st.items():  # whatever else the core reports (e.g. gaps)
            if key not in shown and isinstance(value, (int, float, str, np.number)):
                values.append((f'core_{key}', _num(value) if isinstance(value, float) else value))
        for event, count in self._events.items():
            values.append((f'events_{event}', count))
        gate = self._gate
        values.append(('gyro_axes_setting', self._gyro_axes))
        values.append(('gyro_axes', ','.join(gate.axes) if gate.decided else
                        f'undecided (auto: first {gate.window_s:g} s)'))
        values.append(('gyro_axes_status', ', '.join(f'{a}: {v}'
                                                     for a, v in gate.status().items())))
        for a, count in zip(AXES, gate.passed_samples.tolist(), strict=True):
            values.append((f'samples_passed_through_{a}', count))
        values.append(('gyro_axes_notes', ' | '.join(gate.notes[-6:]) or 'none'))
        values.append(('stamp_source', self._stamp_source))
        values.append(('stamps', 'receive' if self._use_receive else
                       f'undecided (auto: first {STAMPS_PEEK} Imu messages), header so far'
                       if self._stamps_peek is not None else 'header'))
        notes = rejection_warns + core_warnings + ([self._stamps_note] if self._stamps_note
                                                   else [])
        values.append(('warnings', ' | '.join(notes) or 'none'))
        values.append(('state_file', self._state_file or 'none'))
        values.append(('state_file_load', self._load_status))
        values.append(('state_file_save', self._save_status))
        if self._last_save_wall is not None:
            values.append(('last_save_age_s', f'{now - self._last_save_wall:.1f}'))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        self._core_errors_at_last_diag = core_errors
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        try:
            self._diag_pub.publish(arr)
        except RCLError:
            if self.context.ok():
                raise


def _num(x) -> str:
    try:
        return f'{float(x):.6g}'
    except (TypeError, ValueError):
        return str(x)


def _parse_cli(argv: list[str], prog: str = 'fog-drift-node',
               default_executor: str | None = None) -> argparse.Namespace:
    """The node's own options (``--help``, ``--list-parameters``, ``--print-yaml``,
    ``--lifecycle``, ``--executor``); ``prog`` and the executor's default are the lifecycle
    entry point's when it parses them."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            'ROS 2 node fog_drift_compensator: online FOG drift compensation. ROS arguments '
            'go after --ros-args, e.g. fog-drift-node --ros-args --params-file '
            'config/fog_drift_compensator.yaml -r /imu/data_raw:=/my_imu/data'
        ),
    )
    parser.add_argument(
        '--list-parameters',
        action='store_true',
        help='print the parameter table (Markdown) and exit',
    )
    parser.add_argument(
        '--lifecycle',
        action='store_true',
        help='start the managed (lifecycle) node instead: unconfigured until ordered through '
        '~/change_state (the same as fog-drift-lifecycle-node)',
    )
    parser.add_argument(
        '--print-yaml',
        action='store_true',
        help='print a parameter file with every parameter at its default '
        '(config/fog_drift_compensator.yaml) and exit',
    )
    parser.add_argument(
        '--executor',
        choices=EXECUTORS,
        default=default_executor or DEFAULT_EXECUTOR,
        help='rclpy executor: events (rclpy.experimental.EventsExecutor, the default: the '
        'lower p99 latency and about half the CPU in benchmarks/node_latency.py) or single '
        '(SingleThreadedExecutor, rclpy.spin); see docs/ros.md',
    )
    return parser.parse_args(argv)


#: executors ``--executor`` selects (docs/ros.md "Executor": measured side by side)
EXECUTORS = ('events', 'single')
DEFAULT_EXECUTOR = 'events'


def _spin(node: Node, kind: str) -> None:
    """Spin ``node`` until shutdown with the executor ``kind`` (:data:`EXECUTORS`).

    ``single`` is ``rclpy.spin``. ``events`` runs ``spin_once`` in a ``rclpy.ok()`` loop:
    ``EventsExecutor.spin()`` of the Jazzy wheel was measured dispatching no callback for a
    subscription fed by another process (and ignoring SIGTERM), ``spin_once`` dispatches
    every one.
    """
    if kind == 'single':
        rclpy.spin(node)
        return
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()


def _printed(cli: argparse.Namespace) -> bool:
    """``--list-parameters`` / ``--print-yaml``: the table or the parameter file on stdout,
    and True (the entry point then exits 0 without starting ROS)."""
    if cli.list_parameters:
        sys.stdout.write(P.parameter_table_markdown())
        return True
    if cli.print_yaml:
        sys.stdout.write(P.parameters_yaml(NODE_NAME))
        return True
    return False


def ros_args_error(argv: list[str]) -> str | None:
    """The ``error: ...`` text for ``--ros-args`` that rcl cannot parse (a malformed
    ``-p name:=value``, an unknown flag), else None: the node exits with it instead of a
    traceback."""
    from rclpy.impl.implementation_singleton import rclpy_implementation

    try:
        remove_ros_args(argv)
    except rclpy_implementation.RCLError as err:
        return f'invalid ROS arguments: {" ".join(str(err).split())}'
    return None


#: rclpy's errors for names and parameter values given by the user: reported as one
#: ``error: ...`` line and exit code 1, like a ConfigError.
USER_ERRORS = (
    ConfigError,
    rclpy.exceptions.InvalidParameterTypeException,
    rclpy.exceptions.InvalidParameterValueException,
    rclpy.exceptions.NameValidationException,
)


def main(args: list[str] | None = None) -> int:
    """Entry point ``fog-drift-node`` (Jazzy shutdown pattern)."""
    argv = list(sys.argv if args is None else ['fog-drift-node', *args])
    bad = ros_args_error(argv)
    if bad:
        sys.stderr.write(f'error: {bad}\n')
        return 2
    cli = _parse_cli(remove_ros_args(argv)[1:])
    if _printed(cli):
        return 0
    if cli.lifecycle:
        from fog_drift_compensator.ros.lifecycle_node import main as lifecycle_main

        return lifecycle_main([a for a in argv[1:] if a != '--lifecycle'])
    rclpy.init(args=argv)
    node = None
    rc = 0
    try:
        node = FogDriftCompensatorNode()
        for line in unmatched_params_sections(argv, node.get_fully_qualified_name()):
            node.get_logger().warning(line)
        # Start-up objects (modules, compiled kernels) need no more garbage collection:
        # keeping them out of the collector's scans shortens the pauses on the hot path.
        gc.collect()
        gc.freeze()
        _spin(node, cli.executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except USER_ERRORS as err:
        if rclpy.ok():
            sys.stderr.write(f'error: {" ".join(str(err).split())}\n')
            rc = 1
        # else a signal shut the context down during the start-up and the error is what
        # rcl answered on the dead context: stopping, not failing
    except RCLError:
        if rclpy.ok():
            raise
        # a signal shut the context down during the start-up (a publisher made on a
        # context that no longer is): stopping, not failing
    finally:
        pending = None
        if node is not None:
            pending = node.close()
            node.destroy_node()
        rclpy.try_shutdown()
        if pending:
            log_after_shutdown(*pending)
    return rc


def log_after_shutdown(message: str, failed: bool = False) -> None:
    """``message`` on the console after the context is gone, through a logger without a
    rosout publisher: under the node's own name rcl still tried rosout (the managed node's,
    and the plain node's for a failed save) and printed "Failed to publish log message to
    rosout: publisher's context is invalid"."""
    logger = rclpy.logging.get_logger(f'{NODE_NAME}_exit')
    (logger.error if failed else logger.info)(message)


if __name__ == '__main__':
    sys.exit(main())
