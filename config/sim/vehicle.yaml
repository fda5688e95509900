# Ground vehicle: stops alternating with drives (turns, speed ramps, pitch/roll vibration),
# with a magnetometer and a day-like sinusoidal temperature.
description: vehicle drive with stops, magnetometer on
rate_hz: 50.0
duration_s: 250.0
seed: 4
frame_id: imu_link
scenario:
  type: vehicle
  yaw_deg: 0.0
  stop_s: 30.0
  drive_s: 90.0
  cruise_mps: 12.0
  accel_s: 10.0
  turn_rate_dps: 12.0
  turn_period_s: 30.0
  vibration_deg: 0.3
  vibration_hz: 1.5
temperature:
  type: sinusoid
  mean_degC: 28.0
  amplitude_degC: 4.0
  period_s: 3600.0
  phase_deg: 0.0
magnetometer:
  enabled: true
  field_enu_gauss: [0.0, 0.21, -0.43]
effects:
  all:
    earth_rate: {latitude_deg: 52.0}
    constant_bias: {bias_dph: 1.0}
    angle_random_walk: {arw_deg_rt_h: 0.05}
    bias_instability: {bi_dph: 0.1}
    gauss_markov: {sigma_dph: 0.05, tau_s: 120.0}
    scale_factor: {sf_ppm: 500.0}
    g_sensitivity: {coef_dph_per_g: 0.1}
    temperature_bias: {coef_dph_per_degC: 0.03, coef2_dph_per_degC2: 0.001}
    magnetic_sensitivity: {coef_dph_per_gauss: 0.5}
    rate_ramp: {ramp_dph_per_h: 0.2}
  z:
    misalignment: {angle_mrad: 1.0, from_axis: x}
