"""Simulator: scenarios build a SimContext, the physics catalog adds the sensor errors.

``simulate_model(model, ctx, rng)`` is the library entry (the diagnosis builds on it);
``load_config`` / ``validate_config`` / ``simulate_config`` run YAML configs
(``config/sim/README.md``). Names are imported lazily (``physics`` imports
``sim.context``, and ``sim.model`` imports ``physics``).
"""

from importlib import import_module

_EXPORTS = {
    'AXES': 'context', 'SimContext': 'context',
    'SimOutput': 'model', 'simulate_model': 'model',
    'load_config': 'config', 'simulate_config': 'config', 'validate_config': 'config',
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f'fog_drift_compensator.sim.{_EXPORTS[name]}'), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
