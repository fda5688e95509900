"""ament_python package fog_drift_compensator_ros: entry point, parameter file, launch file.

The node's code is ``fog_drift_compensator.ros.node`` in the project's Python package (install
it into the interpreter that runs colcon: ``pip install -e '.[ros]'`` at the repository root);
this package adds the ROS-side wiring so that ``ros2 run fog_drift_compensator_ros
fog_drift_compensator_node`` (``fog_drift_compensator_lifecycle_node``: the managed node)
and ``ros2 launch fog_drift_compensator_ros
fog_drift_compensator.launch.py`` work.
"""

from glob import glob

from setuptools import setup

package_name = 'fog_drift_compensator_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=[],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fog_drift_compensator maintainers',
    maintainer_email='maintainers@fog-drift-compensator.invalid',
    description='ROS 2 wiring of the fog_drift_compensator node (online FOG drift compensation).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fog_drift_compensator_node = fog_drift_compensator.ros.entry:node_main',
            'fog_drift_compensator_lifecycle_node = '
            'fog_drift_compensator.ros.entry:lifecycle_main',
        ],
    },
)
