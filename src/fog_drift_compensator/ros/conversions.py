"""Message <-> array conversions and the input time base of the node.

Nothing here estimates anything: the drift model, the training gate, the stationary detector
and the Earth-rate removal are in the core ``Compensator``. These helpers only turn ROS
messages into the arrays the core takes, keep the stamps the core sees monotonic across a
bag loop, and classify stamp steps for the diagnostics. They work on duck-typed message
objects, so they are tested without a ROS graph.
"""

from __future__ import annotations

import math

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
    imu_cdr_frame_id,
    imu_cdr_offset,
    imu_cdr_unpack,
    imu_cdr_with_rate,
    vector3_stamped_cdr,
)

#: Step events reported by :class:`TimeBase`.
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


def stamp_to_s(stamp) -> float:
    """``builtin_interfaces/Time`` -> float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def s_to_stamp_fields(t_s: float) -> tuple[int, int]:
    """Float seconds -> (sec, nanosec) with 0 <= nanosec < 1e9."""
    ns = round(t_s * 1e9)
    return ns // 1_000_000_000, ns % 1_000_000_000


class TimeBase:
    """Map header stamps onto the strictly increasing time base the core sees.

    A stamp more than ``jump_threshold_s`` before the previous one is a time jump (a bag
    played with ``--loop``, a clock reset): the offset is moved so that the mapped time goes
    on one nominal step after the last one, and the event is reported. The model is not
    reset: the sensor is the same. Smaller backward steps and repeated stamps are passed
    through unchanged (the core rejects them as samples) and reported. Forward steps above
    ``gap_factor`` nominal steps are gaps; a new step length held for ``confirm`` samples
    is a rate change (the nominal step then follows it).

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
        self.reset()

    def reset(self) -> None:
        """Forget the stamp history (the offset too)."""
        self.offset_s = 0.0
        self.last_s: float | None = None
        self.nominal_dt_s: float | None = None
        self._off_count = 0
        self._off_sum = 0.0

    @property
    def nominal_rate_hz(self) -> float:
        """Current nominal input rate from the stamps (0 before two samples)."""
        dt = self.nominal_dt_s
        return 1.0 / dt if dt else 0.0

    def update(self, t_s: float) -> tuple[float, str | None]:
        """Classify the step to ``t_s``; return (time for the core, event or None)."""
        if not math.isfinite(t_s):
            return t_s, EVENT_NON_FINITE_STAMP
        last = self.last_s
        if last is None:
            self.last_s = t_s
            return t_s + self.offset_s, None
        dt = t_s - last
        if dt <= 0.0:
            if dt < -self.jump_threshold_s:
                step = self.nominal_dt_s or 1e-3
                self.offset_s += last - t_s + step
                self.last_s = t_s
                self._off_count = 0
                return t_s + self.offset_s, EVENT_JUMP_BACKWARDS
            return t_s + self.offset_s, EVENT_DUPLICATE if dt == 0.0 else EVENT_BACKWARDS
        self.last_s = t_s
        nominal = self.nominal_dt_s
        event = None
        if nominal is None:
            self.nominal_dt_s = dt
        elif dt > self.gap_factor * nominal:
            event = EVENT_GAP
            self._off_count = 0
        elif abs(dt - nominal) > self.rate_tolerance * nominal:
            self._off_count += 1
            self._off_sum += dt
            if self._off_count >= self.confirm:
                self.nominal_dt_s = self._off_sum / self._off_count
                self._off_count = 0
                self._off_sum = 0.0
                event = EVENT_RATE_CHANGE
        else:
            self._off_count = 0
            self._off_sum = 0.0
            self.nominal_dt_s = nominal + 0.01 * (dt - nominal)
        return t_s + self.offset_s, event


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
    variance: that part at least is known.
    """
    if cov[0] == -1.0:
        return
    cov[0] += var[0]
    cov[4] += var[1]
    cov[8] += var[2]


def orientation_valid(d) -> bool:
    """Whether the unpacked CDR Imu ``d`` carries an orientation.

    sensor_msgs/Imu: orientation_covariance[0] == -1 means "no orientation"; a zero or
    non-finite quaternion is treated the same way.
    """
    x, y, z, w = d[IMU_Q], d[IMU_Q + 1], d[IMU_Q + 2], d[IMU_Q + 3]
    n2 = x * x + y * y + z * z + w * w
    return d[IMU_QCOV] != -1.0 and 0.25 < n2 < 4.0  # also False for NaN
