# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with an IMU chip
# that reports the true heading change (no noise, bias, scale error or magnetometer); the
# robot file, and so the survey's noise model, is unchanged.
base: warehouse_loop
name: survey_budget_ideal_imu
description: The default loop with a perfect IMU heading (the noise model unchanged).
imu:
  white: 0.0
  resolution: 0.0
  gyro_noise: 0.0
  gyro_bias: 0.0
  bias_walk: 0.0
  scale_error: 0.0
  mag_tau: 0
  accel_tau: 0
