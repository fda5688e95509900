# The seed paper's settings (Li, Chen, Song, "Application of wavelet neural network for
# identification of drift errors in fiber optic gyroscope", HIT; section 5), as parameters
# of the fog_drift_compensator node. Use: fogdc replay BAG -o OUT.mcap --params config/paper.yaml
# or fog-drift-node --ros-args --params-file config/paper.yaml
#
# Not in the paper, kept at the node defaults: the sliding denoising window (the paper
# denoises whole records), the gain bound, the stationary detector and training gate.
# Warning: the exact eq. (15) at lambda = 0.63 with 30 overlapping wavelons diverges
# (benchmarks/paper_repro.py and docs/paper_repro.md); the compensator then reports the
# 'degraded' state and restarts its weights. config/fog_drift_compensator.yaml holds the
# defaults chosen from the benchmarks.
fog_drift_compensator:
  ros__parameters:
    wavelet: 'db4'                # section 3: db4
    decomposition_level: 3        # 3 levels
    threshold_mode: 'soft'        # eq. (1)
    hidden_neurons: 30            # 30 hidden neurons
    activation: 'mexican_hat'     # psi(t) = (1 - t^2) exp(-t^2 / 2)
    layout: 'additive'
    bias_unit: false              # eq. (4) has no bias weight
    inputs: ['rate', 'time']      # measured rate and time
    time_horizon_s: 1800.0        # 1800 s records
    rate_max_dph: 360000.0        # +-100 deg/s (ECore2000)
    forgetting_factor: 0.63       # lambda = 0.63
    drls_normalised: false        # eq. (15) exactly
    drls_shared_step: false
    input_support: 'extrapolate'  # eqs. (4)-(5) evaluated as they are, outside the training range too
    evidence_shrink: false        # the network output as it is
    bias_state: 'off'             # the network alone (no random-walk bias state)
    accel_aiding: false           # no accelerometer-aided bias in motion
    training_mode: 'auto'
