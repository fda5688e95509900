"""Plain array containers for bag contents: one per message type, arrays of N messages.

These are the contract between the bag readers/writers (``io.reader``, ``io.writer``), the
simulator, ``fogdc replay`` and the diagnosis. Stamps are header stamps in integer
nanoseconds; values are in the units of the ROS message (SI: rad/s, m/s^2, tesla, degC).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ImuArrays:
    """N ``sensor_msgs/Imu`` messages.

    Attributes
    ----------
    stamp_ns : (N,) int64, header stamp.
    orientation : (N, 4) float64, quaternion ``[x, y, z, w]`` (message order), sensor->ENU.
    angular_velocity : (N, 3) float64, rad/s.
    linear_acceleration : (N, 3) float64, m/s^2.
    orientation_covariance, angular_velocity_covariance, linear_acceleration_covariance :
        (N, 9) float64, row-major as in the message.
    frame_id : header frame id (the first message's when it varies).
    log_time_ns : (N,) int64 or None, bag record time.
    """

    stamp_ns: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
    orientation_covariance: np.ndarray | None = None
    angular_velocity_covariance: np.ndarray | None = None
    linear_acceleration_covariance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @property
    def t_s(self) -> np.ndarray:
        """Stamps in seconds (float64)."""
        return self.stamp_ns.astype(np.float64) * 1e-9


@dataclass
class ScalarArrays:
    """N scalar messages (``sensor_msgs/Temperature``: ``value`` in degC, plus variance)."""

    stamp_ns: np.ndarray
    value: np.ndarray
    variance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None  # bag record time, when read from a bag

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass
class Vector3Arrays:
    """N vector messages: ``geometry_msgs/Vector3Stamped`` or ``sensor_msgs/MagneticField``.

    ``xyz`` is (N, 3) in the message's units (rad/s for our truth topics, tesla for
    MagneticField).
    """

    stamp_ns: np.ndarray
    xyz: np.ndarray
    covariance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None  # bag record time, when read from a bag

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass
class BagContents:
    """What ``io.reader.read_bag`` returns: arrays per topic, plus the topic/type listing."""

    imu: dict[str, ImuArrays] = field(default_factory=dict)
    temperature: dict[str, ScalarArrays] = field(default_factory=dict)
    vector3: dict[str, Vector3Arrays] = field(default_factory=dict)
    magnetic_field: dict[str, Vector3Arrays] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)  # topic -> message type name
