# Error budget of `vitagloc bench survey` (docs/survey.md): ideal_sensors.yaml (a perfect IMU
# heading, perfect wheels, clocks in step) with the camera of fine_camera.yaml as well (range,
# bearing and orientation ten times more precise). Survey with `--robot-config
# docs/survey-budget/trusting_imu.yaml`.
base: warehouse_loop
name: survey_budget_ideal_sensors_fine_camera
description: A perfect IMU heading, perfect wheels and a camera ten times more precise.
clocks:
  imu: {offset: 0.0, jitter: 0.0, drift_ppm: 0}
  camera: {offset: 0.0, jitter: 0.0, drift_ppm: 0}
imu:
  white: 0.0
  resolution: 0.0
  gyro_noise: 0.0
  gyro_bias: 0.0
  bias_walk: 0.0
  scale_error: 0.0
  mag_tau: 0
  accel_tau: 0
encoders:
  radius_error: [0.0, 0.0]
  wheel_base_error: 0.0
  noise: 0.0
  slip_accel: 0.0
  slip_turn: 0.0
camera:
  range_sigma: [0.0002, 0.0003]
  bearing_sigma: 0.0001
  orient_sigma: [0.0004, 0.0006]
