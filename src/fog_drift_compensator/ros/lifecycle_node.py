"""Managed (lifecycle) twin of the ``fog_drift_compensator`` node (issue 13, item 3).

``python -m fog_drift_compensator.ros.lifecycle_node [--ros-args ...]`` starts the node in
the *unconfigured* state, so that an INS bring-up sequence can order it through the standard
``~/change_state`` / ``~/get_state`` services (``rclpy.lifecycle``):

- *configure*: the parameters are declared and read (overrides from ``--ros-args``), the
  Compensator is built and warmed up and the state file loaded — everything the plain
  node's constructor does except its topics;
- *activate*: the publishers, the subscriptions and the ``~/reset`` / ``~/save_state``
  services are created (the plain node's ``_make_io``); diagnostics are published;
- *deactivate*: the state is saved, the topics and services are destroyed (the model
  stays in memory: activate again continues from it);
- *cleanup*: the model and the timers are dropped (configure again builds them from the
  current parameter values);
- *shutdown* (from any state): the state is saved when the node was configured.

A transition the current state does not have (cleanup while active, activate while
unconfigured) is refused with ``success: false`` and one warning naming the available
ones; the node stays in its state. A failing *configure* or *activate* logs why and leaves
the node in the state it came from (configure refuses an invalid topic name, as the plain
node refuses it at start).

The algorithm and every message are the plain node's (``ros/node.py``, the default entry
point ``fog-drift-node``): this class only orders its construction.
"""

from __future__ import annotations

import sys

import rclpy
import rclpy.logging
from rcl_interfaces.msg import SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.expand_topic_name import expand_topic_name
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_topic_name import validate_topic_name

from fog_drift_compensator.config import CompensatorConfig
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.node_params import split, unmatched_params_sections
from fog_drift_compensator.ros import params as P
from fog_drift_compensator.ros.node import (
    NODE_NAME,
    USER_ERRORS,
    FogDriftCompensatorNode,
    _parse_cli,
    _plain,
    _printed,
    _spin,
    log_after_shutdown,
    ros_args_error,
)

__all__ = ['FogDriftCompensatorLifecycleNode', 'main']

#: the topic parameters, in the order the plain node's ``_make_io`` creates their topics
_IO_TOPICS = ('output_topic', 'drift_topic', 'imu_topic', 'temperature_topic',
              'reference_topic', 'stationary_topic')


def _one_line(err: BaseException) -> str:
    """An exception's text on one line, as the plain node's ``main`` writes it."""
    return ' '.join(str(err).split())


class _Managed(LifecycleNode):
    """Builds the ROS node once; the plain node's constructor, re-run on *configure*,
    passes through here without building it again."""

    def __init__(self, name: str, **kwargs) -> None:
        if getattr(self, '_lc_built', False):
            return
        self._lc_built = True
        super().__init__(name, **kwargs)


