"""fog_drift_compensator: identify and compensate fiber-optic gyroscope drift.

Core (no ROS): wavelet denoising (``denoise``), wavelet neural network trained by DRLS
(``wnn``), the online ``Compensator``; physics catalog and simulator (``physics``, ``sim``);
Allan analysis (``analysis``); bag I/O (``io``); mismatch diagnosis (``diagnose``).
The ROS 2 layer lives in ``fog_drift_compensator.ros`` and is the only place importing rclpy.
"""

from fog_drift_compensator.errors import (
    BagReadError,
    BagWriteError,
    ConfigError,
    FogDriftError,
    StateFileError,
)

__version__ = '0.1.0'

__all__ = [
    'BagReadError',
    'BagWriteError',
    'ConfigError',
    'FogDriftError',
    'StateFileError',
    '__version__',
]
