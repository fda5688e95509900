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


def _on_sigterm(signum, frame) -> None:
    raise _Stopped()


def _guarded(load) -> int:
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        main = load()
    except KeyboardInterrupt:
        return 128 + signal.SIGINT
    except _Stopped:
        return 128 + signal.SIGTERM
    finally:
        signal.signal(signal.SIGTERM, previous)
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
