# Six-position test (each axis up and down) with Earth rate through the orientation, then
# four headings level: Earth rate separates from the bias across positions.
description: six-position + four-heading calibration sequence
rate_hz: 50.0
duration_s: 315.0
seed: 2
frame_id: imu_link
scenario:
  type: multi_position
  transition_s: 5.0
  repeat: false
  positions:
    - {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0, dwell_s: 30.0}      # z up
    - {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 180.0, dwell_s: 30.0}    # z down
    - {yaw_deg: 0.0, pitch_deg: -90.0, roll_deg: 0.0, dwell_s: 30.0}    # x up
    - {yaw_deg: 0.0, pitch_deg: 90.0, roll_deg: 0.0, dwell_s: 30.0}     # x down
    - {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 90.0, dwell_s: 30.0}     # y up
    - {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: -90.0, dwell_s: 30.0}    # y down
    - {yaw_deg: 90.0, pitch_deg: 0.0, roll_deg: 0.0, dwell_s: 25.0}     # level, headings
    - {yaw_deg: 180.0, pitch_deg: 0.0, roll_deg: 0.0, dwell_s: 25.0}
    - {yaw_deg: 270.0, pitch_deg: 0.0, roll_deg: 0.0, dwell_s: 25.0}
temperature:
  type: constant
  value_degC: 25.0
effects:
  all:
    earth_rate: {latitude_deg: 45.0}
    constant_bias: {bias_dph: 0.5}
    angle_random_walk: {arw_deg_rt_h: 0.01}
    bias_instability: {bi_dph: 0.02}
    scale_factor: {sf_ppm: 150.0}
    g_sensitivity: {coef_dph_per_g: 0.05}
  x:
    misalignment: {angle_mrad: 0.5, from_axis: y}
