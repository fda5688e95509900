# Single-axis rate table, z axis up: +/- rate steps (scale factor and its asymmetry), with a
# temperature ramp (Shupe term during the ramps) and a 7 Hz dither line.
description: rate-table steps with a thermal ramp
rate_hz: 100.0
duration_s: 180.0
seed: 3
frame_id: imu_link
scenario:
  type: rate_table
  axis: z
  yaw_deg: 0.0
  profile: steps
  ramp_s: 2.0
  repeat: true
  steps:
    - {rate_dps: 0.0, duration_s: 15.0}
    - {rate_dps: 20.0, duration_s: 15.0}
    - {rate_dps: -20.0, duration_s: 15.0}
    - {rate_dps: 90.0, duration_s: 15.0}
    - {rate_dps: -90.0, duration_s: 15.0}
    - {rate_dps: 0.0, duration_s: 15.0}
temperature:
  type: ramps
  start_degC: 20.0
  repeat: false
  segments:
    - {rate_degC_per_min: 0.0, duration_s: 30.0}
    - {rate_degC_per_min: 2.0, duration_s: 60.0}
    - {rate_degC_per_min: 0.0, duration_s: 30.0}
    - {rate_degC_per_min: -2.0, duration_s: 60.0}
effects:
  all:
    earth_rate: {latitude_deg: 45.0}
    constant_bias: {bias_dph: 0.3}
    angle_random_walk: {arw_deg_rt_h: 0.02}
    bias_instability: {bi_dph: 0.05}
    scale_factor: {sf_ppm: 300.0}
    scale_factor_asymmetry: {asym_ppm: 40.0}
    thermal_gradient_bias: {coef_dph_per_degC_per_min: 0.5, lag_s: 20.0}
    time_offset: {offset_s: 0.0005}
  z:
    sinusoidal: {amplitude_dph: 0.2, frequency_hz: 7.0}