class FogDriftCompensatorLifecycleNode(FogDriftCompensatorNode, _Managed):
    """The compensator node with the ROS 2 managed-node state machine."""

    def __init__(self, **kwargs) -> None:
        self._lc_configured = False
        self._lc_active = False
        self._lc_io: list = []
        self._ready = False
        _Managed.__init__(self, NODE_NAME, **kwargs)
        # declared now, so that they can be read and set before the first configure (as
        # `ros2 param set` does in a bring-up sequence), checked as when configured
        self._declare_parameters(skip_refused=True)
        self.add_on_set_parameters_callback(self._on_set_unconfigured)
        service = getattr(self, '_service_change_state', None)  # the communication interface
        if service is not None:
            self._lc_change_state = service.callback
            service.callback = self._on_change_state

    def _on_change_state(self, request, response):
        """``~/change_state``: a transition the current state does not have is refused here.
        rclpy's own callback (Jazzy wheel, ros2/rclpy#1209) raises RCLError on it, out of
        the executor, which stops the node."""
        machine = self._state_machine
        available = [(t[0], t[1]) for t in machine.available_transitions]
        label = request.transition.label
        if label:
            known = any(name == label for _, name in available)
            what = repr(label)
        else:
            known = any(tid == request.transition.id for tid, _ in available)
            names = {t[0]: t[1] for t in machine.transition_graph}
            what = f'{request.transition.id} ({names.get(request.transition.id, "unknown")})'
        if not known:
            self.get_logger().warning(
                f'change_state refused: transition {what} is not available in state '
                f'{machine.current_state[1]} (available: '
                + (', '.join(f'{name} ({tid})' for tid, name in available) or 'none') + ')')
            response.success = False
            return response
        return self._lc_change_state(request, response)

    # the plain constructor calls these; on configure they must not open topics
    def _make_io(self) -> None:
        if not self._lc_active:
            self._check_topic_names()  # configure refuses what activate could not create
            return
        before = {id(e) for e in self._entities()}
        try:
            FogDriftCompensatorNode._make_io(self)
        finally:  # also what was made before a failure, for _drop_io
            self._lc_io = [e for e in self._entities() if id(e) not in before]

    def _check_topic_names(self) -> None:
        """The topic names as ``create_publisher`` / ``create_subscription`` check them:
        their InvalidTopicNameException, the plain node's error at start."""
        for name in _IO_TOPICS:
            topic = getattr(self, f'_{name}')
            if not topic:
                continue
            validate_topic_name(topic)
            try:
                expanded = expand_topic_name(topic, self.get_name(), self.get_namespace())
            except ValueError as err:  # an unknown substitution: '{foo}'
                raise ConfigError(f'invalid parameters: {name}={topic!r}: {_one_line(err)}'
                                  ) from err
            validate_full_topic_name(expanded)

    def _entities(self) -> list:
        return [*self.publishers, *self.subscriptions, *self.services]

    def _publish_diagnostics(self) -> None:
        if self._lc_active:
            FogDriftCompensatorNode._publish_diagnostics(self)

    def _drop_io(self) -> None:
        for e in self._lc_io:
            if e in self.subscriptions:
                self.destroy_subscription(e)
            elif e in self.publishers:
                self.destroy_publisher(e)
            elif e in self.services:
                self.destroy_service(e)
        self._lc_io = []

    # ------------------------------------------------------------------ transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:  # the configured node's own checks take over
            self.remove_on_set_parameters_callback(self._on_set_unconfigured)
        except ValueError:
            pass
        try:
            FogDriftCompensatorNode.__init__(self)
        except USER_ERRORS as err:
            self.get_logger().error(f'configure failed: {_one_line(err)}')
            self._undeclare()
            self.add_on_set_parameters_callback(self._on_set_unconfigured)
            return TransitionCallbackReturn.FAILURE
        self._lc_configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._lc_active = True
        try:
            self._make_io()
        except Exception as err:  # rclpy would swallow it without a word
            self.get_logger().error(f'activate failed: {_one_line(err)}')
            self._lc_active = False
            self._drop_io()
            return TransitionCallbackReturn.FAILURE
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._lc_active = False
        self._drop_io()
        self.close()  # save the state (when state_file is set)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for name in ('_diag_timer', '_save_timer'):
            timer = getattr(self, name, None)
            if timer is not None:
                self.destroy_timer(timer)
                setattr(self, name, None)
        self._undeclare()
        self._lc_configured = False
        self._ready = False
        # unconfigured: a value set now is still checked, so that the next configure does
        # not fail on it (training_mode='bogus' was accepted and failed the configure)
        self.add_on_set_parameters_callback(self._on_set_unconfigured)
        return TransitionCallbackReturn.SUCCESS

    def _on_set_unconfigured(self, parameters: list[Parameter]) -> SetParametersResult:
        """The checks of the configured node's callback (each node value, the algorithm
        parameters as a whole ``CompensatorConfig``) while no compensator exists: refused
        values leave every value as it was. Structural (read-only) parameters stay as
        declared at the first configure: rclpy keeps a read-only parameter read-only."""
        changes = {p.name: (None if p.type_ == Parameter.Type.NOT_SET else _plain(p.value))
                   for p in parameters}
        for name, value in changes.items():
            reason = P.validate_node_value(name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        alg, _ = split(changes)
        if alg:
            current, _ = split(self._values())
            try:
                CompensatorConfig.from_params({**current, **alg})
            except ConfigError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._lc_active:
            self._lc_active = False
            self._drop_io()
        if self._lc_configured:
            self.close()
            self._lc_configured = False  # saved once
        return TransitionCallbackReturn.SUCCESS

    def declare_parameter(self, name, *args, **kwargs):
        """Declared once: a second *configure* (after *cleanup*) reads the current values."""
        if self.has_parameter(name):
            return self._parameters[name]  # also a statically typed one without a value
        return super().declare_parameter(name, *args, **kwargs)

    def _undeclare(self) -> None:
        """Drop the on-set callback (the plain constructor adds it on every configure); the
        parameters stay declared with their values (read-only ones cannot be undeclared)."""
        try:
            self.remove_on_set_parameters_callback(self._on_set_parameters)
        except ValueError:
            pass


def main(args: list[str] | None = None) -> int:
    """``python -m fog_drift_compensator.ros.lifecycle_node``: spin the managed node."""
    argv = list(sys.argv if args is None else ['fog-drift-lifecycle-node', *args])
    bad = ros_args_error(argv)
    if bad:
        sys.stderr.write(f'error: {bad}\n')
        return 2
    # the plain node's options (--help, --list-parameters, --print-yaml, --executor)
    cli = _parse_cli(remove_ros_args(argv)[1:], prog='fog-drift-lifecycle-node',
                     default_executor='single')
    if cli.executor != 'single':
        # measured: a stop under EventsExecutor interrupts the managed node's callback
        # with a FATAL log line; the plain node is the one measured under both
        sys.stderr.write('error: the lifecycle node runs under the single-threaded executor '
                         '(--executor single)\n')
        return 2
    if _printed(cli):
        return 0
    rclpy.init(args=argv)
    node = None
    try:
        node = FogDriftCompensatorLifecycleNode()
        for line in unmatched_params_sections(argv, node.get_fully_qualified_name()):
            node.get_logger().warning(line)
        _spin(node, cli.executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node was built or published: stopping
    finally:
        pending = None
        if node is not None:
            if node._lc_configured:
                pending = node.close()  # its message, when rosout is already gone
            node.destroy_node()
        rclpy.try_shutdown()
        if pending:
            log_after_shutdown(*pending)
    return 0


if __name__ == '__main__':
    sys.exit(main())
