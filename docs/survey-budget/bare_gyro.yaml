# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with the IMU a bare
# gyro: no magnetometer, no white noise or quantisation on the reported yaw, and its clock in
# step with the wheels' (no offset, no drift). What is left is the gyro itself: its angle random
# walk (0.3 mrad/√s, as the default's and about an ICM-20948's), bias, bias walk and scale error.
base: warehouse_loop
name: survey_budget_bare_gyro
description: The default loop with the IMU a bare gyro (no magnetometer, noise-free readout, clock in step).
clocks:
  imu: {offset: 0.0, jitter: 0.0005, drift_ppm: 0}
imu:
  white: 0.0
  resolution: 0.0
  mag_tau: 0
  accel_tau: 0
