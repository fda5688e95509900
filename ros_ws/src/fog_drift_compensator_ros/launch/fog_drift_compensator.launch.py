"""Launch the fog_drift_compensator node with a parameter file.

    ros2 launch fog_drift_compensator_ros fog_drift_compensator.launch.py \
        params_file:=/path/to/my_params.yaml

Remap the topics in your own launch file (``remappings=[('/imu/data_raw', '/my/imu')]``) or
set the ``*_topic`` parameters in the parameter file.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    default_params = PathJoinSubstitution(
        [FindPackageShare('fog_drift_compensator_ros'), 'config', 'fog_drift_compensator.yaml']
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=default_params,
                description='ROS parameter file for the fog_drift_compensator node',
            ),
            Node(
                package='fog_drift_compensator_ros',
                executable='fog_drift_compensator_node',
                name='fog_drift_compensator',
                parameters=[LaunchConfiguration('params_file')],
                output='screen',
            ),
        ]
    )
