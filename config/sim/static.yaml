# Static FOG on a level bench, x axis pointing 30 deg north of east, at 48.1 deg N.
# A tactical-grade gyro with every noise term of IEEE Std 952 plus thermal effects;
# useful for `fogdc allan`. Lengthen duration_s (e.g. 7200) for long-tau Allan analysis.
description: static bench, tactical FOG, warm-up and thermal terms
rate_hz: 100.0
duration_s: 200.0
seed: 1
frame_id: imu_link
scenario:
  type: static
  yaw_deg: 30.0
  pitch_deg: 0.0
  roll_deg: 0.0
temperature:
  type: warmup
  start_degC: 22.0
  final_degC: 38.0
  tau_s: 900.0
magnetometer: false
effects:
  all:
    earth_rate: {latitude_deg: 48.1}
    constant_bias: {bias_dph: 0.8}
    angle_random_walk: {arw_deg_rt_h: 0.02}
    bias_instability: {bi_dph: 0.05}
    rate_random_walk: {rrw_dph_rt_h: 0.05}
    quantization: {q_urad: 0.05}
    temperature_bias: {coef_dph_per_degC: 0.02, lag_s: 120.0, t_ref_degC: 25.0}
    thermal_gradient_bias: {coef_dph_per_degC_per_min: 0.3}
    warmup_transient: {amplitude_dph: 1.5, tau_s: 300.0}
  z:
    constant_bias: {bias_dph: -0.4}
    gauss_markov: {sigma_dph: 0.03, tau_s: 60.0}
