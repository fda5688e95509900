"""The FOG error catalog of shared PHYSICS.md (ids, parameters, units), one table.

``EFFECTS`` maps each PHYSICS.md id to an :class:`~.effects.Effect` with ``parameters``,
``simulate``, and ``regressor``/``coefs`` (deterministic) or ``avar`` (noise terms).
"""

from fog_drift_compensator.physics.effects import (
    ALLAN_TERMS,
    BI_FLOOR,
    DPH_PER_RADPS,
    EFFECTS,
    NOISE_ONLY,
    OMEGA_IE_DPH,
    TRUTH_EFFECTS,
    Effect,
    Parameter,
    earth_rate_sensor_dph,
    get_effect,
    model_avar,
    quat_to_matrix,
)

__all__ = ['ALLAN_TERMS', 'BI_FLOOR', 'DPH_PER_RADPS', 'EFFECTS', 'NOISE_ONLY', 'OMEGA_IE_DPH',
           'TRUTH_EFFECTS', 'Effect', 'Parameter', 'earth_rate_sensor_dph', 'get_effect',
           'model_avar', 'quat_to_matrix']
