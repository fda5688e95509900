"""Simulator: scenarios build a SimContext, the physics catalog adds the sensor errors.

``simulate_model(model, ctx, rng)`` is the library entry (the diagnosis builds on it);
``load_config`` / ``validate_config`` / ``simulate_config`` run YAML configs
(``config/sim/README.md``). ``SimContext`` and every effect live in ``physics``; ``sim``
imports from there, never the other way. Names are imported lazily (fast CLI start).
"""

from importlib import import_module

_EXPORTS = {
    'AXES': 'physics.context', 'SimContext': 'physics.context',  # what scenarios build
    'SimOutput': 'sim.model', 'simulate_model': 'sim.model',
    'load_config': 'sim.config', 'simulate_config': 'sim.config',
    'validate_config': 'sim.config',
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f'fog_drift_compensator.{_EXPORTS[name]}'), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
