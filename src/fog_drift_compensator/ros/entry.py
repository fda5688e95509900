"""Console entry points of the ROS layer: ``fog-drift-node`` and ``fog-drift-lifecycle-node``.

The node modules import rclpy, numpy and numba (about a second): a Ctrl-C or SIGTERM that
arrives during those imports would end the process with an import traceback. These entry
points import the node inside a guard, so such an early stop exits quietly, as a stop later
on does (``ros/node.py``: exit code 0 after rclpy's signal handler ran; here, before rclpy
is up, 130 for SIGINT and 143 for SIGTERM, as a shell reports them).
"""

from __future__ import annotations

import signal
import sys


class _Stopped(BaseException):
    """SIGTERM during the imports."""


_stopped: list[int] = []  # the signal that stopped the imports


def _on_signal(signum, frame) -> None:
    _stopped.append(signum)
    raise KeyboardInterrupt() if signum == signal.SIGINT else _Stopped()


def _quiet_unraisable(unraisable) -> None:
    """A stop raised inside a callback from C (numba's compiler calls back into Python
    through ctypes while the kernels load) cannot propagate: Python prints it as "Exception
    ignored ... Traceback" and goes on. Such a stop is a signal's, handled as one (recorded
    here, or by rclpy's handler once it is up): not printed."""
    if isinstance(unraisable.exc_value, (KeyboardInterrupt, _Stopped)):
        return
    sys.__unraisablehook__(unraisable)


def _guarded(load) -> int:
    sys.unraisablehook = _quiet_unraisable
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        main = load()
    except BaseException:
        # a library's import may turn the exception raised in it into its own (rclpy's
        # loader reports an import failure): what stopped it is the signal
        if _stopped:
            return 128 + _stopped[0]
        raise
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if _stopped:  # raised where it could not propagate (a callback from C): a stop still
        return 128 + _stopped[0]
    return int(main() or 0)


def node_main() -> None:
    """``fog-drift-node``: :func:`fog_drift_compensator.ros.node.main`."""
    def load():
        from fog_drift_compensator.ros.node import main
        return main
    sys.exit(_guarded(load))


def lifecycle_main() -> None:
    """``fog-drift-lifecycle-node``: :func:`fog_drift_compensator.ros.lifecycle_node.main`."""
    def load():
        from fog_drift_compensator.ros.lifecycle_node import main
        return main
    sys.exit(_guarded(load))
