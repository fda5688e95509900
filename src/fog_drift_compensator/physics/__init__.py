"""The FOG error catalog of shared PHYSICS.md (ids, parameters, units), one table.

``EFFECTS`` maps each PHYSICS.md id to an :class:`~.effects.Effect` with ``parameters``,
``simulate``, ``channels``, ``grid`` and ``regressor``/``coefs`` (deterministic) or ``avar``
(noise terms). :class:`~.context.SimContext` is what effects are simulated and fitted on.
"""

from fog_drift_compensator.physics.context import SimContext
from fog_drift_compensator.physics.effects import (
    ALLAN_TERMS,
    BI_FLOOR,
    EFFECTS,
    NOISE_ONLY,
    TRUTH_EFFECTS,
    Effect,
    Parameter,
    earth_rate_sensor_dph,
    first_order_lag,
    gauss_markov_avar,
    get_effect,
    model_avar,
    temperature_rate_degC_per_min,
)

__all__ = ['ALLAN_TERMS', 'BI_FLOOR', 'EFFECTS', 'NOISE_ONLY', 'TRUTH_EFFECTS', 'Effect',
           'Parameter', 'SimContext', 'earth_rate_sensor_dph', 'first_order_lag',
           'gauss_markov_avar', 'get_effect', 'model_avar',
           'temperature_rate_degC_per_min']
