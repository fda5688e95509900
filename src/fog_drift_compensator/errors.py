"""Exception hierarchy: every error the package raises on purpose derives from FogDriftError.

The CLI turns these into a one-line ``error: ...`` and a non-zero exit code; everything below
the CLI raises.
"""


class FogDriftError(Exception):
    """Root of all errors raised by fog_drift_compensator."""


class ConfigError(FogDriftError, ValueError):
    """An argument, parameter or configuration value is out of its allowed range."""


class BagReadError(FogDriftError):
    """A bag (MCAP, rosbag2 or ROS 1) cannot be read: missing, corrupt, or lacking a topic."""


class BagWriteError(FogDriftError):
    """An output bag cannot be written."""


class StateFileError(FogDriftError):
    """A saved compensator state is corrupt or incompatible with the current configuration."""
