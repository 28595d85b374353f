# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with an IMU that
# reports the true heading (no noise, bias, scale error or magnetometer) and wheels that count
# the true travel (no radius, wheel-base or slip error, no noise), both clocks in step with the
# wheels'. The camera is the default's; survey with `--robot-config
# docs/survey-budget/trusting_imu.yaml` so that the survey's model knows the IMU is that good.
base: warehouse_loop
name: survey_budget_ideal_sensors
description: The default loop with a perfect IMU heading and perfect wheels (the camera as the default's).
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
