"""Message types the bag reader understands: names, field layouts and field getters.

The type table of ``io.reader`` (one place): ROS 2 type name -> decoder key, the body of each
message after ``std_msgs/Header`` as (kind, name, count) tokens (the CDR layout is derived
from it in ``io.cdr``), and the same fields taken from a deserialised message object (the
generic path). :func:`normalize_msgtype` gives the ROS 2 spelling of any distro's name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fog_drift_compensator.errors import BagReadError

__all__ = ['SUPPORTED_TYPES', 'normalize_msgtype', 'ros2_type_name']


#: ROS 2 type name -> decoder key.
SUPPORTED_TYPES: dict[str, str] = {
    'sensor_msgs/msg/Imu': 'imu',
    'sensor_msgs/msg/Temperature': 'temperature',
    'sensor_msgs/msg/MagneticField': 'magnetic_field',
    'geometry_msgs/msg/Vector3Stamped': 'vector3',
    'geometry_msgs/msg/TwistStamped': 'twist',
    'nav_msgs/msg/Odometry': 'odometry',
}


#: Body of each message after ``std_msgs/Header`` (stamp + frame_id): (kind, name, n) with
#: kind 'f8' (n float64, aligned to 8) or 'str' (a CDR string: uint32 length incl. NUL).
_SPECS: dict[str, tuple[tuple[str, str, int], ...]] = {
    'imu': (
        ('f8', 'orientation', 4),
        ('f8', 'orientation_covariance', 9),
        ('f8', 'angular_velocity', 3),
        ('f8', 'angular_velocity_covariance', 9),
        ('f8', 'linear_acceleration', 3),
        ('f8', 'linear_acceleration_covariance', 9),
    ),
    'temperature': (('f8', 'temperature', 1), ('f8', 'variance', 1)),
    'magnetic_field': (('f8', 'magnetic_field', 3), ('f8', 'magnetic_field_covariance', 9)),
    'vector3': (('f8', 'vector', 3),),
    'twist': (('f8', 'linear', 3), ('f8', 'angular', 3)),
    'odometry': (
        ('str', 'child_frame_id', 0),
        ('f8', 'position', 3),
        ('f8', 'orientation', 4),
        ('f8', 'pose_covariance', 36),
        ('f8', 'linear', 3),
        ('f8', 'angular', 3),
        ('f8', 'twist_covariance', 36),
    ),
}


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


#: The same fields taken from a deserialised message object (generic path).
_GETTERS: dict[str, dict[str, Callable[[Any], Any]]] = {
    'imu': {
        'orientation': lambda m: (
            m.orientation.x,
            m.orientation.y,
            m.orientation.z,
            m.orientation.w,
        ),
        'orientation_covariance': lambda m: m.orientation_covariance,
        'angular_velocity': lambda m: _xyz(m.angular_velocity),
        'angular_velocity_covariance': lambda m: m.angular_velocity_covariance,
        'linear_acceleration': lambda m: _xyz(m.linear_acceleration),
        'linear_acceleration_covariance': lambda m: m.linear_acceleration_covariance,
    },
    'temperature': {
        'temperature': lambda m: (m.temperature,),
        'variance': lambda m: (m.variance,),
    },
    'magnetic_field': {
        'magnetic_field': lambda m: _xyz(m.magnetic_field),
        'magnetic_field_covariance': lambda m: m.magnetic_field_covariance,
    },
    'vector3': {'vector': lambda m: _xyz(m.vector)},
    'twist': {
        'linear': lambda m: _xyz(m.twist.linear),
        'angular': lambda m: _xyz(m.twist.angular),
    },
    'odometry': {
        'position': lambda m: _xyz(m.pose.pose.position),
        'orientation': lambda m: (
            m.pose.pose.orientation.x,
            m.pose.pose.orientation.y,
            m.pose.pose.orientation.z,
            m.pose.pose.orientation.w,
        ),
        'pose_covariance': lambda m: m.pose.covariance,
        'linear': lambda m: _xyz(m.twist.twist.linear),
        'angular': lambda m: _xyz(m.twist.twist.angular),
        'twist_covariance': lambda m: m.twist.covariance,
    },
}


_F8_COUNTS: dict[str, dict[str, int]] = {
    key: {name: n for kind, name, n in spec if kind == 'f8'} for key, spec in _SPECS.items()
}


def normalize_msgtype(msgtype: str) -> str:
    """Return the ROS 2 spelling ``pkg/msg/Name`` of a ROS 1 or ROS 2 type name.

    ``sensor_msgs/Imu`` (ROS 1, some MCAP writers) and ``sensor_msgs/msg/Imu`` both give
    ``sensor_msgs/msg/Imu``.
    """
    parts = msgtype.strip().replace('::', '/').split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return '/'.join(parts)


#: The name ``fogdc play`` used for :func:`normalize_msgtype` (same function).
ros2_type_name = normalize_msgtype


def _supported_list() -> str:
    return ', '.join(SUPPORTED_TYPES)


def _type_error(topic: str, msgtype: str) -> BagReadError:
    name = normalize_msgtype(msgtype)
    if 'imu' in name.lower():
        msg = (
            f'topic {topic!r} has the foreign IMU schema {msgtype!r}; only '
            f'sensor_msgs/msg/Imu (ROS 1 sensor_msgs/Imu) is understood — convert it or pick '
            f'another topic'
        )
    else:
        msg = (
            f'topic {topic!r} has the unsupported message type {msgtype!r}; supported: '
            f'{_supported_list()}'
        )
    return BagReadError(msg)


def _ros2_name(key: str) -> str:
    return next(name for name, k in SUPPORTED_TYPES.items() if k == key)
