"""Back-compatible name: :class:`SimContext` lives in :mod:`fog_drift_compensator.physics.context`.

Kept because ``diagnose/bags.py`` and tests import ``sim.context.SimContext``.
"""

from fog_drift_compensator.physics.context import AXES, SimContext

__all__ = ['AXES', 'SimContext']
