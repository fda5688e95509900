# Ground vehicle with a MEMS-grade gyro (an automotive IMU: bias 300 deg/h, ARW
# 0.3 deg/sqrt(h)): the drive of vehicle.yaml, no magnetometer. Its sustained speed changes and
# turns tilt the specific force without a rotation: the case for the tilt gate of the
# accelerometer-aided bias observation (accel_aiding_tilt_rate_radps, docs/compensation.md).
description: vehicle drive with stops, MEMS-grade gyro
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
effects:
  all:
    earth_rate: {latitude_deg: 52.0}
    constant_bias: {bias_dph: 300.0}
    angle_random_walk: {arw_deg_rt_h: 0.3}
    bias_instability: {bi_dph: 8.0}
    gauss_markov: {sigma_dph: 5.0, tau_s: 120.0}
    scale_factor: {sf_ppm: 2000.0}
    g_sensitivity: {coef_dph_per_g: 50.0}
    temperature_bias: {coef_dph_per_degC: 10.0}
  z:
    misalignment: {angle_mrad: 2.0, from_axis: x}
