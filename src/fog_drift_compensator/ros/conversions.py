"""Message <-> array conversions of the node.

Nothing here estimates anything: the drift model, the training gate, the stationary detector
and the Earth-rate removal are in the core ``Compensator``; the time base, the held side
inputs and the orientation rule are in the core's ``inputs`` module (shared with replay).
These helpers only turn ROS messages into the arrays the core takes and the outputs back
into messages. They work on duck-typed message objects, so they are tested without a ROS
graph.
"""

from __future__ import annotations

import math

# The time base, the held side inputs and the orientation rule are the core's
# (``fog_drift_compensator.inputs``: one input path for the node and replay); the step
# events are re-exported here for the node's diagnostics.
from fog_drift_compensator.inputs import (  # noqa: F401
    EVENT_BACKWARDS,
    EVENT_DUPLICATE,
    EVENT_GAP,
    EVENT_JUMP_BACKWARDS,
    EVENT_NON_FINITE_STAMP,
    EVENT_RATE_CHANGE,
    EVENTS,
    TimeBase,
    orientation_ok,
    stamp_s,
)

# The serialised-Imu layout (raw subscription, no message objects) is io/cdr.py's, shared
# with the bag reader; re-exported here for the node (``conv.imu_cdr_*``).
from fog_drift_compensator.io.cdr import (  # noqa: F401
    CDR_LE,
    IMU_A,
    IMU_ACOV,
    IMU_DOUBLES,
    IMU_Q,
    IMU_QCOV,
    IMU_W,
    IMU_WCOV,
    cdr_with_stamp,
    imu_cdr_frame_id,
    imu_cdr_offset,
    imu_cdr_unpack,
    imu_cdr_with_rate,
    vector3_stamped_cdr,
)


def stamp_to_s(stamp) -> float:
    """``builtin_interfaces/Time`` -> float seconds (:func:`inputs.stamp_s`)."""
    return stamp_s(stamp.sec, stamp.nanosec)


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` -> int nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def s_to_stamp_fields(t_s: float) -> tuple[int, int]:
    """Float seconds -> (sec, nanosec) with 0 <= nanosec < 1e9."""
    ns = round(t_s * 1e9)
    return ns // 1_000_000_000, ns % 1_000_000_000


#: Variance reported for a drift whose uncertainty is not known yet, (rad/s)^2.
UNKNOWN_VARIANCE = 1e6


def drift_variance_into(drift_std_radps, out: list) -> None:
    """``out[i]`` = variance of the drift estimate of axis i; never NaN.

    A non-finite uncertainty (model not initialised) becomes ``UNKNOWN_VARIANCE``.
    """
    for i in range(3):
        s = float(drift_std_radps[i])
        out[i] = s * s if math.isfinite(s) else UNKNOWN_VARIANCE


def add_drift_variance(cov: list, var: list) -> None:
    """Output angular_velocity_covariance = input covariance + diag(drift variance), in place.

    The corrected rate is gyro - drift with an estimation error independent of the sensor
    noise, so the variances add. ``cov[0] == -1`` ("no angular velocity", sensor_msgs/Imu)
    is left unchanged. An all-zero input ("covariance unknown") then holds only the drift
    variance: that part at least is known. A non-finite entry of the input (a driver's NaN)
    becomes ``UNKNOWN_VARIANCE`` on the diagonal and 0 off it, as replay does: no output
    is non-finite.
    """
    if cov[0] == -1.0:
        return
    if not math.isfinite(sum(cov)):  # a NaN or inf from the driver: not published as such
        for i in range(9):
            if not math.isfinite(cov[i]):
                cov[i] = UNKNOWN_VARIANCE if i in (0, 4, 8) else 0.0
    cov[0] += var[0]
    cov[4] += var[1]
    cov[8] += var[2]


def orientation_valid(d) -> bool:
    """Whether the unpacked CDR Imu ``d`` carries an orientation (``inputs.orientation_ok``)."""
    return orientation_ok(d[IMU_Q], d[IMU_Q + 1], d[IMU_Q + 2], d[IMU_Q + 3], d[IMU_QCOV])
