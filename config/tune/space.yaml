# Search space of `fogdc tune` (docs/tune.md): node parameter names (config.py
# PARAMETER_SPECS / node_params.py), each with low/high (log: true for a log scale,
# step: for a grid) or choices. Every value must be inside the parameter's allowed range.
forgetting_factor: {low: 0.999, high: 0.9999999, log: true}
hidden_neurons: {low: 2, high: 12}
gain_limit: {low: 1.0, high: 100.0, log: true}
window_size: {choices: [256, 512, 1024]}
evidence_shrink: {choices: [true, false]}
input_support: {choices: [clamp, extrapolate]}
