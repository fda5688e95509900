"""Simulator: scenarios build a SimContext, the physics catalog adds the sensor errors.

``simulate_model(model, ctx, rng)`` is the library entry (the diagnosis builds on it);
``load_config`` / ``validate_config`` / ``simulate_config`` run YAML configs
(``config/sim/README.md``).
"""

from fog_drift_compensator.sim.config import load_config, simulate_config, validate_config
from fog_drift_compensator.sim.context import AXES, SimContext
from fog_drift_compensator.sim.model import SimOutput, simulate_model

__all__ = ['AXES', 'SimContext', 'SimOutput', 'load_config', 'simulate_config',
           'simulate_model', 'validate_config']
